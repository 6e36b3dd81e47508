"""``sb3-br study``: study files, their validation, tiny grids end to end, records and both report kinds."""

from __future__ import annotations

import json
import pathlib
import shutil

import pytest
import yaml
from zoo_helpers import ROOT, call_main

from sb3_br.algos import ALGOS, ON_POLICY
from sb3_br.zoo.lab.runs import COLUMNS, _differences
from sb3_br.zoo.lab.study import StudyOptions, load_study, plan_study
from sb3_br.zoo.schema import algo_parameters
from sb3_br.zoo.utils import ZooError

pytestmark = pytest.mark.usefixtures("one_torch_thread")

# 200 timesteps of 10-step episodes (budget 0.0002 of the protocol's 1,000,000), an evaluation
# every 2nd episode: ten evaluations per run, a second or so each.
TINY_HYPERPARAMS = {"learning_starts": 40, "batch_size": 32, "buffer_size": 500, "gradient_steps": 1,
                    "eval_every_episodes": 2}
TINY_ENV = {"max_cycles": 10}


def _study(tmp_path: pathlib.Path, **changes: object) -> pathlib.Path:
    """A tiny study file: 2 variants x 1 setting x 1 seed (keys in ``changes`` replace the defaults)."""
    study = {
        "name": "tiny",
        "seeds": [0],
        "budget": 0.0002,
        "hyperparams": TINY_HYPERPARAMS,
        "settings": [{"name": "static", "env": "CooperativeCollectionStatic-v0", "env_kwargs": TINY_ENV,
                      "eval_env_kwargs": TINY_ENV}],
        "variants": [{"name": "br_td3-d", "algo": "br_td3-d"},
                     {"name": "br_td3-d.noise=0.3", "algo": "br_td3-d", "hyperparams": {"noise_std": 0.3}}],
        **changes,
    }
    path = tmp_path / "tiny.yml"
    path.write_text(yaml.safe_dump(study, sort_keys=False))
    return path


def _error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    code, _, err = call_main(argv, capsys)
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1, err
    return err


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        ({"seed": [0]}, "tiny.yml: unknown key 'seed'; did you mean 'seeds'?"),
        ({"settings": [{"name": "s", "env": "CooperativeCollection-v0", "env_kwarg": {}}]},
         "tiny.yml: settings[0] (s): unknown key 'env_kwarg'; did you mean 'env_kwargs'?"),
        ({"variants": [{"name": "v", "algo": "br_td3-d", "params": {}}]},
         "tiny.yml: variants[0] (v): unknown key 'params'"),
        ({"variants": [{"name": "v", "algo": "br_td3-x"}]}, "tiny.yml: variants[0] (v): 'algo': unknown algorithm 'br_td3-x'"),
        ({"settings": [{"name": "s", "env": "NoSuchEnv-v0"}]}, "settings 's' x variants 'br_td3-d': unknown env id 'NoSuchEnv-v0'"),
        ({"variants": [{"name": "v", "algo": "maddpg", "hyperparams": {"cost_estimate": "max"}}]},
         "tiny.yml: variants[0] (v): hyperparams (maddpg): unknown key 'cost_estimate'"),
        ({"variants": [{"name": "v", "algo": "itd3", "hyperparams": {"gamma": "high"}}]},
         "tiny.yml: variants[0] (v): hyperparams (itd3): 'gamma' must be a number in [0, 1], got 'high' (str)"),
        ({"variants": [{"name": "v", "algo": "br_td3-d", "env_kwargs": {"goal_radus": 0.1}}]},
         "tiny.yml: variants[0] (v): env_kwargs: unknown key 'goal_radus'; did you mean 'goal_radius'?"),
        ({"variants": [{"name": "v", "algo": "br_td3-n", "hyperparams": {"br_mode": "dyadic"}}]},
         "variants[0] (v): hyperparams: 'br_mode' is 'nature' in column 'br_td3-n'"),
        ({"hyperparams": {"n_timesteps": 5}}, "tiny.yml: hyperparams: 'n_timesteps' is set by the study's 'budget' key"),
        ({"settings": [{"name": "a/b", "env": "CooperativeCollection-v0"}]}, "settings[0]: 'name' must be a folder name"),
        ({"variants": [{"name": "v", "algo": "maddpg"}, {"name": "v", "algo": "itd3"}]},
         "tiny.yml: variants: name 'v' is used twice"),
        ({"report": "plot"}, "tiny.yml: 'report' must be one of table, benchmark"),
        ({"bootstrap_reps": 100}, "tiny.yml: 'bootstrap_reps' must be a positive integer in a 'report: benchmark' study"),
        ({"report": "benchmark", "bootstrap_reps": 0}, "'bootstrap_reps' must be a positive integer"),
        ({"budget": 1e-6}, "fewer than eval_every_episodes=2: the run would have no evaluation"),
        ({"reuse": ["no_such_records"]}, "tiny.yml: 'reuse': "),
        ({"compare": "paper"}, "tiny.yml: 'compare' must be one of table1"),
        ({"compare": "table1", "settings": [{"name": "s", "env": "Collection3-v0"}]},
         "tiny.yml: settings[0] (s): 'compare: table1' needs the paper's worlds"),
    ],
    ids=["top-key", "setting-key", "variant-key", "column", "env-key", "learner-key", "value", "env-kwarg", "column-param",
         "owned-key", "name", "twice", "report", "reps-table", "reps-zero", "no-evaluation", "reuse",
         "compare", "compare-world"],
)
def test_bad_study_files_are_one_line_errors(tmp_path: pathlib.Path, capsys, changes, expected):
    path = _study(tmp_path, **changes)
    err = _error(["study", "--config", str(path), "-f", str(tmp_path / "out")], capsys)
    assert expected in err and str(path) in err
    assert not (tmp_path / "out").exists()  # refused before anything is written


