"""The committed results are what the committed records give: the aggregation runs in CI, never the training."""

from __future__ import annotations

import pathlib

from sb3_br.zoo.reproduce import ReproduceOptions, reproduce

ROOT = pathlib.Path(__file__).resolve().parents[1]
RECORDS = ROOT / "docs" / "results" / "table1"


def test_table1_md_is_regenerated_from_the_committed_records(tmp_path):
    """`docs/table1.md` must be exactly what `reproduce --report-only` writes from `docs/results/table1`
    (the README's command): whoever commits new records regenerates the table with them."""
    opts = ReproduceOptions(out=str(tmp_path), records=str(RECORDS), n_envs=50, report_only=True)
    assert any(RECORDS.rglob("seed_*.json")), f"no committed records in {RECORDS}"
    table, figure = reproduce(opts)
    assert figure.is_file()
    assert table.read_text() == (ROOT / "docs" / "table1.md").read_text()
