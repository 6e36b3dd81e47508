"""Where a record's numbers came from: the numerics fingerprint, the provenance in every record, reuse
only within one fingerprint, and the report's unpaired rows where two records' fingerprints differ."""

from __future__ import annotations

import json
import pathlib
import random
import shutil
import subprocess
import sys

import numpy as np
import pytest
import torch as th
import yaml

from sb3_br.common import provenance as prov
from sb3_br.zoo.lab.paired import (
    UNPAIRED,
    across_settings_section,
    detectable_unpaired,
    paired_difference,
    paired_section,
    unpaired_difference,
)
from sb3_br.zoo.lab.run_summary import RunSummary
from sb3_br.zoo.lab.study import StudyOptions, adopt_reused_records, load_study, plan_study, plan_table

ROOT = pathlib.Path(__file__).resolve().parents[1]
# A committed record made before records stored their provenance, and one of the few that kept a "machine".
OLD_RECORD = ROOT / "docs" / "results" / "ablation" / "collection3" / "br_td3-d.no_native_critic" / "seed_0.json"
OLD_WITH_MACHINE = ROOT / "docs" / "results" / "benchmark" / "collection3" / "br_sac-n" / "seed_2.json"
PROVENANCE_KEYS = {"fingerprint", "git_commit", "git_dirty", "date", "cpu", "cpu_flags", "python", "numpy", "torch",
                   "stable_baselines3", "torch_threads"}


def test_the_fingerprint_repeats_in_this_process_and_leaves_its_caller_as_it_was():
    """Computed twice (the cache cleared between), the same digest; the caller's threads and global random
    streams are untouched."""
    threads = th.get_num_threads()
    random.seed(3), np.random.seed(3), th.manual_seed(3)
    expected = random.random(), np.random.random(), th.rand(1).item()
    random.seed(3), np.random.seed(3), th.manual_seed(3)
    prov.numerics_fingerprint.cache_clear()
    first = prov.numerics_fingerprint()
    assert (random.random(), np.random.random(), th.rand(1).item()) == expected
    assert th.get_num_threads() == threads
    prov.numerics_fingerprint.cache_clear()
    assert prov.numerics_fingerprint() == first and len(first) == 16 and int(first, 16) >= 0


def test_a_fresh_process_computes_the_same_fingerprint():
    code = "from sb3_br.common.provenance import numerics_fingerprint; print(numerics_fingerprint())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT,
                         check=True).stdout.strip()
    assert out == prov.numerics_fingerprint()


def test_provenance_holds_the_machine_the_code_and_the_date():
    record = prov.provenance("abc")
    assert set(record) == PROVENANCE_KEYS and record["fingerprint"] == "abc"
    assert json.loads(json.dumps(record)) == record  # plain JSON
    assert record["torch"] == th.__version__ and record["torch_threads"] == th.get_num_threads()
    assert record["date"].endswith("+00:00")
    if pathlib.Path("/proc/cpuinfo").is_file():
        flags = prov.cpu_flags()
        assert flags is not None
        assert record["cpu_flags"] == sorted({f for f in flags if f.startswith(prov.CPU_FLAG_PREFIXES)})
    commit, dirty = prov.git_state()
    if (ROOT / ".git").exists():  # a checkout (a worktree's .git is a file)
        assert len(commit) == 40 and isinstance(dirty, bool)
    line = prov.provenance_line(record)
    assert line.startswith("fingerprint abc, commit ") and record["cpu"] in line


def test_old_records_load_and_say_unknown():
    for path in (OLD_RECORD, OLD_WITH_MACHINE):
        data = json.loads(path.read_text())
        assert "provenance" not in data
        summary = RunSummary.from_dict(data, source=str(path))
        assert summary.provenance is None and summary.fingerprint is None and prov.fingerprint_of(data) is None
    assert "machine" in json.loads(OLD_WITH_MACHINE.read_text())  # a machine alone says nothing of the numerics
    assert prov.fingerprint_of({"provenance": {"fingerprint": prov.UNKNOWN}}) is None
    with pytest.raises(ValueError, match="key 'provenance' must be a mapping"):
        RunSummary.from_dict({**json.loads(OLD_RECORD.read_text()), "provenance": "x"})


def _summary(label: str, seed: int, value: float, fingerprint: str | None = "f0", setting: str = "s") -> RunSummary:
    return RunSummary(label=label, setting=setting, seed=seed, success_rate=value, team_return=-10.0 + value, d_ev=0,
                      d_ex=0, agents=("agent_0",), agent_returns=(-10.0 + value,), wall_time_s=1.0, n_timesteps=100,
                      final_k=5, n_evaluations=5, final_episodes=200, eval_episodes=50, auc_success=value,
                      auc_return=value, provenance=None if fingerprint is None else {"fingerprint": fingerprint})


