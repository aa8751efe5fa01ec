"""mc_sim_diag.plots on a real bag written by `mc-sim run` (Example 2 shortened to 1.2 s)."""

from __future__ import annotations

import argparse
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
import yaml

import matplotlib

matplotlib.use("Agg")

from mc_sim_diag import plots  # noqa: E402
from mc_sim_diag.bagio import BagError, read_bag  # noqa: E402

ZOOM = (0.9, 0.95)


def png_info(path: Path) -> tuple[int, int, dict[str, str]]:
    """(width, height, text chunks) of a PNG; asserts the file is a well-formed PNG."""
    raw = path.read_bytes()
    assert raw[:8] == b"\x89PNG\r\n\x1a\n", path
    pos, text, size, kinds = 8, {}, None, []
    while pos < len(raw):
        n, kind = struct.unpack(">I4s", raw[pos:pos + 8])
        body = raw[pos + 8:pos + 8 + n]
        (crc,) = struct.unpack(">I", raw[pos + 8 + n:pos + 12 + n])
        assert zlib.crc32(kind + body) == crc, f"bad CRC in {kind!r} of {path}"
        kinds.append(kind)
        if kind == b"IHDR":
            size = struct.unpack(">II", body[:8])
        elif kind == b"tEXt":
            key, _, value = body.partition(b"\0")
            text[key.decode("latin-1")] = value.decode("latin-1")
        pos += 12 + n
    assert kinds[0] == b"IHDR" and kinds[-1] == b"IEND" and b"IDAT" in kinds
    return size[0], size[1], text


@pytest.fixture(scope="module")
def data(bag):
    return read_bag(bag)


@pytest.fixture(scope="module")
def written(bag):
    """The CLI entry point run once: default --out (<bag>/plots) and a --zoom window."""
    assert plots.main([str(bag), "--zoom", str(ZOOM[0]), str(ZOOM[1])]) == 0
    return sorted((bag / "plots").glob("*.png"))


def test_cli_writes_valid_pngs_of_reasonable_size(bag, written):
    names = [p.name for p in written]
    assert names == ["example2_a_speed_feed.png", "example2_b_torque_force.png", "example2_c_currents.png",
                     "example2_d_zoom.png", "example2_f_fault_window.png"]  # no /diagnostics: no status figure
    for p in written:
        w, h, text = png_info(p)
        assert w == 1500 and 800 <= h <= 1400, (p.name, w, h)  # 10 in wide at 150 dpi
        assert 30_000 < p.stat().st_size < 2_000_000, p.name
        assert text["Source"] == str(bag)


def test_zoom_window_is_honoured(written):
    xlim = {p.name: png_info(p)[2]["mc_sim.xlim"] for p in written}
    assert tuple(map(float, xlim["example2_d_zoom.png"].split())) == pytest.approx(ZOOM)
    assert tuple(map(float, xlim["example2_a_speed_feed.png"].split())) == pytest.approx((0.0, 1.2))
    assert tuple(map(float, xlim["example2_f_fault_window.png"].split())) == pytest.approx((0.8, 1.2))


def test_default_zoom_is_five_tooth_periods_of_the_stationary_cut(data):
    period = 60.0 / (1200 * 6)
    t0, t1 = plots.default_zoom(data)
    # longest stationary fault-free phase is 0.4-1.0 s (fault at 1.0 s): its last 5 tooth periods
    assert (t0, t1) == pytest.approx((1.0 - 5 * period, 1.0))
    figs = plots.build_figures(data)
    assert figs["d_zoom"].axes[0].get_xlim() == pytest.approx((t0, t1))
    # without scenario metadata: the last 50 ms of the run
    bare = read_bag(data.path, topics=["spindle/joint_states", "feed/x/joint_states"])
    bare.metadata = {}
    assert plots.default_zoom(bare) == pytest.approx((1.15, 1.2))


def test_overview_window_and_bad_windows(data):
    figs = plots.build_figures(data, window=(0.5, 1.1), zoom=ZOOM)
    for key in ("a_speed_feed", "b_torque_force", "c_currents"):
        assert all(ax.get_xlim() == pytest.approx((0.5, 1.1)) for ax in figs[key].axes), key
    with pytest.raises(ValueError, match="T0 < T1"):
        plots.build_figures(data, zoom=(1.0, 0.9))
    with pytest.raises(BagError, match="holds no samples"):
        plots.build_figures(data, zoom=(5.0, 6.0))


def test_fault_marker_on_the_current_plot(data):
    figs = plots.build_figures(data, zoom=ZOOM)
    ax = figs["c_currents"].axes[0]
    labels = ax.get_legend_handles_labels()[1]
    assert "true fault: tooth breakage of tooth 5 at 1.000 s" in labels
    assert all(any(np.allclose(line.get_xdata(), 1.0) for line in a.get_lines()) for a in figs["c_currents"].axes)


def test_diagnosis_figure_when_a_diagnostic_array_topic_exists(bag, tmp_path_factory, tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    dst = tmp_path / "diag_bag"
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    w = Writer(dst, version=9)
    w.open()
    for k, v in info["custom_data"].items():
        w.set_custom_data(k, v)
    with AnyReader([bag], default_typestore=ts) as r:
        conns = {c.id: w.add_connection(c.topic, c.msgtype, typestore=ts) for c in r.connections}
        for c, ns, raw in r.messages():
            w.write(conns[c.id], ns, raw)
    conn = w.add_connection("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", typestore=ts)
    for k in range(61):  # 20 ms
        ns = k * 20_000_000
        level = 2 if ns >= 1_040_000_000 else 0
        hdr = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                                       frame_id="")
        st = [T["diagnostic_msgs/msg/DiagnosticStatus"](level=level, name="mc5/tool_breakage", message="",
                                                        hardware_id="mc5", values=[])]
        w.write(conn, ns, ts.serialize_cdr(T["diagnostic_msgs/msg/DiagnosticArray"](header=hdr, status=st),
                                           conn.msgtype))
    w.close()

    d = read_bag(dst)
    with matplotlib.rc_context(plots._STYLE):
        fig = plots.fig_diagnosis(d, (0.0, 1.2))
    assert fig is not None
    titles = [ax.get_title() for ax in fig.axes]
    assert any("delay 40 ms" in t for t in titles), titles
    out = tmp_path / "e.png"
    fig.savefig(out, dpi=plots.DPI)
    w_px, h_px, _ = png_info(out)
    assert w_px == 1500 and 400 < h_px < 1000
    assert plots.fig_diagnosis(read_bag(bag), (0.0, 1.2)) is None


def test_cli_wiring_and_errors(tmp_path, capsys):
    ap = argparse.ArgumentParser(prog="mc-sim")
    sub = ap.add_subparsers(dest="cmd", required=True)
    plots.add_parser(sub)
    args = ap.parse_args(["plot", "some/bag", "--zoom", "0.9", "0.95", "--out", "x"])
    assert args.fn is plots.cmd_plot and args.zoom == [0.9, 0.95] and args.out == Path("x")
    assert args.window is None
    assert plots.main([str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err
    assert "missing" in err and "does not exist" in err
    with pytest.raises(BagError):
        plots.render(tmp_path / "missing", tmp_path / "out")
    assert not (tmp_path / "out").exists()
