"""G-code blocks to canonical blocks: the RS-274/NGC order of execution over a dialect.

:func:`interpret` (text) and :func:`interpret_file` (a file) run a whole program with an
:class:`NcSetup` (work offsets, tool offsets, travel, home, stop behaviour) over a
:class:`~mc_sim_nc.dialect.Dialect` and return the :class:`CanonicalBlock` list.  Within a
block the order of execution is RS-274/NGC's: feed mode, F, S, T, M6, spindle (with G96,
G97, G50 S), coolant, dwell, plane, units, cutter compensation, tool length, coordinate
system, path control, distance mode, return mode, G28/G53, motion, stop.  Anything that is
not accepted is a :class:`~mc_sim_nc.errors.ProgramError` naming file, line and column.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

from mc_sim_nc.canonical import (Arc, CanonicalBlock, Dwell, End, Event, Motion, Spindle, Stop,
                                 ToolChange)
from mc_sim_nc.cycles import CycleWords, expand_cycle
from mc_sim_nc.dialect import Code, Dialect, load_dialect
from mc_sim_nc.errors import ProgramError
from mc_sim_nc.tokenizer import Block, Word, paused_gc, read_program, tokenize

INCH = 25.4
#: plane -> (first, second, normal) axis letters; arcs are counter-clockwise from first to second
PLANES = {"xy": ("X", "Y", "Z"), "xz": ("Z", "X", "Y"), "yz": ("Y", "Z", "X")}
#: arc centre offset letter of each linear axis
CENTER_WORD = {"X": "I", "Y": "J", "Z": "K"}


@dataclass(frozen=True)
class NcSetup:
    """What the machine and scenario give the interpreter.

    Args:
        work_offsets: ``"G54"`` -> axis -> offset (mm, deg): machine = program + offset.
        tool_offsets: offset number (H word; lathe T0101's last two digits) -> axis -> mm,
            e.g. ``{1: {"Z": 120.0}}`` (the tool length of H1).
        travel: axis -> (min, max) machine position (mm, deg); a move beyond is an error.
        home: the G28 position per axis (machine, default 0).
        start: the machine position at program start per axis (default 0).
        max_spindle_rpm: highest programmable spindle speed (rpm); above is an error.
        program_stop, optional_stop: ``"pause"`` or ``"ignore"`` for M0 and M1.
        block_delete: the block-delete switch (``/`` blocks skipped when on).
        arc_tolerance: largest start/end radius difference of an arc (mm).
        blend_tolerance: the path tolerance of G64 without P (mm).
    """

    work_offsets: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    tool_offsets: Mapping[int, Mapping[str, float]] = field(default_factory=dict)
    travel: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    home: Mapping[str, float] = field(default_factory=dict)
    start: Mapping[str, float] = field(default_factory=dict)
    max_spindle_rpm: float = math.inf
    program_stop: str = "pause"
    optional_stop: str = "ignore"
    block_delete: bool = True
    arc_tolerance: float = 0.002
    blend_tolerance: float = 0.01

    def __post_init__(self) -> None:
        for key in ("program_stop", "optional_stop"):
            if getattr(self, key) not in ("pause", "ignore"):
                raise ValueError(f"NcSetup.{key} must be 'pause' or 'ignore', got {getattr(self, key)!r}")
        for key in ("arc_tolerance", "blend_tolerance"):
            value = getattr(self, key)
            if not (isinstance(value, (int, float)) and 0 < value <= 10):
                raise ValueError(f"NcSetup.{key} must lie in (0, 10] mm, got {value!r}")
        if not self.max_spindle_rpm > 0:
            raise ValueError(f"NcSetup.max_spindle_rpm must be > 0 rpm, got {self.max_spindle_rpm!r}")
        for axis, rng in self.travel.items():
            if len(rng) != 2 or not rng[0] <= rng[1]:
                raise ValueError(f"NcSetup.travel[{axis!r}] must be (min, max) with min <= max, got {rng!r}")


def interpret_file(path: str | Path, dialect: Dialect | str, setup: NcSetup | None = None) -> list[CanonicalBlock]:
    """Read and interpret the program file ``path``."""
    return interpret(read_program(path), dialect, setup, source=str(path))


def interpret(text: str, dialect: Dialect | str, setup: NcSetup | None = None,
              source: str = "<string>") -> list[CanonicalBlock]:
    """Interpret program ``text``; ``dialect`` a :class:`Dialect` or a built-in name."""
    if isinstance(dialect, str):
        dialect = load_dialect(dialect)
    setup = setup or NcSetup()
    interp = Interpreter(dialect, setup, source)
    blocks = tokenize(text, source, setup.block_delete)
    with paused_gc():
        return interp.run(blocks)


class Interpreter:
    """The modal state of one program run (use :func:`interpret`)."""

    def __init__(self, dialect: Dialect, setup: NcSetup, source: str) -> None:
        self.d, self.setup, self.source = dialect, setup, source
        axes = dialect.axes
        self.axes = axes
        self.index = {a: i for i, a in enumerate(axes)}
        for key, mapping in (("travel", setup.travel), ("home", setup.home), ("start", setup.start)):
            for axis in mapping:
                if axis not in self.index:
                    raise ProgramError(source, 0, 0, f"setup {key} names axis {axis!r}, not one of {list(axes)}")
        for name, offsets in setup.work_offsets.items():
            for axis in offsets:
                if axis not in self.index:
                    raise ProgramError(source, 0, 0, f"work offset {name} names axis {axis!r}, not one of {list(axes)}")
        self.pos = [float(setup.start.get(a, 0.0)) for a in axes]
        self._offsets: dict[str, float] = {}
        self._scales: dict[str, float] = {}
        self._linear = [i for i, a in enumerate(axes) if a not in dialect.rotary_axes]
        self.check_travel_point = bool(setup.travel)
        self.modes: dict[str, str] = {"motion": "rapid", "plane": "xy", "distance": "absolute",
                                      "feed_mode": "per_minute", "units": "mm", "cutter_comp": "off",
                                      "tool_length": "off", "return_mode": "initial",
                                      "coordinate_system": "G54", "path_control": "exact_stop",
                                      "spindle_mode": "rpm"}
        self.motion_code = "G0"
        for code in dialect.defaults:
            self._set_mode(dialect.codes[code])
        self.feed: float | None = None          # F as programmed (current units)
        self.speed = 0.0                         # S as programmed (rpm or surface speed)
        self.direction = 0
        self.max_rpm: float | None = None
        self.selected_tool = 0
        self.tool = 0
        self.tool_offset: Mapping[str, float] = {}
        self.tool_offset_number: int | None = None
        self.cycle: CycleWords | None = None
        self.cycle_initial_z = 0.0
        self.blend_tolerance: float | None = None
        self.ended = False
        self.spindle_state: Spindle | None = None

    # -- helpers -------------------------------------------------------------------------
    def error(self, where: Word | Block, message: str) -> ProgramError:
        return ProgramError(self.source, where.line, where.column, message)

    def _set_mode(self, code: Code) -> None:
        self._offsets.clear()
        self._scales.clear()
        if code.group == "coordinate_system":
            self.modes["coordinate_system"] = code.name
        else:
            self.modes[code.group] = code.meaning
        if code.group == "motion":
            self.motion_code = code.name

    def _offset(self, axis: str) -> float:
        """Work offset plus tool offset of ``axis`` (mm, deg), cached until a mode changes.
        With G43.4 the work offset only: the position is the tool tip in the work frame and
        the tool length goes to the kinematics along the tool axis (``Motion.tool_length``)."""
        value = self._offsets.get(axis)
        if value is None:
            work = self.setup.work_offsets.get(self.modes["coordinate_system"], {})
            tool = 0.0 if self.modes["tool_length"] == "tcp" else float(self.tool_offset.get(axis, 0.0))
            value = self._offsets[axis] = float(work.get(axis, 0.0)) + tool
        return value

    def _scale(self, axis: str) -> float:
        """Program units of ``axis`` to machine mm (deg), diameter to radius (cached)."""
        value = self._scales.get(axis)
        if value is None:
            if axis in self.d.rotary_axes:
                value = 1.0
            else:
                value = INCH if self.modes["units"] == "inch" else 1.0
                value = value * 0.5 if axis in self.d.diameter_axes else value
            self._scales[axis] = value
        return value

    def _lin(self) -> float:
        return INCH if self.modes["units"] == "inch" else 1.0

    # -- run -----------------------------------------------------------------------------
    def run(self, blocks: list[Block]) -> list[CanonicalBlock]:
        out: list[CanonicalBlock] = []
        for block in blocks:
            if block.deleted:
                continue
            actions = self.execute(block)
            out.append(CanonicalBlock(len(out), block.line, block.column, block.n, block.text, tuple(actions)))
            if self.ended:
                break
        return out

    def _parse_words(self, block: Block):
        d = self.d
        gcodes: dict[str, tuple[Code, Word]] = {}
        mcodes: dict[str, tuple[Code, Word]] = {}
        values: dict[str, Word] = {}
        for w in block.words:
            letter = w.letter
            if letter in "GM":
                name = w.code
                if name in d.refused:
                    raise self.error(w, f"{name}: {d.refused[name]}")
                code = d.lookup(name)
                if code is None:
                    raise self.error(w, f"{name} is not supported by dialect {d.name} ({d.description})")
                groups = gcodes if code.name[0] == "G" else mcodes   # M128 may stand for G43.4
                key = code.group
                if key in groups:
                    raise self.error(w, f"{name} and {groups[key][1].code} are both in modal group '{key}'; "
                                        "at most one per block")
                groups[key] = (code, w)
            elif letter == "N" or letter == "O":
                if letter == "O" and w is not block.words[0]:
                    raise self.error(w, "the O word (program number) must begin its block")
                continue
            else:
                if letter not in d.words and letter not in self.index and letter not in d.incremental_axes:
                    allowed = sorted(set(d.words) | set(d.axes) | set(d.incremental_axes))
                    raise self.error(w, f"word {letter} is not accepted by dialect {d.name} "
                                        f"(accepted: G, M, N, O, {', '.join(allowed)})")
                if letter in values:
                    raise self.error(w, f"a second {letter} word in one block")
                rng = d.word_ranges.get(letter)
                if rng is not None and not rng[0] <= w.value <= rng[1]:
                    raise self.error(w, f"{letter}{w.text} is out of range: allowed {rng[0]:g} to {rng[1]:g}")
                values[letter] = w
        return gcodes, mcodes, values

    def _plain_move(self, block: Block) -> list | None:
        """The fast path of the commonest block, axis words (and N) only in G0/G1: its
        motion, or None when the block needs the full order of execution."""
        modes = self.modes
        if modes["motion"] not in ("rapid", "linear") or modes["tool_length"] == "tcp":
            return None
        index = self.index
        target = list(self.pos)
        incremental = modes["distance"] == "incremental"
        seen = set()
        for w in block.words:
            letter = w[0]
            if letter == "N":
                continue
            i = index.get(letter)
            if i is None or letter in seen:
                return None
            seen.add(letter)
            rng = self.d.word_ranges.get(letter)
            if rng is not None and not rng[0] <= w[1] <= rng[1]:
                return None
            if incremental:
                target[i] += w[1] * self._scale(letter)
            else:
                target[i] = w[1] * self._scale(letter) + self._offset(letter)
        if not seen:
            return None
        start = self.pos
        if modes["motion"] == "rapid":
            motion = Motion("rapid", tuple(start), tuple(target), "rapid", 0.0, None, False, 0.0, self._blend())
        else:
            mode, feed = self._feed(block, self.motion_code, start, target)
            if mode == "inverse_time":
                return None  # needs its F word: the full path says so
            motion = Motion("linear", tuple(start), tuple(target), mode, feed, None, False, 0.0, self._blend())
        if self.check_travel_point:
            self._check_travel(block, target)
        self.pos = target
        return [motion]

    def execute(self, block: Block) -> list:
        if self.cycle is None:
            plain = self._plain_move(block)
            if plain is not None:
                return plain
        gcodes, mcodes, words = self._parse_words(block)
        actions: list = []
        d = self.d
        # feed mode, F
        if "feed_mode" in gcodes:
            self._set_mode(gcodes["feed_mode"][0])
        if "F" in words:
            self.feed = words["F"].value
        # S, T, M6, spindle (with its modes and clamp)
        spindle_changed = False
        if "spindle_mode" in gcodes:
            self._set_mode(gcodes["spindle_mode"][0])
            spindle_changed = True
        nonmodal = gcodes.get("non_modal")
        if "S" in words:
            s = words["S"]
            if nonmodal is not None and nonmodal[0].meaning == "spindle_clamp":
                self._check_rpm(s, s.value)
                self.max_rpm = s.value
            else:
                if self.modes["spindle_mode"] == "rpm":
                    self._check_rpm(s, s.value)
                self.speed = s.value
            spindle_changed = True
        elif nonmodal is not None and nonmodal[0].meaning == "spindle_clamp":
            raise self.error(nonmodal[1], f"{nonmodal[1].code} needs an S word (the highest spindle speed, rpm)")
        if nonmodal is not None and nonmodal[0].meaning == "spindle_clamp":
            axis = next((w for k, w in words.items() if k in self.index or k in d.incremental_axes), None)
            if axis is not None:
                raise self.error(axis, f"{nonmodal[1].code} with axis words (coordinate system setting) is not "
                                       "supported; use G54-G59")
        if "T" in words:
            t = words["T"]
            if t.value != int(t.value):
                raise self.error(t, f"T{t.text}: the tool number is a whole number")
            value = int(t.value)
            if d.tool_word == "tool_offset":
                tool, offset = divmod(value, 100)
                self.tool = self.selected_tool = tool
                self._apply_tool_offset(t, offset if offset else None)
                actions.append(ToolChange(tool, offset))
            else:
                self.selected_tool = value
        if "tool_change" in mcodes:
            self.tool = self.selected_tool
            actions.append(ToolChange(self.tool, None))
        if "spindle" in mcodes:
            self.direction = {"cw": 1, "ccw": -1, "stop": 0}[mcodes["spindle"][0].meaning]
            spindle_changed = True
        if spindle_changed:
            self.spindle_state = self._spindle()
            actions.append(self.spindle_state)
        if "coolant" in mcodes:
            code, w = mcodes["coolant"]
            actions.append(Event(w.code, code.meaning))
        # dwell
        if nonmodal is not None and nonmodal[0].meaning == "dwell":
            p = words.get("P")
            if p is None:
                raise self.error(nonmodal[1], f"{nonmodal[1].code} needs a P word (dwell time)")
            actions.append(Dwell(p.value * d.dwell_p_scale))
        # plane, units, cutter comp, tool length, coordinate system, path control, distance, return
        for group in ("plane", "units", "cutter_comp"):
            if group in gcodes:
                self._set_mode(gcodes[group][0])
        if "tool_length" in gcodes:
            code, w = gcodes["tool_length"]
            if code.meaning in ("on", "tcp"):
                h = words.get("H")
                number = int(h.value) if h is not None else self.tool
                self._apply_tool_offset(h or w, number)
            else:
                self.tool_offset, self.tool_offset_number = {}, None
            self._set_mode(code)  # also drops the cached offsets
        for group in ("coordinate_system", "path_control", "distance", "return_mode"):
            if group in gcodes:
                self._set_mode(gcodes[group][0])
        if "path_control" in gcodes and gcodes["path_control"][0].meaning == "blend":
            p = words.get("P")
            self.blend_tolerance = p.value * self._lin() if p is not None else None
        # a new work or tool offset moves the spindle axis in the CSS formula: state it again
        if self.modes["spindle_mode"] == "css" and self.spindle_state is not None:
            now = self._spindle()
            if now != self.spindle_state:
                self.spindle_state = now
                actions.append(now)
        # G28, G53, motion
        axis_words = {k: w for k, w in words.items() if k in self.index or k in d.incremental_axes}
        motion_code = gcodes.get("motion")
        if motion_code is not None:
            self._set_mode(motion_code[0])
        if nonmodal is not None and nonmodal[0].meaning == "home":
            actions += self._home(nonmodal[1], axis_words)
        elif axis_words or (motion_code is not None and motion_code[0].meaning.startswith("cycle")
                            and motion_code[0].meaning != "cycle_cancel"):
            machine = nonmodal is not None and nonmodal[0].meaning == "machine_coordinates"
            if machine and (self.modes["motion"] not in ("rapid", "linear") or self.modes["distance"] == "incremental"):
                raise self.error(nonmodal[1], "G53 works with G0 or G1 in absolute mode (G90) only")
            actions += self._motion(block, motion_code[1] if motion_code else block, axis_words, words, machine)
        elif nonmodal is not None and nonmodal[0].meaning == "machine_coordinates":
            raise self.error(nonmodal[1], f"{nonmodal[1].code} needs axis words and G0 or G1")
        if self.modes["motion"] != "cycle_cancel" and not self.modes["motion"].startswith("cycle"):
            self.cycle = None
        # stop
        if "stopping" in mcodes:
            code, w = mcodes["stopping"]
            if code.meaning in ("end", "end_rewind"):
                actions.append(End(w.code))
                self.ended = True
            else:
                mode = self.setup.program_stop if code.meaning == "program_stop" else self.setup.optional_stop
                actions.append(Stop(code.meaning, mode == "pause"))
        return actions

    def _check_rpm(self, w: Word, rpm: float) -> None:
        if rpm > self.setup.max_spindle_rpm:
            raise self.error(w, f"S{w.text}: spindle speed above the machine's n_max = "
                                f"{self.setup.max_spindle_rpm:g} rpm")

    def _apply_tool_offset(self, w: Word | Block, number: int | None) -> None:
        self._offsets.clear()
        if number is None:
            self.tool_offset, self.tool_offset_number = {}, None
            return
        if number not in self.setup.tool_offsets:
            known = ", ".join(str(k) for k in sorted(self.setup.tool_offsets)) or "none"
            raise self.error(w, f"tool offset {number} is not in the tool table (offsets: {known})")
        self.tool_offset, self.tool_offset_number = self.setup.tool_offsets[number], number

    def _spindle(self) -> Spindle:
        if self.modes["spindle_mode"] == "css":
            vc = self.speed * (0.3048 if self.modes["units"] == "inch" else 1.0)
            axis = self.d.diameter_axes and next(iter(sorted(self.d.diameter_axes))) or self.axes[0]
            clamp = self.max_rpm if self.max_rpm is not None else (
                self.setup.max_spindle_rpm if math.isfinite(self.setup.max_spindle_rpm) else None)
            return Spindle(self.direction, 0.0, vc, clamp, self.index[axis], self._offset(axis))
        return Spindle(self.direction, self.speed, None, self.max_rpm)

    # -- motion --------------------------------------------------------------------------
    def _target(self, axis_words: Mapping[str, Word], machine: bool) -> list[float]:
        target = list(self.pos)
        incremental = self.modes["distance"] == "incremental"
        for letter, w in axis_words.items():
            axis = self.d.incremental_axes.get(letter)
            if axis is not None:
                if axis in axis_words:
                    raise self.error(w, f"{letter} and {axis} both move axis {axis}")
                target[self.index[axis]] += w.value * self._scale(axis)
                continue
            i = self.index[letter]
            if machine:
                target[i] = w.value * self._scale(letter)
            elif incremental:
                target[i] += w.value * self._scale(letter)
            else:
                target[i] = w.value * self._scale(letter) + self._offset(letter)
        return target

    def _check_travel(self, block: Block | Word, point: list[float]) -> None:
        for axis, (lo, hi) in self.setup.travel.items():
            v = point[self.index[axis]]
            if not lo - 1e-9 <= v <= hi + 1e-9:
                unit = "deg" if axis in self.d.rotary_axes else "mm"
                what = f"block '{block.text}'" if isinstance(block, Block) else "the move"
                raise self.error(block, f"{what} reaches {axis} = {v:.4f} {unit} (machine), beyond the travel "
                                        f"[{lo:g}, {hi:g}] {unit}")

    def _feed(self, where: Word | Block, kind: str, start: list[float], end: list[float]) -> tuple[str, float]:
        mode = self.modes["feed_mode"]
        if self.feed is None:
            raise self.error(where, f"{kind} without a feed: no F word in this block and no F in force")
        if self.feed <= 0:
            raise self.error(where, f"{kind} with F0: the feed must be > 0")
        if mode == "per_minute":
            linear = any(end[i] != start[i] for i in self._linear)
            return mode, self.feed * (self._lin() if linear else 1.0)
        if mode == "per_rev":
            return mode, self.feed * self._lin()
        return mode, self.feed

    def _motion(self, block: Block, where: Word | Block, axis_words, words, machine: bool) -> list:
        meaning = self.modes["motion"]
        if meaning == "cycle_cancel":
            first = next(iter(axis_words.values()))
            raise self.error(first, "axis words without a motion mode (G80 is in force; program G0 or G1)")
        tcp = self.modes["tool_length"] == "tcp"
        if meaning.startswith("cycle"):
            return self._cycle(block, where, axis_words, words)
        start = list(self.pos)
        target = self._target(axis_words, machine)
        if meaning == "rapid":
            motion = Motion("rapid", tuple(start), tuple(target), "rapid", 0.0, None, tcp, self._tl(), self._blend())
        elif meaning == "linear":
            mode, feed = self._feed(where, self.motion_code, start, target)
            if self.modes["feed_mode"] == "inverse_time" and "F" not in words:
                raise self.error(where, "inverse-time feed (G93) needs an F word in every G1/G2/G3 block")
            motion = Motion("linear", tuple(start), tuple(target), mode, feed, None, tcp, self._tl(), self._blend())
        else:
            if tcp:
                raise self.error(where, f"{self.motion_code}: arcs are not accepted while tool-centre-point "
                                        "control (G43.4) is on; program the arc as G1 segments or cancel with G49")
            mode, feed = self._feed(where, self.motion_code, start, target)
            if self.modes["feed_mode"] == "inverse_time" and "F" not in words:
                raise self.error(where, "inverse-time feed (G93) needs an F word in every G1/G2/G3 block")
            arc = self._arc(where, words, start, target, meaning == "arc_cw")
            motion = Motion("arc", tuple(start), tuple(target), mode, feed, arc, tcp, self._tl(), self._blend())
        if not tcp:
            self._check_travel(block, target)
            if motion.arc is not None:
                self._check_arc_travel(block, motion)
        self.pos = target
        return [motion]

    def _blend(self) -> float | None:
        if self.modes["path_control"] != "blend":
            return None
        return self.blend_tolerance if self.blend_tolerance is not None else self.setup.blend_tolerance

    def _tl(self) -> float:
        return float(self.tool_offset.get("Z", 0.0)) if self.modes["tool_length"] == "tcp" else 0.0

    def _arc(self, where, words, start, end, clockwise: bool) -> Arc:
        first, second, _ = PLANES[self.modes["plane"]]
        for a in (first, second):
            if a not in self.index:
                raise self.error(where, f"arc in plane {self.modes['plane'].upper()}: axis {a} is not an axis "
                                        f"of dialect {self.d.name}")
        i1, i2 = self.index[first], self.index[second]
        x0, y0, x1, y1 = start[i1], start[i2], end[i1], end[i2]
        lin = self._lin()
        tol = self.setup.arc_tolerance
        r_word = words.get("R")
        c1, c2 = CENTER_WORD[first], CENTER_WORD[second]
        if r_word is not None:
            if c1 in words or c2 in words:
                raise self.error(r_word, "an arc takes either R or the centre offsets, not both")
            r = r_word.value * lin
            chord = math.hypot(x1 - x0, y1 - y0)
            if chord < 1e-12:
                raise self.error(r_word, "an R-format arc needs an end point different from its start")
            if abs(r) < 0.5 * chord - tol:
                raise self.error(r_word, f"R{r_word.text}: the radius is smaller than half the chord "
                                         f"({0.5 * chord / lin:.4f})")
            half = 0.5 * chord
            h = math.sqrt(max(r * r - half * half, 0.0))
            mx, my = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
            ux, uy = (x1 - x0) / chord, (y1 - y0) / chord
            # centre to the left of the chord for a counter-clockwise arc of less than 180 deg
            side = 1.0 if (not clockwise) == (r > 0) else -1.0
            cx, cy = mx - side * h * uy, my + side * h * ux
        else:
            if c1 not in words and c2 not in words:
                raise self.error(where, f"an arc in plane {self.modes['plane'].upper()} needs R or {c1}/{c2}")
            cx = x0 + (words[c1].value * lin if c1 in words else 0.0)
            cy = y0 + (words[c2].value * lin if c2 in words else 0.0)
        r0 = math.hypot(x0 - cx, y0 - cy)
        r1 = math.hypot(x1 - cx, y1 - cy)
        if abs(r1 - r0) > tol:
            raise self.error(where, f"the arc's end point is off its circle: radius {r0:.4f} mm at the start, "
                                    f"{r1:.4f} mm at the end (difference {abs(r1 - r0):.4f} mm, tolerance {tol:g} mm)")
        if r0 < 1e-9:
            raise self.error(where, "the arc's radius is zero")
        a0 = math.atan2(y0 - cy, x0 - cx)
        a1 = math.atan2(y1 - cy, x1 - cx)
        sweep = a1 - a0
        if clockwise:
            while sweep >= -1e-12:
                sweep -= 2 * math.pi
        else:
            while sweep <= 1e-12:
                sweep += 2 * math.pi
        return Arc((i1, i2), (cx, cy), r0, r1, sweep)

    def _check_arc_travel(self, block, m: Motion) -> None:
        arc = m.arc
        a0 = math.atan2(m.start[arc.axes[1]] - arc.center[1], m.start[arc.axes[0]] - arc.center[0])
        for k in range(-8, 9):  # the axis extremes the arc passes
            ang = k * math.pi / 2
            frac = (ang - a0) / arc.sweep
            if 0 < frac < 1:
                p = list(m.start)
                r = arc.radius + (arc.radius_end - arc.radius) * frac
                p[arc.axes[0]] = arc.center[0] + r * math.cos(ang)
                p[arc.axes[1]] = arc.center[1] + r * math.sin(ang)
                self._check_travel(block, p)

    def _home(self, w: Word, axis_words) -> list:
        start = list(self.pos)
        via = self._target(axis_words, False)
        home = list(self.pos)
        for letter in (axis_words or {a: None for a in self.axes}):
            axis = self.d.incremental_axes.get(letter, letter)
            home[self.index[axis]] = float(self.setup.home.get(axis, 0.0))
        out = []
        if via != start:
            self._check_travel(w, via)
            out.append(Motion("rapid", tuple(start), tuple(via), "rapid", 0.0))
        self._check_travel(w, home)
        out.append(Motion("rapid", tuple(via), tuple(home), "rapid", 0.0))
        self.pos = home
        return out

    def _cycle(self, block: Block, where, axis_words, words) -> list:
        if self.modes["plane"] != "xy":
            raise self.error(where, "canned cycles are supported in the XY plane (G17) only")
        if "Z" not in self.index:
            raise self.error(where, "canned cycles need a Z axis")
        if self.modes["tool_length"] == "tcp":
            raise self.error(where, "canned cycles are not accepted while G43.4 is on")
        fresh = self.cycle is None
        if fresh:
            self.cycle_initial_z = self.pos[self.index["Z"]]
        prev = self.cycle
        meaning = self.modes["motion"]
        def get(letter, default):
            return words[letter].value if letter in words else default
        r = get("R", prev.r if prev else None)
        z = get("Z", prev.z if prev else None)
        if r is None:
            raise self.error(where, f"{self.motion_code} needs an R word (retract plane) in its first block")
        if z is None:
            raise self.error(where, f"{self.motion_code} needs a Z word (hole bottom) in its first block")
        q = get("Q", prev.q if prev else None)
        p = get("P", prev.p if prev else 0.0)
        if meaning in ("cycle_peck", "cycle_chip_break") and (q is None or q <= 0):
            raise self.error(where, f"{self.motion_code} needs a Q word > 0 (peck depth)")
        self.cycle = CycleWords(r=r, z=z, q=q, p=p)
        repeats = int(words["L"].value) if "L" in words else 1
        lin = self._lin()
        zi = self.index["Z"]
        incremental = self.modes["distance"] == "incremental"
        mode, feed = self._feed(where, self.motion_code, self.pos, self.pos)
        feed = self.feed * lin if mode == "per_minute" else feed
        out: list = []
        # R and Z once per block (in G91 from the Z where the block starts), then L holes
        if incremental:
            r_m = self.pos[zi] + r * lin
            bottom = r_m + z * lin
        else:
            r_m = r * lin + self._offset("Z")
            bottom = z * lin + self._offset("Z")
        if bottom > r_m:
            raise self.error(where, f"the hole bottom Z is above the retract plane R ({self.motion_code})")
        clear = max(self.cycle_initial_z, r_m) if self.modes["return_mode"] == "initial" else r_m
        for _ in range(repeats):
            plane_words = {k: w for k, w in axis_words.items() if k != "Z"}
            target = self._target(plane_words, False)
            target[zi] = self.pos[zi]
            moves = expand_cycle(meaning, self.pos, target, zi, r_m, bottom, clear,
                                 q * lin if q else 0.0, p * self.d.dwell_p_scale, self.d.cycle_clearance,
                                 mode, feed)
            for m in moves:
                if isinstance(m, Motion):
                    self._check_travel(block, list(m.end))
            out += moves
            self.pos = list(moves[-1].end)
            if not incremental:
                axis_words = {}  # absolute: further repeats drill the same hole again
        return out
