"""``mc-sim``: run, check and document scenarios from the command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mc_sim_core.errors import ConfigError, McSimError

DEFAULT_SCENARIO = "example1"


def builtin_config_dir() -> Path:
    """The config directory: ``./config`` in a checkout, else the installed share copy."""
    here = Path.cwd() / "config"
    if (here / "scenarios").is_dir():
        return here
    return Path(sys.prefix) / "share" / "mc_sim_bringup" / "config"


def resolve_scenario(ref: str | None) -> Path:
    """A scenario path from a path or a built-in name (``example1``, ``example2``)."""
    ref = ref or DEFAULT_SCENARIO
    p = Path(ref)
    if p.suffix in (".yaml", ".yml"):
        return p
    cand = builtin_config_dir() / "scenarios" / f"{ref}.yaml"
    if not cand.exists():
        names = sorted(q.stem for q in (builtin_config_dir() / "scenarios").glob("*.yaml"))
        raise ConfigError(ref, "", f"no such scenario file or built-in scenario; built-in: {', '.join(names)}")
    return cand


def _free_path(p: Path) -> Path:
    if not p.exists():
        return p
    i = 2
    while Path(f"{p}-{i}").exists():
        i += 1
    return Path(f"{p}-{i}")


def cmd_run(args: argparse.Namespace) -> int:
    from mc_sim_bringup.engine import DirectEngine
    from mc_sim_bringup.scenario import load_scenario
    from mc_sim_bringup.summary import format_summary

    path = resolve_scenario(args.scenario)
    scn = load_scenario(path, bag=args.out, storage=args.storage)
    if args.out is None and scn.output.bag is not None and not args.overwrite:
        from dataclasses import replace

        scn = replace(scn, output=replace(scn.output, bag=_free_path(scn.output.bag)))
    res = DirectEngine(scn).run(bag=not args.no_bag, overwrite=args.overwrite)
    print(format_summary(res))
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    from mc_sim_bringup.scenario import load_scenario

    scn = load_scenario(resolve_scenario(args.scenario))
    print(f"{scn.source}: ok ({scn.name}: {scn.duration:g} s at dt = {scn.dt:g} s, machine {scn.machine.name}, "
          f"z = {len(scn.process.radii)}, {len(scn.timeline.faults)} fault(s))")
    return 0


def cmd_params(args: argparse.Namespace) -> int:
    from mc_sim_core.params import schema_rows
    from mc_sim_drives.dc_spindle_drive import DcSpindleDriveParams
    from mc_sim_drives.pmsm_feed_drive import PmsmFeedDriveParams
    from mc_sim_process.kienzle import KienzleMaterial

    from mc_sim_core.topics import topic_table_markdown

    if args.what == "topics":
        print(topic_table_markdown())
        return 0
    print("| key | unit | range | default | meaning |\n|---|---|---|---|---|")
    for cls, prefix in ((DcSpindleDriveParams, "main_drive."), (PmsmFeedDriveParams, "feed_x."),
                        (KienzleMaterial, "<material>.")):
        for row in schema_rows(cls, prefix):
            print("| " + " | ".join(f"`{row[0]}`" if i == 0 else row[i] for i in range(5)) + " |")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="mc-sim", description="mc-sim: machine-tool drive and process emulator")
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run a scenario with the direct engine and write a rosbag2 bag")
    r.add_argument("scenario", nargs="?", help=f"scenario YAML or built-in name (default: {DEFAULT_SCENARIO})")
    r.add_argument("--out", type=Path, help="bag directory (default: runs/<scenario name>, numbered if taken)")
    r.add_argument("--storage", choices=("mcap", "sqlite3"), help="bag storage (default: from scenario, mcap)")
    r.add_argument("--no-bag", action="store_true", help="run and summarize only")
    r.add_argument("--overwrite", action="store_true", help="replace an existing bag at --out")
    r.set_defaults(fn=cmd_run)
    c = sub.add_parser("check", help="validate a scenario and everything it references")
    c.add_argument("scenario", nargs="?")
    c.set_defaults(fn=cmd_check)
    p = sub.add_parser("params", help="print the parameter or topic table (Markdown)")
    p.add_argument("what", choices=("params", "topics"), nargs="?", default="params")
    p.set_defaults(fn=cmd_params)
    return ap


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``mc-sim``; returns the exit code (2 for bad input, 3 for a blow-up)."""
    args = build_parser().parse_args(argv)
    try:
        return args.fn(args)
    except ConfigError as exc:
        print(f"mc-sim: configuration error: {exc}", file=sys.stderr)
        return 2
    except McSimError as exc:
        print(f"mc-sim: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print("mc-sim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
