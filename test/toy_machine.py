"""A third machine kind, defined entirely here: the proof that a machine is a plugin (one
registry entry plus its own module and files), with no edit of mc-sim itself.

The toy is one rotary axis without a spindle: its angle q (rad) follows a fixed set point
q_set through a first-order lag, dq/dt = (q_set - q) / tau, integrated with explicit
Euler at ``dt``. Its graph has two nodes: sim_clock and the axis; its lockstep engine is the
same integration without ROS. Machine file: ``{toy_axis: {tau: s, q_set: rad}}``;
scenario: the common keys plus ``process: {model: none}``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mc_sim_core.machines import MachineKind
from mc_sim_core.params import from_mapping, param
from mc_sim_core.ros import LockstepParticipant, TopicPublisher, declare_schema, read_schema
from mc_sim_core.topics import Field, Topic
from mc_sim_core.yamlio import check_keys

TOPICS = (Topic("feed/q/joint_states", "sensor_msgs/msg/JointState", "", ("q",), (
    Field("position[0]", "toy.q", "rad", "axis angle"),
    Field("velocity[0]", "toy.w", "rad/s", "axis speed"),
)),)


@dataclass(frozen=True)
class ToyParams:
    tau: float = param("s", "time constant of the axis", gt=0.0)
    q_set: float = param("rad", "angle set point")


def advance(q: float, p: ToyParams, dt: float, steps: int) -> tuple[float, float]:
    """``steps`` Euler steps of dq/dt = (q_set - q) / tau; returns (q, dq/dt) at the end."""
    w = 0.0
    for _ in range(steps):
        w = (p.q_set - q) / p.tau
        q = q + dt * w
    return q, w


class ToyAxisNode(LockstepParticipant):
    """The toy axis as a lockstep participant (no inputs)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "toy_axis"), **kwargs)
        declare_schema(self, ToyParams, "toy")
        self.params = read_schema(self, ToyParams, "toy")
        self.q = 0.0
        self.pub = TopicPublisher(self, TOPICS[0])

    def tick(self, t_ns: int, inputs: dict[str, Any] | None) -> None:
        w = 0.0
        if t_ns > 0:
            self.q, w = advance(self.q, self.params, self.dt, self.substeps)
        self.pub.publish(t_ns, {"toy.q": self.q, "toy.w": w})


# --- the registry's hooks ---------------------------------------------------------------------

def load_machine(data: dict, src: str, path: Path):
    from mc_sim_bringup.scenario import Machine

    check_keys(data, src, "", {"toy_axis"}, {"machine"})
    return Machine(name=str(data.get("machine", path.stem)), source=src,
                   spindle=from_mapping(ToyParams, data["toy_axis"], src, "toy_axis"), feed_x=None, kind="toy")


def load_scenario(path, data, machine, proc, name, namespace, duration, dt, bag, storage):
    from mc_sim_bringup.scenario import finish_scenario
    from mc_sim_process.timeline import Timeline

    check_keys(proc, str(path), "process", set(), set())
    return finish_scenario(path, data, name, namespace, duration, dt, machine, None, "", Timeline((), (), ()),
                           bag, storage)


def graph_parameters(scn, common, *, bag, timeout, real_time_factor, autostart, diagnosis):
    from mc_sim_bringup.graph import add_recorder

    p = scn.machine.spindle
    out = {"toy_axis": {**common, "toy.tau": p.tau, "toy.q_set": p.q_set},
           "sim_clock": {"comm_step": scn.comm_step, "end_time": scn.duration, "participants": [TOPICS[0].name],
                         "timeout": timeout, "real_time_factor": real_time_factor, "autostart": autostart,
                         "lockstep_qos": common["lockstep_qos"]}}
    if bag is not None:
        add_recorder(scn, out, bag, [tp.name for tp in TOPICS] + ["/clock"], common["share_clock"])
    return out


class ToyEngine:
    """The graph's scheme without ROS: tick k advances comm_step / dt steps from tick k-1.
    A :class:`~mc_sim_bringup.engines.recording.Stepper`: mc-sim's one recording loop runs it."""

    def __init__(self, scn) -> None:
        self.scenario = scn
        self.n_rows = scn.n_ticks + 1
        self.period_ns = round(scn.comm_step * 1e9)
        self.q, self.w = np.zeros(self.n_rows), np.zeros(self.n_rows)
        self._k = 1

    def run(self, bag: bool = False, overwrite: bool = False):
        from mc_sim_bringup.engines.recording import Recording, bag_metadata, record_run

        scn = self.scenario
        rec = Recording(topics=TOPICS, metadata=bag_metadata(scn, "lockstep"), events=[], measured=MEASURED,
                        sample_rate=1.0 / scn.comm_step)
        return record_run(scn, self, rec, bag=bag, overwrite=overwrite)

    def advance(self, hi: int):
        scn = self.scenario
        for k in range(self._k, hi):
            self.q[k], self.w[k] = advance(self.q[k - 1], scn.machine.spindle, scn.dt, scn.substeps)
        self._k = max(self._k, hi)
        return hi, None

    def signals(self, lo: int, hi: int) -> dict:
        return {"toy.q": self.q[lo:hi], "toy.w": self.w[lo:hi]}

    def extra(self, n: int) -> dict:
        return {"t": np.arange(n) * self.scenario.comm_step, "h": np.zeros((n, 0)), "passes": np.zeros((0, 5))}


def engine(scn, name: str):
    return ToyEngine(scn), f"toy engine ({name})"


def process_metadata(scn) -> str:
    return json.dumps({})


def summary_rows(res) -> list[str]:
    return ["t s | q rad", f"{res.t[-1]:g} | {res.signals['toy.q'][-1]:.6f}"]


def max_motor_speed(params: ToyParams) -> tuple[float, str]:
    return float("inf"), "no limit"


def motor_per_spindle(params: ToyParams) -> float:
    return 1.0


def describe(scn) -> str:
    return f"toy axis, tau = {scn.machine.spindle.tau:g} s"


def figures(data, window=None, zoom=None) -> dict:
    return {}


MEASURED: tuple[str, ...] = ()

KIND = MachineKind(
    name="toy", description="one rotary axis (test plugin)", file_key="toy_axis", process_model="none",
    spindle_model="none", namespace="toy", truth_teeth=False, figure_signals=("toy.q",),
    hooks={"topics": f"{__name__}:TOPICS", "load_machine": f"{__name__}:load_machine",
           "load_scenario": f"{__name__}:load_scenario", "graph_parameters": f"{__name__}:graph_parameters",
           "engine": f"{__name__}:engine", "process_metadata": f"{__name__}:process_metadata",
           "summary_rows": f"{__name__}:summary_rows", "measured": f"{__name__}:MEASURED",
           "max_motor_speed": f"{__name__}:max_motor_speed", "motor_per_spindle": f"{__name__}:motor_per_spindle",
           "describe": f"{__name__}:describe", "figures": f"{__name__}:figures"},
    nodes={"toy_axis": f"{__name__}:ToyAxisNode"})
