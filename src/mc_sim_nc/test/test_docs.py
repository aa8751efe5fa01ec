"""docs/programs.md holds the subset table generated from the dialect files."""

from __future__ import annotations

from pathlib import Path

from mc_sim_nc.dialect import load_dialect
from mc_sim_nc.docs import stale, subset_table, update_doc

DOC = Path(__file__).resolve().parents[3] / "docs" / "programs.md"


def test_programs_page_matches_the_dialect_files():
    assert not stale(DOC), f"regenerate it: python -m mc_sim_nc.docs {DOC}"


def test_table_follows_the_files(tmp_path):
    mill = load_dialect("fanuc_mill")
    table = subset_table((mill, load_dialect("fanuc_lathe")))
    assert "| G98 | **return to initial Z** | feed per minute |" in table
    assert "| G0 | **rapid** | **rapid** |" in table
    assert "| `fanuc_mill` | G41 | cutter radius compensation is not supported" in table
    page = tmp_path / "p.md"
    page.write_text("x\n<!-- generated: mc_sim_nc subset -->\nold\n<!-- end generated -->\n")
    assert stale(page)
    page.write_text(update_doc(page.read_text()))
    assert not stale(page) and "old" not in page.read_text()
