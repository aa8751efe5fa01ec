"""G-code text to blocks of words (RS-274/NGC lexical rules, Fanuc/ISO comments).

A line is one block.  Recognised: words (a letter and a number, ``G01``, ``X-1.5``,
``x .5``; the letter is case-insensitive, blanks between letter and number are allowed),
``( ... )`` comments (not nested, closed on the same line), ``;`` comments to the end of
the line, ``%`` lines (program start and end: text after the second ``%`` is ignored),
the block-delete slash ``/`` at the start of a block (skipped when the switch is on),
O words (program numbers) and N words (sequence numbers).  Everything else, e.g. the
``#`` parameters and ``[ ]`` expressions of LinuxCNC, is a :class:`ProgramError` naming
line and column.  Every token carries its 1-based line and column.
"""

from __future__ import annotations

import gc
import math
import re
from contextlib import contextmanager
from pathlib import Path
from typing import NamedTuple

from mc_sim_nc.errors import ProgramError

#: Programs larger than this are refused before reading (no part program comes near it).
MAX_PROGRAM_BYTES = 64 * 1024 * 1024

_WORD = re.compile(r"([A-Za-z])[ \t]*([+-]?(?:\d+\.?\d*|\.\d+))")
_SPACE = re.compile(r"[ \t\r\f\v]+")
#: a block of words only (the common case), tokenized on a fast path
_SIMPLE = re.compile(r"[ \t]*(?:[A-Za-z][ \t]*[+-]?(?:\d{1,20}(?:\.\d{0,20})?|\.\d{1,20})[ \t]*)+\r?")


class Word(NamedTuple):
    """One word: ``letter`` (upper case), its ``value`` and the number as written; 1-based
    ``line`` and ``column`` of the letter."""

    letter: str
    value: float
    text: str
    line: int
    column: int

    @property
    def code(self) -> str:
        """``G1``, ``G43.4``, ``M30``: the letter and the value without leading zeros."""
        return code_name(self.letter, self.value)


class Block(NamedTuple):
    """One line of the program: its words in order, comments, N word and position."""

    line: int
    column: int
    text: str
    words: tuple[Word, ...]
    comments: tuple[str, ...]
    n: int | None
    deleted: bool


_new = tuple.__new__  # builds a NamedTuple without its Python-level __new__ (the fast path)


