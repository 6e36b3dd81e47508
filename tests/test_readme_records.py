"""The README's measured numbers are copies of committed records (tools/readme_records.py)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("readme_records", ROOT / "tools" / "readme_records.py")
records = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(records)

REPORT = "# Report\n\nintro\n\n| a | b |\n|---|---|\n| 1 | 2 |\n\ntext\n| c |\n|---|\n| 3 |\n"


def _root(tmp_path: Path) -> Path:
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "report.md").write_text(REPORT)
    (tmp_path / "docs" / "out.txt").write_text("$ python bench.py\nrow 1\n")
    return tmp_path


def test_tables_are_found_in_order():
    assert records.tables(REPORT) == ["| a | b |\n|---|---|\n| 1 | 2 |\n", "| c |\n|---|\n| 3 |\n"]


def test_sync_replaces_stale_bodies_and_check_names_them(tmp_path):
    root = _root(tmp_path)
    readme = ("## Results\n\n<!-- record: docs/report.md table 2 -->\n| c |\n|---|\n| 9 |\n<!-- /record -->\n\n"
              "<!-- record: docs/out.txt -->\nold\n<!-- /record -->\n")
    assert records.stale(readme, root) == ["docs/report.md table 2", "docs/out.txt"]
    new = records.sync(readme, root)
    assert "| 3 |" in new and "| 9 |" not in new
    assert "```text\n$ python bench.py\nrow 1\n```\n<!-- /record -->" in new
    assert records.stale(new, root) == []
    assert records.sync(new, root) == new  # in step: nothing changes


def test_bad_blocks_name_the_spec(tmp_path):
    root = _root(tmp_path)
    with pytest.raises(FileNotFoundError, match=r"docs/missing\.md"):
        records.render("docs/missing.md table 1", root)
    with pytest.raises(ValueError, match="has 2 table"):
        records.render("docs/report.md table 3", root)


def test_unrecorded_finds_tables_and_outputs_outside_blocks():
    readme = ("## Usage\n| free | table |\n## Results\n<!-- record: x.md table 1 -->\n| ok |\n<!-- /record -->\n"
              "| typed by hand |\n```bash\nmake demo\n```\n```text\nprinted\n```\n## Design\n| free |\n")
    assert records.unrecorded(readme) == ["| typed by hand |", "```text"]


def test_readme_record_blocks_are_in_step_with_the_committed_records():
    """Whoever commits a new record or report runs `tools/readme_records.py` and commits the README."""
    readme = (ROOT / "README.md").read_text()
    assert records.BLOCK.search(readme), "the README has no record block"
    assert records.stale(readme) == [], "stale: run .venv/bin/python tools/readme_records.py"


def test_every_result_table_and_output_in_the_readme_is_a_record_block():
    assert records.unrecorded((ROOT / "README.md").read_text()) == []