def test_tiny_study_runs_end_to_end_and_resumes_from_its_records(tmp_path: pathlib.Path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = ["study", "--config", str(_study(tmp_path)), "-f", "out"]
    code, stdout, err = call_main(argv, capsys)
    assert code == 0, err
    assert "2 runs (0 finished, skipped; 2 to run" in stdout
    out = tmp_path / "out"
    records = sorted((out / "records").glob("static/*/seed_0.json"))
    assert [p.parent.name for p in records] == ["br_td3-d", "br_td3-d.noise=0.3"]
    noisy = json.loads(records[1].read_text())
    assert noisy["label"] == "br_td3-d.noise=0.3" and noisy["settings"]["hyperparams"]["noise_std"] == 0.3
    assert json.loads(records[0].read_text())["settings"]["hyperparams"]["noise_std"] == 0.1  # the zoo entry's
    assert noisy["settings"]["hyperparams"]["env_kwargs"] == {"max_cycles": 10, "n_agents": 3, "static_goals": True}
    # Where the numbers were made: this machine's fingerprint, the commit, the date, the CPU and the versions,
    # written by the training process into done.json and copied by collect_run into the record.
    from sb3_br.common.provenance import numerics_fingerprint

    done = json.loads((out / "runs" / "static" / "br_td3-d.noise=0.3" / "seed_0" / "done.json").read_text())
    assert noisy["provenance"] == done["provenance"] and noisy["provenance"]["fingerprint"] == numerics_fingerprint()
    assert {"git_commit", "git_dirty", "date", "cpu", "cpu_flags", "torch", "numpy", "python", "stable_baselines3",
            "torch_threads"} <= set(noisy["provenance"]) and "machine" not in noisy

    table = (out / "tiny.md").read_text()
    assert "| setting | variant | algorithm | runs | success | return | AUC success | r | d_ev | d_ex | wall |" in table
    rows = {line.split("|")[2].strip(): [c.strip() for c in line.split("|")[1:-1]]
            for line in table.split("## Paired")[0].splitlines() if line.startswith("| static |")}
    assert set(rows) == {"br_td3-d", "br_td3-d.noise=0.3"}
    for variant, row in rows.items():
        record = json.loads((out / "records" / "static" / variant / "seed_0.json").read_text())
        assert row[2:4] == ["br_td3", "1/1"]
        assert row[4] == f"{record['success_rate']:.2f} ± 0.00" and row[8] == f"{record['d_ev']:.1f} ± 0.0"
        assert row[5] == f"{record['team_return']:.1f} ± 0.0".replace("-", "−")
        assert row[6] == f"{record['auc_success']:.2f} ± 0.00"
        assert row[7].startswith("−")  # the rewards are negative distances
        assert row[10] == f"{record['wall_time_s']:.0f} s"
    assert (out / "tiny.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    # The records alone: a second call trains nothing, --report-only writes the same table.
    shutil.rmtree(out / "runs")
    code, stdout, err = call_main(argv, capsys)
    assert code == 0, err
    assert "2 runs (2 finished, skipped; 0 to run" in stdout and not (out / "runs").exists()
    assert (out / "tiny.md").read_text() == table
    (out / "tiny.md").unlink()
    code, stdout, err = call_main([*argv, "--report-only"], capsys)
    assert code == 0, err
    assert (out / "tiny.md").read_text() == table

    # Changing one variant's hyperparameter makes its committed record a one-line error.
    changed = _study(tmp_path, variants=[{"name": "br_td3-d", "algo": "br_td3-d", "hyperparams": {"gamma": 0.9}}])
    err = _error(["study", "--config", str(changed), "-f", "out"], capsys)
    assert "records/static/br_td3-d/seed_0.json was made with other settings" in err and "hyperparams.gamma" in err


def test_reuse_copies_only_records_made_with_the_same_settings(tmp_path: pathlib.Path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    first = _study(tmp_path, variants=[{"name": "br_td3-d", "algo": "br_td3-d"}])
    code, _, err = call_main(["study", "--config", str(first), "-f", "first"], capsys)
    assert code == 0, err
    source = tmp_path / "first" / "records" / "static" / "br_td3-d" / "seed_0.json"

    # The same cell under another study (and another records folder), beside one whose noise differs
    # and one whose budget differs: only the identical cell is copied, the others train.
    (tmp_path / "second").mkdir()
    second = _study(tmp_path / "second", name="second", reuse=["../first/records"])
    # A relative study path: the records' provenance reads as a path from the working directory.
    code, stdout, err = call_main(["study", "--config", str(second.relative_to(tmp_path)), "-f", "second_out"], capsys)
    assert code == 0, err
    assert "study: 1 cell(s) copied from identical runs in first/records" in stdout
    assert "2 runs (1 finished, skipped; 1 to run" in stdout
    copied = tmp_path / "second_out" / "records" / "static" / "br_td3-d" / "seed_0.json"
    assert json.loads(copied.read_text()) == {**json.loads(source.read_text()), "copied_from": "first/records/static/br_td3-d/seed_0.json"}
    npz = "seed_0.evaluations.npz"
    assert (copied.parent / npz).read_bytes() == (source.parent / npz).read_bytes()
    assert not (tmp_path / "second_out" / "runs" / "static" / "br_td3-d").exists()  # never trained here
    assert (tmp_path / "second_out" / "runs" / "static" / "br_td3-d.noise=0.3").is_dir()

    third = _study(tmp_path / "second", name="third", budget=0.0004, reuse=["../first/records"],
                   variants=[{"name": "br_td3-d", "algo": "br_td3-d"}])
    code, stdout, err = call_main(["study", "--config", str(third), "-f", "third_out"], capsys)
    assert code == 0, err
    assert "copied" not in stdout and "1 runs (0 finished, skipped; 1 to run" in stdout


def test_benchmark_study_reports_iqm_and_measures_the_random_team(tmp_path: pathlib.Path, capsys, monkeypatch):
    # The benchmark's entries for the easy preset and mpe2's simple_spread (which has no success flag),
    # two columns, two seeds: 400 and 500 timesteps of 10-step episodes on 8 worlds.
    monkeypatch.chdir(tmp_path)
    # 100 bootstrap replications, not 2,000: rliable's intervals took 2/3 of this test's time.
    path = _study(tmp_path, report="benchmark", name="bench", seeds=[0, 1], budget=0.02, bootstrap_reps=100,
                  hyperparams={**TINY_HYPERPARAMS, "eval_episodes": 2},
                  settings=[{"name": "collection", "env": "EasyCollection-v0", "env_kwargs": TINY_ENV,
                             "eval_env_kwargs": TINY_ENV},
                            {"name": "spread", "env": "SimpleSpread-v3", "env_kwargs": TINY_ENV,
                             "eval_env_kwargs": TINY_ENV}],
                  variants=[{"name": "br_td3-d", "algo": "br_td3-d"}, {"name": "maddpg", "algo": "maddpg"}])
    code, stdout, err = call_main(["study", "--config", str(path), "-f", "out"], capsys)
    assert code == 0, err
    assert "study: random team in collection: mean team return" in stdout and "random team in spread" in stdout
    out = tmp_path / "out"
    assert len(list((out / "records").glob("*/*/seed_*.json"))) == 2 * 2 * 2
    randoms = {st: json.loads((out / "records" / st / "random.json").read_text()) for st in ("collection", "spread")}
    assert randoms["collection"].get("success_flag", True) is True and randoms["spread"]["success_flag"] is False
    assert randoms["spread"]["settings"]["env_id"] == "mpe2:simple_spread_v3"
    report = (out / "benchmark.md").read_text()
    assert "| algorithm | runs | collection: success | collection: norm. return | spread: success |" in report
    assert "No success flag in spread" in report
    rows: dict[str, list[list[str]]] = {}
    for line in report.splitlines():  # the headline table's row, the d_ev / d_ex table's, the cost table's
        if line.startswith(("| br-TD3-d |", "| MADDPG |")):
            rows.setdefault(line.split("|")[1].strip(), []).append([c.strip() for c in line.split("|")[2:-1]])
    assert set(rows) == {"br-TD3-d", "MADDPG"}
    # MADDPG's last 3: paired with br-TD3-d in each setting, then over both settings at once (2 seeds: unranked).
    assert len(rows["MADDPG"]) == 6 and len(rows["br-TD3-d"]) == 3
    over_settings = rows["MADDPG"][-1]
    assert len(over_settings) == 3 and over_settings[0].startswith("too few seeds to rank")
    assert "## Paired with br-TD3-d, over the settings" in report and "final success: over collection." in report
    for headline, events, cost, *_ in rows.values():  # spread: no success rate and no successful episodes to count
        assert headline[0] == "4" and headline[3] == "—" and "—" not in (headline[1], headline[2], headline[4])
        assert events[1] == "—" and events[0] != "—"
        assert len(cost) == 2 and all(cell.endswith(" s") for cell in cost)  # every run recorded its wall time
    for name in ("performance_profile.png", "learning_curves.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    # Regenerated from the records alone: the same report, the random team not measured again.
    stamp = (out / "records" / "spread" / "random.json").stat().st_mtime_ns
    shutil.rmtree(out / "runs")
    (out / "benchmark.md").unlink()
    code, stdout, err = call_main(["study", "--config", str(path), "-f", "out", "--report-only"], capsys)
    assert code == 0, err
    assert "random team" not in stdout and "report only: 8 of 8 runs recorded" in stdout
    assert (out / "benchmark.md").read_text() == report
    assert (out / "records" / "spread" / "random.json").stat().st_mtime_ns == stamp


def test_the_shipped_study_files_plan_every_cell():
    opts = StudyOptions(config="", out="unused")
    sensitivity = load_study(ROOT / "studies" / "sensitivity.yml")
    specs = plan_study(sensitivity, opts)
    assert {s.seed for s in specs} == {0, 1, 2} and len(sensitivity.settings) == 1
    assert {s.column.algo for s in specs} == {"br_td3", "maddpg"}
    for spec in specs:  # the rest at the protocol: 1,000,000 timesteps, 64 worlds, static goals
        assert spec.cfg.n_timesteps == 1_000_000 and spec.cfg.n_envs == 50 and spec.cfg.env_kwargs["static_goals"]
    by_variant = {s.column.label: s.cfg for s in specs}
    for name, cfg in by_variant.items():  # each variant changes one thing of its column's protocol run
        base = by_variant[name.split(".")[0]].hyperparams
        assert len(_differences(base, cfg.hyperparams)) == (0 if name in COLUMNS else 1), name
    assert {cfg.env_kwargs.get("goal_radius", 0.02) for cfg in by_variant.values()} == {0.02, 0.05, 0.1}
    assert {cfg.hyperparams["gradient_steps"] for cfg in by_variant.values()} == {5, 25}
    assert {cfg.env_kwargs.get("force_scaling", "paper") for cfg in by_variant.values()} == {"paper", "dt"}
    assert {cfg.hyperparams["noise_std"] for cfg in by_variant.values()} == {0.1, 0.3}
    assert {cfg.hyperparams.get("cost_estimate", "max") for n, cfg in by_variant.items() if n.startswith("br")} \
        == {"max", "paper_min"}

    benchmark = load_study(ROOT / "studies" / "benchmark.yml")
    specs = plan_study(benchmark, opts)
    assert benchmark.report == "benchmark" and {s.seed for s in specs} == set(range(8))
    # Every column: the off-policy ones and the on-policy baselines, each of these paired with ISAC too.
    assert {v.column.label for v in benchmark.variants} == set(COLUMNS)
    assert {v.name: v.also_paired_with for v in benchmark.variants if v.also_paired_with} == {
        algo: ("isac",) for algo in ON_POLICY}
    assert len(COLUMNS) == len(ALGOS) + 2
    assert [s.env_key for s in benchmark.settings] == ["EasyCollection-v0", "Collection3-v0", "SimpleSpread-v3",
                                                       "VmasNavigation-v0", "VmasBalance-v0", "VmasGiveWay-v0"]
    for setting in benchmark.settings:  # one budget for every algorithm, shared learner settings in each family
        cfgs = [s.cfg for s in specs if s.setting == setting.name]
        assert len({c.n_timesteps for c in cfgs}) == 1 and len({c.n_envs for c in cfgs}) == 1
        off = [c for c in cfgs if c.algo not in ON_POLICY]
        for key in ("learning_rate", "batch_size", "gradient_steps", "train_freq", "buffer_size", "gamma", "tau"):
            assert len({json.dumps(c.hyperparams[key]) for c in off}) == 1, (setting.name, key)
        on = [c for c in cfgs if c.algo in ON_POLICY]  # MAPPO's search of the setting (tools/ppo_search_entries.py)
        assert len(on) == 3 * 8
        for key in ("learning_rate", "n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "ent_coef"):
            assert len({json.dumps(c.hyperparams[key]) for c in on}) == 1, (setting.name, key)

    ablation = load_study(ROOT / "studies" / "ablation.yml")
    assert [v.column.label for v in ablation.variants] == ["br_td3-d", "br_td3-d.no_native_critic",
                                                           "br_td3-d.no_best_response", "itd3"]
    assert [s.env_key for s in ablation.settings] == ["Collection3-v0"] and ablation.seeds == list(range(10))
    switches = {"use_native_critic", "use_best_response"}
    if switches <= set(algo_parameters(ALGOS["br_td3"])):
        assert len(plan_study(ablation, opts)) == 4 * 10
    else:  # the learner does not take the switches yet: the schema names the first one it refuses
        with pytest.raises(ZooError, match="unknown key 'use_native_critic'"):
            plan_study(ablation, opts)


def test_plan_counts_recorded_reusable_and_left_cells_and_their_time(tmp_path: pathlib.Path, capsys):
    """``study --plan`` trains and writes nothing; it counts each cell once (recorded, copied from a
    reuse folder where the settings are identical, or left) and prices what is left at the median
    wall of the variant's known runs, else of its column's variants there."""
    (tmp_path / "reused").mkdir()
    variants = [{"name": "br_td3-d", "algo": "br_td3-d"}, {"name": "itd3", "algo": "itd3"},
                {"name": "br_td3-d.noise=0.3", "algo": "br_td3-d", "hyperparams": {"noise_std": 0.3}}]
    path = _study(tmp_path, seeds=[0, 1, 2], variants=variants, reuse=["reused"])
    study = load_study(path)
    records = tmp_path / "records"
    specs = {(s.column.label, s.seed): s
             for s in plan_study(study, StudyOptions(config=str(path), out=str(tmp_path / "out"), records=str(records)))}

    # A committed record as the template of each fake one: its summary fields and its npz; made here
    # (this machine's fingerprint), so that reuse may copy it.
    from sb3_br.common.provenance import numerics_fingerprint

    template = ROOT / "docs" / "results" / "ablation" / "collection3" / "br_td3-d.no_native_critic" / "seed_0.json"

    def write(folder: pathlib.Path, label: str, seed: int, wall: float, settings: object = None) -> None:
        spec = specs[(label, seed)]
        target = folder / "static" / label / f"seed_{seed}.json"
        target.parent.mkdir(parents=True, exist_ok=True)
        data = json.loads(template.read_text())
        data.update(settings=spec.stored_settings() if settings is None else settings, wall_time_s=wall,
                    label=label, seed=seed, setting="static", evaluations=f"seed_{seed}.evaluations.npz",
                    provenance={"fingerprint": numerics_fingerprint()})
        target.write_text(json.dumps(data))
        shutil.copy(template.with_name("seed_0.evaluations.npz"), target.with_name(f"seed_{seed}.evaluations.npz"))

    write(records, "br_td3-d", 0, 100.0)
    write(tmp_path / "reused", "br_td3-d", 1, 300.0)  # the same settings: copied at the next run
    write(tmp_path / "reused", "br_td3-d", 2, 900.0, settings={"other": "run"})  # another run: not counted
    code, out, err = call_main(["study", "--config", str(path), "--records", str(records), "-f", str(tmp_path / "o"),
                                "--plan", "--n-jobs", "2"], capsys)
    assert code == 0, err
    rows = {line.split(" | ")[1]: line.strip("| ").split(" | ") for line in out.splitlines() if line.startswith("| static")}
    # cells, recorded, of another fingerprint, from reuse, to train, median wall, time
    assert rows["br_td3-d"][2:] == ["3", "1", "0", "1", "1", "200 s", "0.1 h"]
    assert rows["itd3"][2:] == ["3", "0", "0", "0", "3", "—", "—"]  # nothing known of ITD3 here
    assert rows["br_td3-d.noise=0.3"][2:] == ["3", "0", "0", "0", "3", "200 s", "0.2 h"]  # its column's runs
    assert "To train: 7 cell(s), about 0.2 h of runs" in out and "(0.1 h on 2 job(s)" in out
    assert "3 cell(s) of variants with no known run, not counted" in out
    assert not (tmp_path / "o").exists() and not (records / "static" / "br_td3-d" / "seed_1.json").exists()
    code, out, _ = call_main(["study", "--config", str(path), "--records", str(records), "--plan", "--variants", "itd3"],
                             capsys)
    assert code == 0 and "| static | itd3 | 3 |" in out and "| static | br_td3-d |" not in out  # --variants: only those
    assert "To train: 3 cell(s)" in out
    write(records, "itd3", 0, 50.0, settings={"other": "run"})  # a record of another run: the plan stops as the run would
    code, _, err = call_main(["study", "--config", str(path), "--records", str(records), "--plan"], capsys)
    assert code == 2 and "seed_0.json" in err and len(err.strip().splitlines()) == 1
    (records / "static" / "itd3" / "seed_0.json").write_text("[1, 2]")  # not a record at all
    code, _, err = call_main(["study", "--config", str(path), "--records", str(records), "--plan"], capsys)
    assert code == 2 and "not a run record" in err


def test_settings_flag_trains_only_the_named_settings(tmp_path: pathlib.Path, capsys):
    """``--settings`` narrows the cells to train (and the plan) to the named settings, beside
    ``--variants``; an unknown name is a one-line error that lists the known ones."""
    from sb3_br.zoo.lab.study import chosen_cells

    other = {"name": "other", "env": "CooperativeCollectionStatic-v0", "env_kwargs": {"max_cycles": 12},
             "eval_env_kwargs": {"max_cycles": 12}}
    path = _study(tmp_path, seeds=[0, 1])
    data = yaml.safe_load(path.read_text())
    data["settings"].append(other)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    study = load_study(path)
    specs = plan_study(study, StudyOptions(config=str(path), out=str(tmp_path / "out")))
    assert len(specs) == 2 * 2 * 2
    picked = chosen_cells(specs, StudyOptions(config=str(path), settings=["other"], variants=["br_td3-d"]))
    assert {(s.setting, s.column.label) for s in picked} == {("other", "br_td3-d")} and len(picked) == 2
    code, out, err = call_main(["study", "--config", str(path), "--records", str(tmp_path / "r"), "--plan",
                                "--settings", "other"], capsys)
    assert code == 0, err
    assert "| other | br_td3-d | 2 |" in out and "| static |" not in out and "To train: 4 cell(s)" in out
    err = _error(["study", "--config", str(path), "--plan", "--settings", "stattic"], capsys)
    assert "--settings: 'stattic' is not a setting of" in err and "known: static, other" in err


def test_no_report_records_the_cells_and_leaves_the_report_to_report_only(tmp_path: pathlib.Path, capsys):
    """Workers sharing one records folder train with ``--no-report`` (no pass over every record per
    cell); ``--report-only`` then writes the report from those records; the flag refuses
    ``--report-only`` and ``--plan`` in one line."""
    path = _study(tmp_path, variants=[{"name": "br_td3-d", "algo": "br_td3-d"}])
    records, out = tmp_path / "records", tmp_path / "out"
    argv = ["study", "--config", str(path), "--records", str(records), "-f", str(out)]
    code, stdout, err = call_main([*argv, "--no-report"], capsys)
    assert code == 0, err
    assert len(list(records.glob("*/*/seed_*.json"))) == 1
    assert "no report written (--no-report)" in stdout and "1 of the 1 chosen cell(s) recorded" in stdout
    assert not (out / "tiny.md").exists()
    code, stdout, err = call_main([*argv, "--report-only"], capsys)
    assert code == 0, err
    assert "br_td3-d" in (out / "tiny.md").read_text()
    for other in ("--report-only", "--plan"):
        assert f"--no-report trains cells and writes no report: it cannot go with {other}" in _error(
            [*argv, "--no-report", other], capsys)


def test_a_table_study_finds_the_settings_without_a_success_flag(tmp_path: pathlib.Path):
    """A table study's paired report leaves success out where the world reports none (mpe2's spread):
    the settings are found from one step of each evaluation env, nothing written."""
    from sb3_br.zoo.lab.study_report import settings_without_success_flag

    spread = {"name": "spread", "env": "SimpleSpread-v3", "env_kwargs": {"max_cycles": 5},
              "eval_env_kwargs": {"max_cycles": 5}}
    path = _study(tmp_path, budget=0.02)  # enough transitions for spread's evaluations (nothing runs)
    data = yaml.safe_load(path.read_text())
    data["settings"].append(spread)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    study = load_study(path)
    specs = plan_study(study, StudyOptions(config=str(path), out=str(tmp_path / "out")))
    assert settings_without_success_flag(study, specs) == {"spread"}
    assert not (tmp_path / "out").exists()


def test_paper_valued_br_options_leave_a_cells_settings_unchanged(tmp_path: pathlib.Path):
    """A variant that names the best-response options at the paper's values is the run that leaves them
    out (the same stored settings, so records made before the zoo's cooperative entries set other
    values keep matching); any other value stays in the settings."""
    from sb3_br.zoo.lab.runs import without_paper_br_options

    paper = {"br_anchor": 0, "br_leader_gradient": True, "br_target": "br"}
    variants = [{"name": "plain", "algo": "br_td3-d"},
                {"name": "named", "algo": "br_td3-d", "hyperparams": paper},
                {"name": "float", "algo": "br_td3-d", "hyperparams": {"br_anchor": 0.0}},
                {"name": "anchored", "algo": "br_td3-d", "hyperparams": {"br_anchor": 100, "br_leader_gradient": False}}]
    path = _study(tmp_path, variants=variants)
    specs = {s.column.label: s for s in plan_study(load_study(path), StudyOptions(config=str(path), out=str(tmp_path)))}
    hyper = {label: spec.stored_settings()["hyperparams"] for label, spec in specs.items()}
    assert hyper["named"] == hyper["plain"] == hyper["float"] and "br_anchor" not in hyper["plain"]
    assert hyper["anchored"] == {**hyper["plain"], "br_anchor": 100, "br_leader_gradient": False}
    assert specs["named"].cfg.hyperparams["br_anchor"] == 0  # the run itself still gets what the file says
    # Types count: True == 1 and False == 0 in Python, but neither is the paper's value of another key.
    assert without_paper_br_options({"br_anchor": False, "br_leader_gradient": 1, "br_target": "stored"}) == {
        "br_anchor": False, "br_leader_gradient": 1, "br_target": "stored"}
