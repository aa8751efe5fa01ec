"""The one progress bar (mc_sim_core.progress): count, rate and ETA on a terminal (a real
pseudo-terminal here), nothing on a file or pipe or with quiet; the data-set generator's
bar counts simulated seconds and runs."""

from __future__ import annotations

import fcntl
import io
import os
import pty
import re
import struct
import sys
import termios

import pytest

from mc_sim_core.progress import is_terminal, progress


@pytest.fixture
def terminal():
    """(writable stream on a pseudo-terminal, function returning what it showed so far)."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 120, 0, 0))  # 24 x 120 characters
    os.set_blocking(master, False)
    stream = os.fdopen(slave, "w", buffering=1)

    def shown() -> str:
        stream.flush()
        chunks = []
        while True:
            try:
                chunks.append(os.read(master, 65536))
            except BlockingIOError:
                return b"".join(chunks).decode(errors="replace")

    yield stream, shown
    stream.close()
    os.close(master)


def test_bar_on_a_terminal_only(terminal):
    stream, shown = terminal
    assert is_terminal(stream) and not is_terminal(io.StringIO())
    assert list(progress(range(3), desc="runs", unit="run", file=stream)) == [0, 1, 2]
    text = shown()
    assert re.search(r"runs: 100%.*3/3 \[\d\d:\d\d<\d\d:\d\d, .*run/s\]", text), text  # count, ETA, rate
    assert list(progress(range(3), unit="run", file=stream, quiet=True)) == [0, 1, 2]
    assert shown() == ""
    log = io.StringIO()
    with progress(total=2.5, unit=" sim-s", file=log) as bar:
        bar.update(2.5)
    assert log.getvalue() == ""


def test_dataset_bar(terminal, tmp_path, monkeypatch):
    from mc_sim_bringup import dataset as ds

    stream, shown = terminal
    monkeypatch.setattr(sys, "stderr", stream)
    cfg = ds.config_from_mapping({"stationary_min_s": 0.1, "stationary_min_rev": 3.0, "v_min_mm_s": 10.0,
                                  "exit_s": 0.1})
    ds.generate(1, 5, out=tmp_path / "set", bags=False, workers=1, cfg=cfg, progress=True)
    text = shown()
    assert re.search(r"dataset: 100%.* (\d+\.\d)/\1 \[\d\d:\d\d<\d\d:\d\d, .* sim-s/s, 1/1 runs\]", text), text
