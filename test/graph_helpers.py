"""Helpers of the node-graph tests: private domain ids, short scenarios, bag reading."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from mc_sim_bringup.graph import InProcessGraph
from mc_sim_bringup.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
TS = get_typestore(Stores.ROS2_JAZZY)
_DOMAIN = [int(os.environ.get("ROS_DOMAIN_ID", "7"))]
#: the domain ids the graphs of a session cycle through; MC_SIM_TEST_DOMAINS=LO-HI gives
#: another range, so that two test sessions on one machine never share a domain
_RANGE = tuple(int(v) for v in os.environ.get("MC_SIM_TEST_DOMAINS", "101-200").split("-"))


def fresh_domain() -> int:
    """A domain id per graph, so graphs of one test session never see each other's history."""
    lo, hi = _RANGE  # 101..200 by default (the ROS default range goes to 232 on Linux)
    _DOMAIN[0] = _DOMAIN[0] % (hi - lo + 1) + 1
    return lo - 1 + _DOMAIN[0]


def short(name: str, duration: float, **kw):
    scn = load_scenario(ROOT / "config" / "scenarios" / f"{name}.yaml")
    return replace(scn, duration=duration, **kw)


def read(path: Path) -> dict[str, list]:
    out: dict[str, list] = {}
    with AnyReader([path], default_typestore=TS) as reader:
        for conn, ts, raw in reader.messages():
            out.setdefault(conn.topic, []).append((ts, reader.deserialize(raw, conn.msgtype)))
    return out


def run_graph(scn, bag: Path | None, **kw):
    with InProcessGraph(scn, bag=bag, domain_id=fresh_domain(), **kw) as g:
        return g.run(wall_limit=300)


def cpu_hog(n: int = 2) -> list[subprocess.Popen]:
    """``n`` busy processes competing with the graph for the cores (kill them when done)."""
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
