"""``mc-sim``: run, check and document scenarios from the command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mc_sim_core.errors import ConfigError, McSimError

DEFAULT_SCENARIO = "example1"


def builtin_config_dir() -> Path:
    """The config directory: ``./config`` in a checkout, else the installed share copy
    (pip or colcon install, :func:`mc_sim_bringup.share.config_dir`)."""
    from mc_sim_bringup.share import config_dir

    return config_dir()


def resolve_scenario(ref: str | None) -> Path:
    """A scenario path from a path or a built-in name (``example1``, ``example2``)."""
    ref = ref or DEFAULT_SCENARIO
    p = Path(ref)
    if p.suffix in (".yaml", ".yml"):
        return p
    cand = builtin_config_dir() / "scenarios" / f"{ref}.yaml"
    if not cand.exists():
        where = builtin_config_dir() / "scenarios"
        names = sorted(q.stem for q in where.glob("*.yaml"))
        raise ConfigError(ref, "", f"no such scenario file or built-in scenario; built-in ({where}): "
                          f"{', '.join(names) or 'none: the package data is not installed there'}")
    return cand


def _free_path(p: Path) -> Path:
    if not p.exists():
        return p
    i = 2
    while Path(f"{p}-{i}").exists():
        i += 1
    return Path(f"{p}-{i}")


ENGINES = ("graph", "processes", "direct", "lockstep")


def cmd_run(args: argparse.Namespace) -> int:
    from mc_sim_bringup.scenario import load_scenario
    from mc_sim_bringup.summary import format_summary

    path = resolve_scenario(args.scenario)
    scn = load_scenario(path, bag=args.out, storage=args.storage)
    if args.out is None and scn.output.bag is not None and not args.overwrite:
        from dataclasses import replace

        scn = replace(scn, output=replace(scn.output, bag=_free_path(scn.output.bag)))
    bag = None if args.no_bag else scn.output.bag
    if args.engine in ("direct", "lockstep"):
        from mc_sim_core.machines import machine_kind

        engine, label = machine_kind(scn.kind).hook("engine")(scn, args.engine)
        res = engine.run(bag=bag is not None, overwrite=args.overwrite)
    else:
        if bag is None:
            raise ConfigError(str(path), "output.bag", f"--engine {args.engine} summarizes from the recorded bag; "
                              "drop --no-bag")
        if bag.exists():
            if not args.overwrite:
                raise ConfigError(str(bag), "output.bag", "bag directory exists already; choose another --out "
                                  "or pass --overwrite")
            import shutil

            shutil.rmtree(bag)
        if args.engine == "graph":
            from mc_sim_bringup.graph import InProcessGraph

            with InProcessGraph(scn, bag=bag, real_time_factor=args.real_time_factor,
                                diagnosis=args.diagnosis) as graph:
                out = graph.run()
                if args.diagnosis:
                    from mc_sim_bringup.summary import alarm_lines

                    diag = alarm_lines(graph.nodes["tool_diagnosis"].detector, scn.duration)
            if out.exit_code != 0:
                raise SimulationStopped(out.error or f"sim_clock exit code {out.exit_code}")
            wall, label = out.wall_s, "ROS 2 node graph (one process)"
        else:
            from mc_sim_bringup.supervisor import run_processes

            out = run_processes(scn, bag=bag, real_time_factor=args.real_time_factor, diagnosis=args.diagnosis)
            wall, label = out.wall_s, f"ROS 2 node graph (one process per node, logs in {out.log_dir})"
        from mc_sim_bringup.summary import result_from_bag

        res = result_from_bag(scn, bag, wall)
    print(format_summary(res, label))
    if args.diagnosis:
        if args.engine in ("direct", "lockstep"):
            diag = [f"diagnosis: none (--diagnosis runs the tool_diagnosis node of the node graph; --engine "
                    f"{args.engine} has no nodes)"]
        elif args.engine != "graph":
            from mc_sim_bringup.summary import diagnosis_lines

            diag = diagnosis_lines(bag)
        print("\n".join(diag))
    return 0


class SimulationStopped(McSimError):
    """The node graph stopped before its end time."""


def cmd_ros_params(args: argparse.Namespace) -> int:
    from mc_sim_bringup.graph import write_params_file
    from mc_sim_bringup.scenario import load_scenario

    scn = load_scenario(resolve_scenario(args.scenario))
    from mc_sim_bringup.graph import graph_parameters

    path = write_params_file(scn, args.output, bag=args.bag, diagnosis=args.diagnosis)
    print(f"wrote {path}: parameters of {', '.join(graph_parameters(scn, bag=args.bag, diagnosis=args.diagnosis))}")
    return 0


def cmd_recover(args: argparse.Namespace) -> int:
    from mc_sim_bringup.recover import recover

    out, counts = recover(args.bag, args.out)
    total = sum(counts.values())
    print(f"recovered {total} messages on {len(counts)} topics into {out}:")
    for topic, n in sorted(counts.items()):
        print(f"  {topic}: {n}")
    return 0


def cmd_summary(args: argparse.Namespace) -> int:
    from mc_sim_diag.bagio import BagError, read_bag

    from mc_sim_bringup.scenario import load_scenario
    from mc_sim_bringup.summary import format_summary, result_from_bag

    bag = args.bag
    if args.scenario is not None:
        path = resolve_scenario(args.scenario)
    else:
        meta = read_bag(bag, topics=[]).metadata
        ref = meta.get("mc_sim.scenario_file")
        if not ref:
            raise BagError(bag, "the bag names no scenario file (metadata mc_sim.scenario_file); pass --scenario FILE")
        path = Path(ref)
        if not path.exists():
            raise BagError(bag, f"its scenario file {ref} does not exist (here); pass --scenario FILE")
    scn = load_scenario(path)
    res = result_from_bag(scn, bag)
    engine = read_bag(bag, topics=[]).metadata.get("mc_sim.engine", "unknown engine")
    print(format_summary(res, f"from bag ({engine})"))
    from mc_sim_bringup.summary import diagnosis_lines

    for line in diagnosis_lines(bag):
        print(line)
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    from mc_sim_core.machines import machine_kind

    from mc_sim_bringup.scenario import load_scenario

    scn = load_scenario(resolve_scenario(args.scenario))
    print(f"{scn.source}: ok ({scn.name}: {scn.duration:g} s at dt = {scn.dt:g} s, machine {scn.machine.name}, "
          + machine_kind(scn.kind).hook("describe")(scn)
          + f", {len(scn.timeline.faults)} fault(s))")
    return 0


def cmd_params(args: argparse.Namespace) -> int:
    from mc_sim_bringup import docs_tables

    if args.check_docs or args.update_docs:
        files = args.check_docs or args.update_docs
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            raise ConfigError(", ".join(missing), "(file)", "no such Markdown file")
        if args.update_docs:
            for f in files:
                text = f.read_text(encoding="utf-8")
                new = docs_tables.update_blocks(text)
                if new != text:
                    f.write_text(new, encoding="utf-8")
                    print(f"updated {f}")
            return 0
        stale = [(f, cmd) for f in files for cmd in docs_tables.stale_blocks(f)]
        for f, cmd in stale:
            print(f"{f}: stale generated block `{cmd}` (mc-sim params --update-docs {f})", file=sys.stderr)
        return 1 if stale else 0
    if args.names and args.what != "nodes":
        raise ConfigError("mc-sim params", "names", "only `mc-sim params nodes` takes node names")
    print(docs_tables.render(args.what, args.names))
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="mc-sim", description="mc-sim: machine-tool drive and process emulator")
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run a scenario (default: the ROS 2 node graph) and write a rosbag2 bag")
    r.add_argument("scenario", nargs="?", help=f"scenario YAML or built-in name (default: {DEFAULT_SCENARIO})")
    r.add_argument("--out", type=Path, help="bag directory (default: runs/<scenario name>, numbered if taken)")
    r.add_argument("--storage", choices=("mcap", "sqlite3"), help="bag storage (default: from scenario, mcap)")
    r.add_argument("--no-bag", action="store_true", help="run and summarize only")
    r.add_argument("--overwrite", action="store_true", help="replace an existing bag at --out")
    r.add_argument("--engine", choices=ENGINES, default="graph",
                   help="graph: the ROS 2 nodes in one process (default); processes: one OS process per node; "
                   "direct: compiled tight loop, no ROS; lockstep: the graph's coupling without ROS")
    r.add_argument("--real-time-factor", type=float, default=0.0,
                   help="node graph only: pace to this multiple of real time (0: as fast as possible)")
    r.add_argument("--diagnosis", action="store_true",
                   help="node graph only: also run the tool_diagnosis node and record /diagnostics")
    r.set_defaults(fn=cmd_run)
    rp = sub.add_parser("ros-params", help="write the ros__parameters YAML of every node for a scenario")
    rp.add_argument("scenario", nargs="?")
    rp.add_argument("-o", "--output", type=Path, required=True, help="params file to write")
    rp.add_argument("--bag", type=Path, help="bag directory for the bag_recorder section (default: none)")
    rp.add_argument("--diagnosis", action="store_true",
                    help="also the tool_diagnosis section (the scenario's tooth count and gear ratio) and "
                    "/diagnostics in the bag_recorder's topics")
    rp.set_defaults(fn=cmd_ros_params)
    c = sub.add_parser("check", help="validate a scenario and everything it references")
    c.add_argument("scenario", nargs="?")
    c.set_defaults(fn=cmd_check)
    sm = sub.add_parser("summary", help="print the run summary of a recorded (or recovered) bag, with what it lacks")
    sm.add_argument("bag", type=Path, help="bag directory")
    sm.add_argument("--scenario", help="scenario YAML or built-in name (default: the one the bag names)")
    sm.set_defaults(fn=cmd_summary)
    rc = sub.add_parser("recover", help="rebuild a complete bag from the MCAP file of a recorder killed hard")
    rc.add_argument("bag", type=Path, help="the incomplete bag directory (or its .mcap file)")
    rc.add_argument("--out", type=Path, help="output bag directory (default: <bag>-recovered)")
    rc.set_defaults(fn=cmd_recover)
    p = sub.add_parser("params", help="print a parameter or topic table (Markdown), or check the docs' tables")
    p.add_argument("what", choices=("params", "topics", "lathe-params", "lathe-topics", "nodes"), nargs="?",
                   default="params", help="model parameters (params, lathe-params), topics, or the ROS "
                   "parameters of nodes (nodes [NAME ...])")
    p.add_argument("names", nargs="*", help="nodes: only these nodes (default: all)")
    p.add_argument("--check-docs", type=Path, nargs="+", metavar="MD",
                   help="exit 1 naming every generated block of these files that differs from the code")
    p.add_argument("--update-docs", type=Path, nargs="+", metavar="MD",
                   help="rewrite the generated blocks of these files from the code")
    p.set_defaults(fn=cmd_params)
    from mc_sim_diag.plots import add_parser as add_plot_parser
    from mc_sim_diag.export import add_parser as add_export_parser
    from mc_sim_diag.scoring import add_parser as add_score_parser

    from mc_sim_bringup.dataset import add_parser as add_dataset_parser

    add_plot_parser(sub)
    add_dataset_parser(sub)
    add_score_parser(sub)
    add_export_parser(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``mc-sim``; returns the exit code: 2 for bad input (configuration,
    bag or file errors), 3 for a run that failed (numerical blow-up, a node that stopped),
    1 for anything unexpected (one line; ``MC_SIM_TRACEBACK=1`` shows the traceback)."""
    import os

    from mc_sim_bringup.recover import RecoveryError
    from mc_sim_diag.bagio import BagError

    from mc_sim_core.machines import load_plugins

    args = build_parser().parse_args(argv)
    try:
        load_plugins()  # plugin machine kinds ($MC_SIM_PLUGINS, entry points)
        return args.fn(args)
    except ConfigError as exc:
        print(f"mc-sim: configuration error: {exc}", file=sys.stderr)
        return 2
    except (BagError, RecoveryError) as exc:
        print(f"mc-sim {args.cmd}: {exc}", file=sys.stderr)
        return 2
    except McSimError as exc:
        print(f"mc-sim: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print("mc-sim: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of our output went away (`mc-sim params | head`): not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit
        return 0
    except OSError as exc:  # a file or directory the command could not create, read or write
        where = exc.filename if exc.filename is not None else "(file)"
        print(f"mc-sim {args.cmd}: {where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"mc-sim {args.cmd}: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - the CLI never ends in a traceback
        if os.environ.get("MC_SIM_TRACEBACK"):
            raise
        print(f"mc-sim {args.cmd}: unexpected error {type(exc).__name__}: {' '.join(str(exc).split())} "
              "(MC_SIM_TRACEBACK=1 shows the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