@contextmanager
def paused_gc():
    """Pause the cyclic garbage collector while building many small objects (the program's
    tokens and canonical blocks hold no cycles; the collector only costs time there)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def code_name(letter: str, value: float) -> str:
    """The canonical name of a G or M code: ``G01`` -> ``G1``, ``G43.40`` -> ``G43.4``."""
    tenths = round(value * 10)
    if tenths % 10 == 0:
        return f"{letter}{tenths // 10}"
    return f"{letter}{tenths // 10}.{tenths % 10}"


def decode_program(data: bytes, source: str) -> str:
    """Program bytes to text: UTF-8 (ASCII in practice); a NUL or an undecodable byte is a
    :class:`ProgramError` naming the line and column where it sits."""
    if len(data) > MAX_PROGRAM_BYTES:
        raise ProgramError(source, 0, 0, f"the program has {len(data)} bytes, more than the "
                                         f"{MAX_PROGRAM_BYTES} allowed")
    bad = data.find(b"\x00")
    reason = "a NUL byte"
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        if bad < 0 or exc.start < bad:
            bad, reason = exc.start, f"byte 0x{data[exc.start]:02x}, not UTF-8 text"
    if bad >= 0:
        head = data[:bad]
        line = head.count(b"\n") + 1
        column = bad - (head.rfind(b"\n") + 1) + 1
        raise ProgramError(source, line, column, f"not a text file: {reason} at byte offset {bad}")
    return text


def read_program(path: str | Path) -> str:
    """The text of the program file ``path`` (see :func:`decode_program`)."""
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > MAX_PROGRAM_BYTES:
            raise ProgramError(str(p), 0, 0, f"the program has {size} bytes, more than the "
                                             f"{MAX_PROGRAM_BYTES} allowed")
        data = p.read_bytes()
    except OSError as exc:
        raise ProgramError(str(p), 0, 0, f"cannot read the program: {exc.strerror or exc}") from None
    return decode_program(data, str(p))


def tokenize(text: str, source: str = "<string>", block_delete: bool = True) -> list[Block]:
    """Split ``text`` into blocks, one per line (empty lines and ``%`` lines give none).

    Args:
        text: the program.
        source: its file name, for error messages.
        block_delete: the block-delete switch: on, a block starting with ``/`` is marked
            ``deleted`` (the interpreter skips it); off, the slash is ignored.
    """
    with paused_gc():
        return _tokenize(text, source, block_delete)


def _tokenize(text: str, source: str, block_delete: bool) -> list[Block]:
    blocks: list[Block] = []
    percent = 0
    for number, raw in enumerate(text.split("\n"), start=1):
        line = raw.rstrip("\r")
        stripped = line.strip()
        if stripped.startswith("%"):
            rest = stripped[1:].strip()
            if rest and not (rest.startswith("(") and rest.endswith(")")):
                column = line.index("%") + 2 + (len(stripped[1:]) - len(stripped[1:].lstrip()))
                shown = rest[0] if rest[0].isprintable() else repr(rest[0])
                raise ProgramError(source, number, column, f"unexpected character {shown!r} after '%' (a % line "
                                                           "holds nothing but the %, or a comment)")
            percent += 1
            if percent >= 2:
                break
            continue
        if not stripped:
            continue
        block = _tokenize_line(line, number, source, block_delete)
        if block is not None:
            blocks.append(block)
    return blocks


def _tokenize_line(line: str, number: int, source: str, block_delete: bool) -> Block | None:
    if _SIMPLE.fullmatch(line):
        words = [_new(Word, (a, float(b), b, number, c + 1))
                 for a, b, c in [(m[1], m[2], m.start()) for m in _WORD.finditer(line.upper())]]
        first = words[0]
        n = None
        letters = [w[0] for w in words]
        if "N" in letters:
            if first[0] == "N" and letters.count("N") == 1 and first[1] >= 0 and first[1] == int(first[1]):
                n = int(first[1])
            else:
                return _finish(words, [], number, source, line, False, len(line) - len(line.lstrip()))
        return _new(Block, (number, first[4], line.strip(), tuple(words), (), n, False))
    words: list[Word] = []
    comments: list[str] = []
    pos, end = 0, len(line)
    deleted = False
    m = _SPACE.match(line, pos)
    if m:
        pos = m.end()
    first = pos
    if pos < end and line[pos] == "/":
        deleted = block_delete
        pos += 1
    while pos < end:
        ch = line[pos]
        if ch in " \t\r\f\v":
            pos = _SPACE.match(line, pos).end()
            continue
        if ch == "(":
            close = line.find(")", pos + 1)
            if close < 0:
                raise ProgramError(source, number, pos + 1, "comment '(' not closed on its line")
            inner = line[pos + 1:close]
            if "(" in inner:
                raise ProgramError(source, number, pos + 2 + inner.index("("), "nested comments are not allowed")
            comments.append(inner)
            pos = close + 1
            continue
        if ch == ";":
            comments.append(line[pos + 1:])
            break
        m = _WORD.match(line, pos)
        if m is None:
            if ch.isalpha():
                raise ProgramError(source, number, pos + 1, f"word '{ch.upper()}' without a number")
            if ch == ")":
                raise ProgramError(source, number, pos + 1, "')' without an opening '('")
            shown = ch if ch.isprintable() else repr(ch)
            raise ProgramError(source, number, pos + 1, f"unexpected character {shown!r}: expected a word "
                                                        "(letter and number), a comment or '/' at the block start")
        digits = m.group(2)
        value = float(digits)
        if not math.isfinite(value) or len(digits) > 24:
            raise ProgramError(source, number, pos + 1, f"{m.group(1).upper()}{digits[:30]}: number too long "
                                                        "(at most 24 characters)")
        words.append(Word(m.group(1).upper(), value, digits, number, pos + 1))
        pos = m.end()
    if not words and not comments:
        return None
    return _finish(words, comments, number, source, line, deleted, first)


def _finish(words: list[Word], comments: list[str], number: int, source: str, line: str, deleted: bool,
            first: int) -> Block:
    n = None
    for w in words:
        if w.letter == "N":
            if n is not None:
                raise ProgramError(source, number, w.column, "a second N word in one block")
            if w is not words[0] and not (words[0].letter == "O" and w is words[1]):
                raise ProgramError(source, number, w.column, "the N word must be the first word of its block")
            if w.value < 0 or w.value != int(w.value):
                raise ProgramError(source, number, w.column, f"N{w.text}: the N word is a whole number >= 0")
            n = int(w.value)
    return Block(number, first + 1, line.strip(), tuple(words), tuple(comments), n, deleted)