def test_a_row_with_any_seed_of_another_fingerprint_is_reported_unpaired():
    """Three variants 0.2 above the reference on every seed: the one whose records all share the reference's
    fingerprint is paired (every seed ahead, a zero-width interval); the one with one seed of another
    fingerprint, and the one with one record without any, are unpaired as a whole, with their difference
    of means and the runs on each side, and the section says how many rows are unpaired."""
    rng = np.random.default_rng(0)
    base = {s: float(rng.uniform(0.2, 0.6)) for s in range(6)}
    runs = [_summary("ref", s, v) for s, v in base.items()]
    runs += [_summary("same", s, v + 0.2) for s, v in base.items()]
    runs += [_summary("mixed", s, v + 0.2, "f1" if s == 3 else "f0") for s, v in base.items()]
    runs += [_summary("old", s, v + 0.2, None if s == 0 else "f0") for s, v in base.items()]
    text = paired_section(runs, "ref", ["ref", "same", "mixed", "old"], ["s"], reps=2000)
    rows = {line.split(" | ")[0].strip("| "): line for line in text.splitlines() if line.startswith("| ")}
    assert "+0.200 [+0.200, +0.200], 6/6 ahead" in rows["same"] and UNPAIRED not in rows["same"]
    for name in ("mixed", "old"):
        assert rows[name].count(f"{UNPAIRED}: +0.200 [") == 2 and "6 vs 6 runs" in rows[name]  # success and AUC
        assert "ahead" not in rows[name]
    assert "Unpaired here: 2 of 3 rows" in text and "records from different numerics fingerprints" in text
    # Over two settings, one seed of another fingerprint in the second setting unpairs the row.
    runs += [_summary(r.label, r.seed, r.success_rate, "f2" if (r.label, r.seed) == ("same", 5) else "f0", "t")
             for r in runs if r.setting == "s"]
    over = across_settings_section(runs, "ref", ["ref", "same"], {"final success": (lambda r: r.success_rate, 3,
                                                                                    ["s", "t"])}, reps=2000)
    assert f"({UNPAIRED}: +0.200 [" in over and "6 vs 6 runs" in over and "Unpaired here: every row" in over
    only_s = across_settings_section(runs, "ref", ["ref", "same"], {"final success": (lambda r: r.success_rate, 3,
                                                                                      ["s"])}, reps=2000)
    assert "| same | +0.200 [+0.200, +0.200], 6/6 ahead" in only_s


def test_the_unpaired_bootstrap_finds_a_known_difference_and_holds_its_level():
    """Two independent samples 1.0 apart (sd 0.5, 10 runs each): the interval covers 1.0 and excludes 0, its
    mean is the difference of the means; with no true difference, 8 vs 8 runs, it excludes 0 on about 5%
    of 300 sets; the seed-to-seed spread that a paired comparison removes stays in it."""
    rng = np.random.default_rng(1)
    variant, reference = rng.normal(1.0, 0.5, 10), rng.normal(0.0, 0.5, 10)
    diff = unpaired_difference(variant, reference, reps=4000)
    assert diff is not None and not diff.paired and (diff.n, diff.n_reference, diff.ahead) == (10, 10, 0)
    assert diff.mean == pytest.approx(variant.mean() - reference.mean())
    assert diff.low <= 1.0 <= diff.high and diff.measurable
    assert diff.text().startswith(f"{UNPAIRED}: +") and "10 vs 10 runs" in diff.text()
    detect = detectable_unpaired(variant, reference)
    assert 0.3 < detect < 1.2 and np.isnan(detectable_unpaired([1.0], [2.0, 3.0]))
    false = 0
    for _ in range(300):
        sets = rng.normal(0.0, 1.0, (2, 8))
        found = unpaired_difference(sets[0], sets[1], reps=500, seed=int(rng.integers(1 << 30)))
        false += bool(found is not None and found.measurable)
    assert false / 300 <= 0.09
    # Paired runs that move together: the pairing sees a small shift the unpaired reading cannot.
    ref = rng.normal(0.0, 1.0, 8)
    var = ref + 0.2 + rng.normal(0.0, 0.02, 8)
    paired = paired_difference(dict(enumerate(var)), dict(enumerate(ref)), reps=2000)
    unpaired = unpaired_difference(var, ref, reps=2000)
    assert paired is not None and paired.measurable and unpaired is not None and not unpaired.measurable
    assert unpaired_difference([], [1.0]) is None


