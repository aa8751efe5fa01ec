"""Start a plugin machine's node by its class: ``python -m mc_sim_bringup.run_node
module:Class --ros-args ...`` (what the one-process-per-node supervisor runs for a node a
registered machine kind names in ``MachineKind.nodes``; the shared nodes have console
scripts). Exit codes as every mc-sim node's (:func:`mc_sim_core.ros.spin_node`)."""

from __future__ import annotations

import sys

from mc_sim_core.machines import named
from mc_sim_core.ros import spin_node


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or ":" not in args[0]:
        print("usage: python -m mc_sim_bringup.run_node module:Class [--ros-args ...]", file=sys.stderr)
        return 2
    try:
        cls = named(args[0])
    except (ImportError, AttributeError) as exc:
        print(f"mc_sim_bringup.run_node: {args[0]}: {exc}", file=sys.stderr)
        return 2
    return spin_node(cls, ["run_node", *args[1:]])


if __name__ == "__main__":
    sys.exit(main())
