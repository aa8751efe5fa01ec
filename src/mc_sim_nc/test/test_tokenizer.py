"""Tokenizer: words with line and column, comments, %, O/N words, block delete, refusals."""

from __future__ import annotations

import pytest

from mc_sim_nc.errors import ProgramError
from mc_sim_nc.tokenizer import decode_program, read_program, tokenize


def test_words_carry_line_and_column_and_are_case_insensitive():
    blocks = tokenize("%\nO0100 (NAME)\nn10 g01 x 10.5 Y-.5 f100 ; rest\n%\nG0 X999\n", "p.nc")
    assert [b.line for b in blocks] == [2, 3]          # after the second % nothing is read
    words = blocks[1].words
    assert [(w.letter, w.value, w.column) for w in words] == [
        ("N", 10.0, 1), ("G", 1.0, 5), ("X", 10.5, 9), ("Y", -0.5, 16), ("F", 100.0, 21)]
    assert blocks[1].n == 10
    assert blocks[1].comments == (" rest",)
    assert blocks[0].comments == ("NAME",)
    assert words[1].code == "G1"


def test_codes_are_named_without_leading_zeros():
    (block,) = tokenize("G00 G43.4 M030")
    assert [w.code for w in block.words] == ["G0", "G43.4", "M30"]


def test_block_delete_switch():
    text = "G0 X1\n/G0 X2\n"
    assert [b.deleted for b in tokenize(text, block_delete=True)] == [False, True]
    assert [b.deleted for b in tokenize(text, block_delete=False)] == [False, False]


@pytest.mark.parametrize("text, line, column, phrase", [
    ("G0 X1\nG1 (open comment\n", 2, 4, "not closed"),
    ("G0 X1\n  G1 X#1\n", 2, 6, "without a number"),
    ("G0 X1 #1\n", 1, 7, "unexpected character"),
    ("G0 X[1+2]\n", 1, 4, "without a number"),
    ("G0 X1 )\n", 1, 7, "without an opening"),
    ("G1 (a (b) c)\n", 1, 7, "nested"),
    ("N10 G1 N20\n", 1, 8, "second N"),
    ("G1 N20\n", 1, 4, "first word"),
    ("X" + "9" * 30 + "\n", 1, 1, "too long"),
])
def test_bad_text_names_line_and_column(text, line, column, phrase):
    with pytest.raises(ProgramError) as err:
        tokenize(text, "bad.nc")
    assert (err.value.line, err.value.column) == (line, column)
    assert phrase in str(err.value) and str(err.value).startswith(f"bad.nc: line {line}, column {column}:")


def test_binary_and_non_utf8_are_refused_with_position(tmp_path):
    path = tmp_path / "bin.nc"
    path.write_bytes(b"G0 X1\nG1\x00X2\n")
    with pytest.raises(ProgramError, match=r"line 2, column 3: not a text file: a NUL byte"):
        read_program(path)
    with pytest.raises(ProgramError, match=r"line 1, column 4: not a text file: byte 0xff"):
        decode_program(b"G0 \xffX1", "x.nc")


def test_missing_file_is_a_program_error(tmp_path):
    with pytest.raises(ProgramError, match="cannot read the program"):
        read_program(tmp_path / "nope.nc")