def _record(folder: pathlib.Path, spec, fingerprint: str | None) -> pathlib.Path:
    """A record of ``spec``'s cell in ``folder`` (a committed record's numbers), of ``fingerprint`` (or none)."""
    target = folder / spec.setting / spec.column.label / f"seed_{spec.seed}.json"
    target.parent.mkdir(parents=True, exist_ok=True)
    data = json.loads(OLD_RECORD.read_text())
    data.update(settings=spec.stored_settings(), label=spec.column.label, seed=spec.seed, setting=spec.setting,
                evaluations=f"seed_{spec.seed}.evaluations.npz")
    if fingerprint is not None:
        data["provenance"] = {**prov.provenance("x"), "fingerprint": fingerprint}
    target.write_text(json.dumps(data))
    shutil.copy(OLD_RECORD.with_name("seed_0.evaluations.npz"), target.with_name(f"seed_{spec.seed}.evaluations.npz"))
    return target


def test_reuse_copies_only_records_of_todays_fingerprint_and_the_plan_lists_the_others(tmp_path):
    study_file = tmp_path / "t.yml"
    study_file.write_text(yaml.safe_dump({
        "name": "t", "seeds": [0, 1, 2, 3], "reuse": ["reused"], "settings": [{"name": "s", "env": "Collection3-v0"}],
        "variants": [{"name": "br_td3-d", "algo": "br_td3-d"}]}))
    (tmp_path / "reused").mkdir()
    study = load_study(study_file)
    records = tmp_path / "records"
    specs = plan_study(study, StudyOptions(config=str(study_file), out=str(tmp_path / "out"), records=str(records)))
    for spec, fingerprint in zip(specs, ["today", "yesterday", None]):  # seed 3: nowhere
        _record(tmp_path / "reused", spec, fingerprint)
    plan = plan_table(study, specs, study.reuse, fingerprint="today")
    assert "| s | br_td3-d | 4 | 0 | 0 | 1 | 3 |" in plan
    assert "2 record(s) of identical runs in the reuse folders were made with another numerics fingerprint" in plan
    assert adopt_reused_records(specs, study.reuse, fingerprint="today") == 1
    assert [s.seed for s in specs if s.record_path.is_file()] == [0]
    copied = json.loads(specs[0].record_path.read_text())
    assert copied["provenance"]["fingerprint"] == "today" and copied["copied_from"].endswith("seed_0.json")
    # A recorded cell of another fingerprint, or of none, is listed by the plan; today's is not.
    _record(records, specs[1], "yesterday")
    _record(records, specs[2], None)
    plan = plan_table(study, specs, study.reuse, fingerprint="today")
    assert "| s | br_td3-d | 4 | 3 | 2 | 0 | 1 |" in plan
    assert "- s / br_td3-d: seeds 1, fingerprint yesterday" in plan and "- s / br_td3-d: seeds 2, fingerprint unknown" in plan
    assert "seeds 0" not in plan


def test_retrain_other_fingerprint_trains_only_the_foreign_cells_and_keeps_their_old_records_until_replaced(
        tmp_path, monkeypatch):
    from sb3_br.zoo.lab import grid
    from sb3_br.zoo.lab.runs import Record

    study_file = tmp_path / "t.yml"
    study_file.write_text(yaml.safe_dump({
        "name": "t", "seeds": [0, 1, 2, 3], "settings": [{"name": "s", "env": "Collection3-v0"}],
        "variants": [{"name": "br_td3-d", "algo": "br_td3-d"}]}))
    study = load_study(study_file)
    records = tmp_path / "records"
    specs = plan_study(study, StudyOptions(config=str(study_file), out=str(tmp_path / "out"), records=str(records)))
    for spec, fingerprint in zip(specs, ["today", "yesterday", None]):  # seed 3: no record at all
        _record(records, spec, fingerprint)
    plan = plan_table(study, specs, [], fingerprint="today", retrain_other_fingerprint=True)
    assert "| s | br_td3-d | 4 | 3 | 2 | 0 | 3 |" in plan  # seeds 1 and 2 again, seed 3 for the first time
    trained: list[int] = []

    def fake_run_one(spec, device="auto", *args):
        # While a cell trains, its old record is still the one on disk: a stop here loses nothing.
        assert spec.seed == 3 or json.loads(spec.record_path.read_text()).get("provenance") != {"fingerprint": "today"}
        trained.append(spec.seed)
        return Record(_record(records, spec, "today"), RunSummary.from_dict(
            {**json.loads(OLD_RECORD.read_text()), "seed": spec.seed, "provenance": {"fingerprint": "today"}}))

    monkeypatch.setattr(grid, "run_one", fake_run_one)
    monkeypatch.setattr(grid, "numerics_fingerprint", lambda: "today")
    out = grid.run_grid(specs, retrain_other_fingerprint=True, name="study")
    assert trained == [1, 2, 3] and sorted(out) == [0, 1, 2, 3]
    assert all(json.loads(s.record_path.read_text())["provenance"]["fingerprint"] == "today" for s in specs)
    # Without the flag a recorded cell never trains again, whatever its fingerprint.
    _record(records, specs[1], "yesterday")
    trained.clear()
    grid.run_grid(specs, name="study")
    assert trained == []
