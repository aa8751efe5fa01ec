"""Fuzz: mutated example programs and random bytes give a ProgramError or run, nothing else."""

from __future__ import annotations

import random

import pytest

from mc_sim_nc.errors import ProgramError
from mc_sim_nc.interpolator import Interpolator
from mc_sim_nc.interpreter import interpret
from mc_sim_nc.tokenizer import decode_program

SOURCES = (("mc5_slot_drill.nc", "fanuc_mill"), ("lathe_face_turn.nc", "fanuc_lathe"),
           ("lathe_face_turn.nc", "iso_lathe"), ("mc5_slot_drill.nc", "fanuc_5axis"))
TOKENS = ["G0", "G1", "G2", "G3", "G4", "G17", "G18", "G19", "G20", "G28", "G41", "G43", "G43.4", "G49", "G50",
          "G53", "G55", "G64", "G73", "G80", "G81", "G83", "G90", "G91", "G93", "G95", "G96", "G98", "G99",
          "M0", "M1", "M3", "M6", "M30", "M128", "X", "Y", "Z", "B", "C", "U", "W", "I", "J", "K", "R", "Q", "P",
          "L", "H", "T", "F", "S", "N", "O", "(", ")", ";", "/", "%", "#", "[", "-", ".", " ", "\n", "\t", "\x00",
          "X1e5", "F0", "F.0001", "S99999", "T0199", "R0", "Q0", "P-1", "L0", "X" + "9" * 19, "é", "\r"]


def mutate(text: str, rng: random.Random) -> str:
    for _ in range(rng.randint(1, 4)):
        op = rng.randrange(6)
        pos = rng.randrange(len(text) + 1)
        if op == 0 and text:
            text = text[:pos] + text[pos + 1:]
        elif op == 1:
            text = text[:pos] + rng.choice(TOKENS) + text[pos:]
        elif op == 2:
            text = text[:pos] + rng.choice(TOKENS) + f"{rng.uniform(-500, 500):.{rng.randrange(4)}f}" + text[pos:]
        elif op == 3:
            lines = text.split("\n")
            i, j = rng.randrange(len(lines)), rng.randrange(len(lines))
            lines[i], lines[j] = lines[j], lines[i]
            text = "\n".join(lines)
        elif op == 4:
            lines = text.split("\n")
            i = rng.randrange(len(lines))
            lines.insert(i, lines[rng.randrange(len(lines))])
            text = "\n".join(lines)
        else:
            text = text[:pos] + chr(rng.randrange(1, 0x3000)) + text[pos:]
    return text


def exercise(data: bytes, machine) -> bool:
    """Interpret ``data`` and run 300 ticks of it; whether it was accepted."""
    try:
        text = decode_program(data, "fuzz.nc")
        blocks = interpret(text, machine.dialect, machine.setup, source="fuzz.nc")
    except ProgramError as exc:
        assert "fuzz.nc" in str(exc) and exc.line >= 0 and exc.column >= 0
        return False
    ip = Interpolator(blocks, machine.config)
    for _ in range(300):
        sp = ip.step(feed_override=1.0, spindle_rpm=500.0)
        if sp.done:
            break
    return True


@pytest.mark.parametrize("source, dialect", SOURCES)
def test_mutated_programs_raise_only_program_errors(machines, programs, source, dialect):
    rng = random.Random(f"{source}/{dialect}")
    base = (programs / source).read_text()
    if dialect == "iso_lathe":
        base = base.replace("G99", "G95")
    accepted = sum(exercise(mutate(base, rng).encode("utf-8", "surrogatepass"), machines[dialect])
                   for _ in range(150))
    assert 20 <= accepted <= 140          # the mutations reach the interpolator and the refusals alike


def test_random_bytes_raise_only_program_errors(machines):
    rng = random.Random(23)
    for k in range(200):
        size = rng.choice((1, 7, 100, 4096))
        data = bytes(rng.randrange(256) for _ in range(size)) if k % 2 else \
            "".join(rng.choice(TOKENS) for _ in range(size // 4 + 1)).encode()
        exercise(data, machines["fanuc_mill"])
