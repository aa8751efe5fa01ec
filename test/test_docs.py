"""The docs as a newcomer reads them: generated tables up to date with the code, links that
resolve, a README that stays short, nothing pointing outside the repository."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from graph_helpers import ROOT
from mc_sim_bringup.docs_tables import render, stale_blocks, update_blocks

DOCS = sorted([ROOT / "README.md", *(ROOT / "docs").glob("*.md"), *(ROOT / "src").glob("*/README.md")])
GENERATED = [p for p in DOCS if "<!-- generated: mc-sim params" in p.read_text(encoding="utf-8")]


@pytest.mark.parametrize("path", GENERATED, ids=lambda p: str(p.relative_to(ROOT)))
def test_generated_tables_match_the_code(path):
    """Every ``mc-sim params`` block is what the code generates now (regenerate with
    ``mc-sim params --update-docs FILE``)."""
    assert stale_blocks(path) == [], f"{path}: run `.venv/bin/mc-sim params --update-docs {path}`"


def test_a_stale_table_is_found(tmp_path):
    """A table edited by hand (or left behind by a code change) is reported by
    ``mc-sim params --check-docs`` with exit code 1, and ``--update-docs`` repairs it."""
    doc = tmp_path / "t.md"
    good = "x\n<!-- generated: mc-sim params topics -->\n" + render("topics") + "\n<!-- end generated -->\n"
    doc.write_text(good.replace("armature current I_A (measured)", "armature current"), encoding="utf-8")
    assert stale_blocks(doc) == ["mc-sim params topics"]
    mc_sim = [sys.executable, "-m", "mc_sim_bringup.cli"]
    p = subprocess.run([*mc_sim, "params", "--check-docs", str(doc)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 1 and "stale generated block `mc-sim params topics`" in p.stderr, p.stderr
    p = subprocess.run([*mc_sim, "params", "--update-docs", str(doc)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and doc.read_text(encoding="utf-8") == good == update_blocks(good)


def test_every_package_readme_lists_its_nodes_parameters():
    """Each package with nodes has a README whose generated block covers exactly its nodes."""
    from mc_sim_bringup.graph import NODES

    for pkg in sorted({spec[0] for spec in NODES.values()}):
        text = (ROOT / "src" / pkg / "README.md").read_text(encoding="utf-8")
        (args,) = re.findall(r"<!-- generated: mc-sim params nodes ([^>]*?) -->", text)
        assert sorted(args.split()) == sorted(n for n, spec in NODES.items() if spec[0] == pkg), pkg


def _slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    s = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return s.replace(" ", "-")


def test_links_resolve():
    """Every relative link of the README, the docs and the package READMEs names a file of
    the repository, and every ``#anchor`` a heading of that file."""
    bad = []
    for doc in DOCS:
        text = doc.read_text(encoding="utf-8")
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            if re.match(r"[a-z]+://", target):
                continue
            file, _, anchor = target.partition("#")
            dest = (doc.parent / file).resolve() if file else doc
            if not dest.exists():
                bad.append(f"{doc.relative_to(ROOT)}: {target} (no such file)")
            elif anchor and dest.suffix == ".md":
                slugs = {_slug(h) for h in re.findall(r"^#+ (.+)$", dest.read_text(encoding="utf-8"), re.M)}
                if anchor not in slugs:
                    bad.append(f"{doc.relative_to(ROOT)}: {target} (no such heading)")
    assert bad == []


def test_readme_is_short_and_nothing_points_outside_the_repository():
    """The README stays an entry page (at most 150 lines); no tracked file refers to a path
    outside the repository (the seeds and spec of the authors' workspace are not shipped)."""
    assert len((ROOT / "README.md").read_text(encoding="utf-8").splitlines()) <= 150
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    outside_path = "/".join(("..", "shared"))  # spelled apart so that this file does not name it
    outside = [f for f in files if (ROOT / f).is_file()
               and outside_path in (ROOT / f).read_text(encoding="utf-8", errors="replace")]
    assert outside == []


def test_pytest_ini_lists_only_test_folders_that_exist():
    text = (ROOT / "pytest.ini").read_text(encoding="utf-8")
    block = text.split("testpaths =", 1)[1].split("\n# ", 1)[0]
    paths = [line.strip() for line in block.splitlines()[1:] if line.startswith("    ")]
    assert paths and all((ROOT / p).is_dir() for p in paths), paths


DIAGNOSIS = ROOT / "docs" / "diagnosis.md"


def test_the_detector_template_on_the_page_runs(tmp_path, monkeypatch, capsys):
    """The first-hour template of docs/diagnosis.md is examples/detector_template.py, byte
    for byte, and the page's commands score it: saved as my_first_detector.py, `mc-sim score
    --detector my_first_detector.py:WindowDrop` on a small data set writes its report into
    score/my_first_detector.WindowDrop beside the built-in detector's."""
    from mc_sim_bringup.cli import main as cli_main

    text = DIAGNOSIS.read_text(encoding="utf-8")
    block = text.split("<!-- template: examples/detector_template.py -->\n", 1)[1].split("<!-- end template -->", 1)[0]
    assert block.startswith("```python\n") and block.endswith("\n```\n"), block[:40]
    code = block[len("```python\n"):-len("```\n")]
    assert code == (ROOT / "examples" / "detector_template.py").read_text(encoding="utf-8")
    assert "mc-sim score --dataset runs/ds --detector my_first_detector.py:WindowDrop" in text
    monkeypatch.chdir(tmp_path)
    (tmp_path / "my_first_detector.py").write_text(code)
    (tmp_path / "small.yaml").write_text("dataset:\n  stationary_min_s: 0.1\n  stationary_min_rev: 3.0\n"
                                         "  v_min_mm_s: 10.0\n  exit_s: 0.1\n")
    assert cli_main(["dataset", "--n", "2", "--seed", "5", "--out", "runs/ds", "--workers", "1", "--quiet",
                     "--config", "small.yaml"]) == 0
    for det in ("tooth_breakage", "my_first_detector.py:WindowDrop"):
        assert cli_main(["score", "--dataset", "runs/ds", "--detector", det, "--no-figures", "--quiet"]) == 0
    rep = json.loads((tmp_path / "runs/ds/score/my_first_detector.WindowDrop/report.json").read_text())
    assert rep["detector"] == "my_first_detector.py:WindowDrop" and rep["summary"]["runs"] == 2
    assert rep["summary"]["broken"] == 1 and rep["summary"]["cutting_h"] > 0
    assert (tmp_path / "runs/ds/score/tooth_breakage/report.md").is_file()


def test_label_columns_table_lists_every_label_in_order():
    from mc_sim_bringup.dataset.labels import LABEL_COLUMNS

    section = DIAGNOSIS.read_text(encoding="utf-8").split("\n## Label columns\n", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| `")]
    assert tuple(re.match(r"\| `([^`]+)`", r).group(1) for r in rows) == LABEL_COLUMNS


def test_the_generator_format_named_is_the_codes():
    from mc_sim_bringup.dataset.labels import GENERATOR_FORMAT

    text = " ".join(DIAGNOSIS.read_text(encoding="utf-8").split())
    assert f"`GENERATOR_FORMAT` (`dataset/labels.py`, now {GENERATOR_FORMAT})" in text
