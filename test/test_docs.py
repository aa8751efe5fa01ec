"""The docs as a newcomer reads them: generated tables up to date with the code, links that
resolve, a README that stays short, nothing pointing outside the repository."""

from __future__ import annotations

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
