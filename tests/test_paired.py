"""Studies that can tell two algorithms apart: paired comparisons, their power, the areas under the
curves, and the evaluation sized for the question (many episodes on batched worlds, a final one)."""

from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest
import yaml
from scipy import stats as scipy_stats

import envs
from sb3_br.common.callbacks import TeamEvalCallback
from sb3_br.common.evaluation import RandomTeam, evaluate_team, evaluate_team_spread, world_seeds
from sb3_br.zoo.lab.paired import (
    MIN_RANK_SEEDS,
    NO_DIFFERENCE,
    SUMMARY_METRICS,
    TOO_FEW,
    across_settings,
    across_settings_section,
    detectable_difference,
    expanded_tail,
    paired_difference,
    paired_section,
)
from sb3_br.zoo.lab.run_summary import RunSummary, area_under_curve, summary_from_evaluations
from sb3_br.zoo.lab.study import load_study
from sb3_br.zoo.utils import ZooError

REPS = 4000


def _summary(label: str, seed: int, success: float, ret: float = -100.0, auc: float | None = 0.1,
             setting: str = "s", fingerprint: str | None = "f0") -> RunSummary:
    """A run record; every one of the same numerics fingerprint unless told (``None``: an old record without one)."""
    return RunSummary(label=label, setting=setting, seed=seed, success_rate=success, team_return=ret, d_ev=0, d_ex=0,
                      agents=("agent_0",), agent_returns=(ret,), wall_time_s=1.0, n_timesteps=1000, final_k=5,
                      n_evaluations=5, final_episodes=200, eval_episodes=50, auc_success=auc, auc_return=ret,
                      provenance=None if fingerprint is None else {"fingerprint": fingerprint})


def test_a_known_paired_difference_is_covered_and_ranked() -> None:
    """Variant = reference + 0.1 + small per-seed noise: the interval covers 0.1, excludes 0, and
    every seed is ahead, although the seed-to-seed spread (0.3) is three times the difference."""
    rng = np.random.default_rng(0)
    reference = {s: float(v) for s, v in enumerate(rng.normal(0.3, 0.3, 10))}
    variant = {s: reference[s] + 0.1 + float(rng.normal(0, 0.01)) for s in reference}
    diff = paired_difference(variant, reference, reps=REPS)
    assert diff is not None
    assert diff.low <= 0.1 <= diff.high
    assert diff.measurable and diff.ahead == 10 and diff.n == 10
    assert NO_DIFFERENCE not in diff.text()
    # Unpaired, the same numbers are indistinguishable: Welch's test cannot tell them apart.
    assert scipy_stats.ttest_ind(list(variant.values()), list(reference.values()), equal_var=False).pvalue > 0.3


def test_the_interval_holds_its_95_percent_with_8_seeds() -> None:
    """With no true difference, 8 seeds of normal differences: the interval excludes 0 (a false ranking)
    on about 5% of 400 seeded sets, where the plain percentile interval (tails at 2.5%) does on about
    twice that; with a true difference of one standard deviation it covers it about 95% of the time."""
    rng = np.random.default_rng(2)
    false, plain_false, covered = 0, 0, 0
    zeros = {s: 0.0 for s in range(8)}
    for trial in range(400):
        d = rng.normal(0.0, 1.0, 8)
        diff = paired_difference(dict(enumerate(d)), zeros, reps=1000, seed=trial)
        false += diff.measurable
        means = d[np.random.default_rng(trial).integers(0, 8, (1000, 8))].mean(axis=1)
        low, high = np.percentile(means, [2.5, 97.5])
        plain_false += not low <= 0.0 <= high
        shifted = paired_difference(dict(enumerate(d + 1.0)), zeros, reps=1000, seed=trial)
        covered += shifted.low <= 1.0 <= shifted.high
    assert 0.02 <= false / 400 <= 0.08, false / 400
    assert plain_false / 400 >= 0.08, plain_false / 400
    assert 0.92 <= covered / 400 <= 0.98, covered / 400
    assert expanded_tail(8) < 0.025 and expanded_tail(1000) == pytest.approx(0.025, abs=5e-4)


def test_no_difference_is_printed_as_none() -> None:
    """Variant and reference from the same distribution: the interval contains 0 and the text says
    'no measurable difference' instead of ranking them; identical runs give exactly [0, 0]."""
    rng = np.random.default_rng(1)
    reference = {s: float(v) for s, v in enumerate(rng.normal(0.3, 0.1, 10))}
    variant = {s: float(v) for s, v in enumerate(rng.normal(0.3, 0.1, 10))}
    diff = paired_difference(variant, reference, reps=REPS)
    assert diff is not None and not diff.measurable
    assert diff.text().startswith(NO_DIFFERENCE)
    same = paired_difference(reference, reference, reps=REPS)
    assert same is not None and (same.mean, same.low, same.high, same.ahead) == (0.0, 0.0, 0.0, 0)
    assert same.text(3) == f"{NO_DIFFERENCE} (+0.000 [+0.000, +0.000], 0/10 ahead)"


def test_pairing_uses_the_shared_seeds_only_and_is_seeded() -> None:
    reference = {0: 0.1, 1: 0.2, 2: 0.3}
    variant = {1: 0.5, 2: 0.6, 3: 0.9}
    diff = paired_difference(variant, reference, reps=REPS)
    assert diff is not None and diff.n == 2 and diff.mean == pytest.approx(0.3)
    # Both seeds ahead: the interval excludes 0, but two seeds rank nothing.
    assert diff.low > 0 and not diff.measurable and diff.text().startswith(TOO_FEW)
    assert paired_difference(variant, reference, reps=REPS) == diff
    assert paired_difference({5: 1.0}, reference) is None


def test_too_few_seeds_are_never_ranked() -> None:
    """With no true difference, n seeds all share a sign with probability 2^(1-n), and then the
    bootstrap interval excludes 0: at 2-4 seeds that is no test at all, so nothing is ranked below
    MIN_RANK_SEEDS; from there on the false-ranking rate stays near the nominal 5%."""
    rng = np.random.default_rng(3)
    for n in range(2, MIN_RANK_SEEDS):
        diffs = [paired_difference(dict(enumerate(rng.normal(0, 1, n))), dict.fromkeys(range(n), 0.0), reps=400)
                 for _ in range(100)]
        assert sum(d.low > 0 or d.high < 0 for d in diffs) > 5  # the bare interval would rank many
        assert not any(d.measurable for d in diffs) and all(d.text().startswith(TOO_FEW) for d in diffs)
    n = 10
    false = sum(paired_difference(dict(enumerate(rng.normal(0, 1, n))), dict.fromkeys(range(n), 0.0), reps=400).measurable
                for _ in range(200))
    assert false <= 0.12 * 200  # nominal 5%; the percentile bootstrap runs a little anti-conservative


def test_detectable_difference_by_hand() -> None:
    """(t_0.975 + t_0.8) s / sqrt(n) with n - 1 degrees of freedom, by hand for n = 4."""
    d = [0.1, -0.1, 0.3, 0.1]
    s = np.std(d, ddof=1)
    expected = (scipy_stats.t.ppf(0.975, 3) + scipy_stats.t.ppf(0.8, 3)) * s / 2.0
    assert detectable_difference(d) == pytest.approx(expected)
    assert math.isnan(detectable_difference([0.2]))
    # More seeds of the same spread detect smaller differences.
    rng = np.random.default_rng(2)
    assert detectable_difference(rng.normal(0, 1, 40)) < detectable_difference(rng.normal(0, 1, 5))


def test_the_stated_detectable_difference_is_what_the_seeds_detect() -> None:
    """Simulated: a true difference equal to the stated detectable one is found in about 80% of
    repeated studies, one a quarter of it far less often: the number means what it says."""
    rng = np.random.default_rng(3)
    n, sd = 10, 0.1
    stated = float(np.mean([detectable_difference(rng.normal(0, sd, n)) for _ in range(200)]))

    def found(true_diff: float) -> float:
        hits = 0
        for _ in range(150):
            ref = {s: float(v) for s, v in enumerate(rng.normal(0, 1, n))}
            var = {s: ref[s] + true_diff + float(rng.normal(0, sd)) for s in ref}
            diff = paired_difference(var, ref, reps=500, seed=int(rng.integers(1 << 30)))
            hits += bool(diff is not None and diff.measurable)
        return hits / 150

    assert 0.65 <= found(stated) <= 0.97
    assert found(stated / 4) < 0.35


def test_paired_section_lists_every_variant_against_the_reference() -> None:
    runs = [_summary("ref", s, 0.1 + 0.01 * s) for s in range(6)]
    runs += [_summary("better", s, 0.3 + 0.01 * s, auc=None) for s in range(6)]
    runs += [_summary("same", s, 0.1 + 0.01 * s) for s in range(6)]
    runs += [_summary("noisy", s, 0.1 + 0.01 * s + 0.05 * (-1) ** s) for s in range(6)]
    text = paired_section(runs, "ref", ["ref", "better", "same", "noisy"], ["s"], reps=REPS)
    rows = {line.split(" | ")[0].strip("| "): line for line in text.splitlines() if line.startswith("| ")}
    assert "+0.200 [+0.200, +0.200], 6/6 ahead" in rows["better"]
    assert rows["same"].count(NO_DIFFERENCE) == 4  # all four metrics
    assert "| — |" in rows["better"]  # no AUC in those records: no comparison, not a zero
    assert "ref" not in rows  # the reference is not compared with itself
    # Differences without spread estimate no detectable difference; noisy's do.
    assert rows["better"].endswith("| — |") and rows["same"].endswith("| — |")
    noisy = float(rows["noisy"].rsplit("|", 2)[1])
    assert noisy == pytest.approx(detectable_difference([0.05 * (-1) ** s for s in range(6)]), abs=1e-3)
    assert f"smaller than about {noisy:.3g}" in text


def test_a_world_no_run_solves_states_its_detectable_difference_in_the_return() -> None:
    """Every run at 0 final success (VMAS balance's first runs): success separates nothing, so the
    detectable difference is the final return's, and the report says why."""
    rng = np.random.default_rng(4)
    runs = [_summary("ref", s, 0.0, ret=-10.0 + float(rng.normal())) for s in range(6)]
    runs += [_summary("other", s, 0.0, ret=-9.0 + float(rng.normal())) for s in range(6)]
    text = paired_section(runs, "ref", ["ref", "other"], ["s"], reps=REPS)
    row = next(line for line in text.splitlines() if line.startswith("| other |"))
    returns = [r.team_return for r in runs if r.label == "other"]
    diffs = np.subtract(returns, [r.team_return for r in runs if r.label == "ref"])
    assert float(row.rsplit("|", 2)[1]) == pytest.approx(detectable_difference(diffs), abs=0.005)
    assert "No run in s succeeded in its final evaluation" in text
    assert "differences in final return smaller than about" in text
    assert math.isnan(detectable_difference([0.0] * 6)) and math.isnan(detectable_difference([0.2] * 6))


def test_the_trap_studys_basin_metric_gives_way_to_the_return_where_no_run_succeeds() -> None:
    """The trap study's first metric, the seeds in the global basin, is a success count too: where no run
    succeeded it separates nothing, and the detectable difference is the final return's."""
    from sb3_br.zoo.lab.trap_report import in_basin

    rng = np.random.default_rng(5)
    runs = [_summary(label, s, 0.0, ret=-10.0 + float(rng.normal())) for label in ("ref", "other") for s in range(6)]
    metrics = {"global basin": (in_basin, 2), **SUMMARY_METRICS}
    text = paired_section(runs, "ref", ["ref", "other"], ["s"], metrics=metrics, reps=REPS)
    assert "the detectable difference is stated in final return" in text
    assert "differences in final return smaller than about" in text

def test_a_variant_paired_with_its_own_reference_gets_its_own_section() -> None:
    """An anchored br-SAC-d is compared with br-SAC-d, not with the study's br-TD3-d reference."""
    runs = [_summary("ref", s, 0.1 + 0.01 * s) for s in range(6)]
    runs += [_summary("sac", s, 0.5 + 0.01 * s) for s in range(6)]
    runs += [_summary("sac.anchor", s, 0.6 + 0.01 * s) for s in range(6)]
    text = paired_section(runs, "ref", ["ref", "sac", "sac.anchor"], ["s"], reps=REPS,
                          reference_of={"sac.anchor": "sac"})
    first, second = text.split("## Paired with sac")
    assert "## Paired with ref" in first and "| sac | +0.400 [+0.400, +0.400], 6/6 ahead" in first
    assert "sac.anchor" not in first  # only in its own reference's section
    assert "| sac.anchor | +0.100 [+0.100, +0.100], 6/6 ahead" in second


def test_pairing_over_settings_averages_each_seeds_differences() -> None:
    """Two settings, the variant ahead by 0.1 in one and 0.3 in the other on every seed (plus noise):
    over both, the interval covers 0.2 and excludes 0; a seed missing in one setting does not count;
    a variant equal to the reference in both is 'no measurable difference'."""
    rng = np.random.default_rng(5)
    runs, gaps = [], {"a": 0.1, "b": 0.3}
    for setting, gap in gaps.items():
        for s in range(8):
            base = float(rng.normal(0.4, 0.2))
            runs.append(_summary("ref", s, base, setting=setting))
            runs.append(_summary("same", s, base, setting=setting))
            if not (setting == "b" and s == 7):  # seed 7 lacks setting b
                runs.append(_summary("up", s, base + gap + float(rng.normal(0, 0.02)), setting=setting))
    success = lambda r: r.success_rate  # noqa: E731
    by = across_settings([r for r in runs if r.label == "up"], [r for r in runs if r.label == "ref"], ["a", "b"],
                         success)
    assert sorted(by) == list(range(7))
    assert np.mean(list(by.values())) == pytest.approx(0.2, abs=0.02)
    text = across_settings_section(runs, "ref", ["ref", "up", "same"], {"final success": (success, 3, ["a", "b"])},
                                   reps=REPS)
    rows = {line.split(" | ")[0].strip("| "): line for line in text.splitlines() if line.startswith("| ")}
    up = paired_difference(by, dict.fromkeys(by, 0.0), reps=REPS)
    assert up is not None and up.low <= 0.2 <= up.high and up.measurable
    assert up.text() in rows["up"] and "7/7 ahead" in rows["up"]
    assert NO_DIFFERENCE in rows["same"] and "ref" not in rows
    assert "over a, b" in text
    # Over setting a alone, the gap is a's.
    only_a = across_settings([r for r in runs if r.label == "up"], [r for r in runs if r.label == "ref"], ["a"],
                             success)
    assert len(only_a) == 8 and np.mean(list(only_a.values())) == pytest.approx(0.1, abs=0.02)


def test_area_under_curve_by_hand() -> None:
    """Curve 0 at t=100, 1 at t=300, run of 400: held 0 on [0, 100], ramp to 1 on [100, 300] (area
    100), held 1 on [300, 400] (area 100): (0 + 100 + 100) / 400 = 0.5."""
    assert area_under_curve(np.array([100, 300]), np.array([0.0, 1.0]), 400) == pytest.approx(0.5)
    assert area_under_curve(np.array([50]), np.array([0.3]), 1000) == pytest.approx(0.3)
    with pytest.raises(ValueError, match="as many values"):
        area_under_curve(np.array([1, 2]), np.array([0.0]), 10)


def _evaluations(final: bool) -> dict[str, np.ndarray]:
    successes = np.zeros((3, 50), dtype=bool)
    successes[1, :10] = True
    successes[2, :25] = True
    results = np.full((3, 50, 2), -80.0)
    results[2] = -60.0
    ev = {"timesteps": np.array([100, 200, 300]), "results": results, "ep_lengths": np.full((3, 50), 25),
          "successes": successes, "episodes": np.array([2, 4, 6]), "d_ex": np.array([0, 1, 2]),
          "d_ev": np.cumsum(successes.sum(axis=1)), "agents": np.array(["agent_0", "agent_1"])}
    if final:
        final_successes = np.zeros(200, dtype=bool)
        final_successes[:150] = True
        ev.update(final_results=np.full((200, 2), -50.0), final_successes=final_successes,
                  final_ep_lengths=np.full(200, 25), final_agent_ep_lengths=np.full((200, 2), 25))
    return ev


def test_a_record_takes_its_final_numbers_from_the_final_evaluation() -> None:
    summary = summary_from_evaluations(_evaluations(final=True), "x", "s", 0, n_timesteps=300)
    assert (summary.final_episodes, summary.eval_episodes) == (200, 50)
    assert summary.success_rate == pytest.approx(0.75) and summary.team_return == pytest.approx(-50.0)
    assert summary.agent_returns == (-50.0, -50.0)
    assert summary.last_k_success == pytest.approx(35 / 150)  # the old score, kept beside it
    # Success 0, 0.2, 0.5 at 100, 200, 300 of 300 timesteps: (0*100 + 0.1*100 + 0.35*100) / 300.
    assert summary.auc_success == pytest.approx(0.15)
    old = summary_from_evaluations(_evaluations(final=False), "x", "s", 0)
    assert old.final_episodes == 0 and old.success_rate == pytest.approx(35 / 150)
    assert RunSummary.from_dict(summary.to_dict()) == summary


def test_world_seeds_are_streams_of_their_own() -> None:
    a, b = world_seeds(7, 50), world_seeds(7, 50, stream=1)
    assert len(set(a)) == 50 and not set(a) & set(b)
    assert world_seeds(7, 50) == a and world_seeds(8, 50) != a
    assert world_seeds(7, 10) == a[:10]  # the first worlds are the same whatever the batch size


def test_a_spread_evaluation_plays_every_episode_on_batched_worlds() -> None:
    env = envs.make_vec("CooperativeCollection-v0", 10, n_agents=2, max_cycles=10)
    team = RandomTeam(env, seed=0)
    result = evaluate_team_spread(team, env, seed=3, n_eval_episodes=25)
    assert len(result.successes) == 25 and result.episode_rewards.shape == (25, 2)
    # Each world b starts from its own seed: the same as resetting it with world_seeds directly.
    again = evaluate_team(RandomTeam(env, seed=0), env, 25, seed=world_seeds(3, 10))
    np.testing.assert_array_equal(result.episode_rewards, again.episode_rewards)
    other = evaluate_team_spread(RandomTeam(env, seed=0), env, seed=3, n_eval_episodes=25, stream=1)
    assert not np.array_equal(result.episode_rewards, other.episode_rewards)


def test_the_callback_spreads_evaluations_and_records_the_final_one(tmp_path: pathlib.Path) -> None:
    from sb3_br import BRTD3

    train = envs.make_vec("CooperativeCollection-v0", 2, n_agents=2, max_cycles=10)
    evaluation = envs.make_vec("CooperativeCollection-v0", 8, n_agents=2, max_cycles=10)
    model = BRTD3("MlpPolicy", train, seed=0, learning_starts=20, batch_size=16, buffer_size=200,
                  gradient_steps=1, policy_kwargs={"net_arch": [16]})
    callback = TeamEvalCallback(evaluation, n_eval_episodes=12, eval_freq=0, eval_every_episodes=4,
                                log_path=tmp_path, eval_seed=100, verbose=0, eval_worlds=8)
    model.learn(200, callback=callback)
    callback.final_evaluation(40, seed=500)
    ev = dict(np.load(tmp_path / "evaluations.npz"))
    assert ev["results"].shape == (callback.n_evaluations, 12, 2) and callback.n_evaluations >= 3
    assert ev["final_results"].shape == (40, 2) and ev["final_successes"].shape == (40,)
    assert int(ev["final_seed"]) == 500
    # The final evaluation is the final model on worlds world_seeds(500, 8, stream=1): replay it.
    replay = evaluate_team_spread(model, evaluation, 500, 40, stream=1)
    np.testing.assert_array_equal(replay.episode_rewards, ev["final_results"])


def _study_file(tmp_path: pathlib.Path, **changes: object) -> pathlib.Path:
    study = {"name": "t", "seeds": [0, 1], "settings": [{"name": "s", "env": "Collection3-v0"}],
             "variants": [{"name": "a", "algo": "br_td3-d"}, {"name": "b", "algo": "itd3"}], **changes}
    path = tmp_path / "t.yml"
    path.write_text(yaml.safe_dump(study))
    return path


def test_study_evaluation_keys_reference_and_their_errors(tmp_path: pathlib.Path) -> None:
    study = load_study(_study_file(tmp_path, eval_episodes=50, eval_worlds=50, final_eval_episodes=200,
                                   reference="b"))
    assert study.reference == "b"
    assert {k: study.hyperparams[k] for k in ("eval_episodes", "eval_worlds", "final_eval_episodes")} == {
        "eval_episodes": 50, "eval_worlds": 50, "final_eval_episodes": 200}
    assert load_study(_study_file(tmp_path)).reference == "a"  # default: the first variant
    with pytest.raises(ZooError, match=r"'reference' must name one of the variants \(a, b\), got 'c'"):
        load_study(_study_file(tmp_path, reference="c"))
    with pytest.raises(ZooError, match="'eval_worlds' is given twice"):
        load_study(_study_file(tmp_path, eval_worlds=5, hyperparams={"eval_worlds": 5}))


def test_paired_with_names_another_variant(tmp_path: pathlib.Path) -> None:
    variants = [{"name": "a", "algo": "br_td3-d"}, {"name": "b", "algo": "br_sac-d"},
                {"name": "c", "algo": "br_sac-d", "paired_with": "b", "hyperparams": {"br_anchor": 100}}]
    study = load_study(_study_file(tmp_path, variants=variants))
    assert [v.paired_with for v in study.variants] == ["", "", "b"]
    variants[2]["paired_with"] = "z"
    with pytest.raises(ZooError, match=r"variants\[2\] \(c\): 'paired_with' must name one of the variants \(a, b, c\), got 'z'"):
        load_study(_study_file(tmp_path, variants=variants))
    variants[2]["paired_with"] = "c"
    with pytest.raises(ZooError, match=r"\(c\): 'paired_with' must name another variant, got 'c'"):
        load_study(_study_file(tmp_path, variants=variants))


def test_the_report_pairs_each_variant_with_its_paired_with(tmp_path: pathlib.Path) -> None:
    """The study's paired report (study_report.paired_report) hands paired_with on: b.anchor is compared with
    b in its own section, not with the reference a; and the reference itself may not have one."""
    from sb3_br.zoo.lab.runs import Record
    from sb3_br.zoo.lab.study_report import paired_report

    variants = [{"name": "a", "algo": "br_td3-d"}, {"name": "b", "algo": "br_sac-d"},
                {"name": "b.anchor", "algo": "br_sac-d", "paired_with": "b", "hyperparams": {"br_anchor": 100}}]
    study = load_study(_study_file(tmp_path, variants=variants, seeds=list(range(6))))
    runs = [_summary(label, seed, base + 0.01 * seed) for label, base in (("a", 0.1), ("b", 0.5), ("b.anchor", 0.6))
            for seed in range(6)]
    text = paired_report(study, {i: Record(tmp_path / f"{i}.json", run) for i, run in enumerate(runs)})
    main, own = text.split("## Paired with b")
    assert "b.anchor" not in main and "| b.anchor | +0.100 [+0.100, +0.100], 6/6 ahead" in own
    variants[0]["paired_with"] = "b"
    with pytest.raises(ZooError, match=r"\(a\): 'paired_with': the study's reference is compared with nothing"):
        load_study(_study_file(tmp_path, variants=variants))


def test_study_variants_flag_names_an_unknown_variant(tmp_path: pathlib.Path) -> None:
    from sb3_br.zoo.lab.study import StudyOptions, plan_study

    path = _study_file(tmp_path)
    with pytest.raises(ZooError, match=r"--variants: 'z' is not a variant of .*known: a, b"):
        plan_study(load_study(path), StudyOptions(config=str(path), variants=["z"]))


def test_every_br_variant_is_paired_with_its_independent_twin(tmp_path: pathlib.Path) -> None:
    """br-SAC-d 0.1 above ISAC on every seed: the twin section (per setting and over the settings) shows
    +0.100 on 6/6 seeds beside the pairing with the reference; br-TD3-d's twin is ITD3; a study without
    ISAC gives br-SAC-d no twin row."""
    from sb3_br.zoo.lab.runs import Record
    from sb3_br.zoo.lab.study_report import paired_report, study_twins

    variants = [{"name": "br_td3-d", "algo": "br_td3-d"}, {"name": "br_sac-d", "algo": "br_sac-d"},
                {"name": "isac", "algo": "isac"}, {"name": "itd3", "algo": "itd3"}]
    study = load_study(_study_file(tmp_path, variants=variants, seeds=list(range(6))))
    assert study_twins(study) == {"br_td3-d": "itd3", "br_sac-d": "isac"}
    rng = np.random.default_rng(7)
    isac = {s: float(rng.uniform(0.2, 0.6)) for s in range(6)}
    values = {"br_td3-d": {s: 0.5 for s in range(6)}, "itd3": {s: 0.5 - 0.01 * s for s in range(6)},
              "isac": isac, "br_sac-d": {s: v + 0.1 for s, v in isac.items()}}
    runs = [_summary(label, seed, v) for label, by in values.items() for seed, v in by.items()]
    text = paired_report(study, {i: Record(tmp_path / f"{i}.json", run) for i, run in enumerate(runs)})
    main, twin = text.split("## Paired with the independent twin")
    assert "| br-SAC-d |" in main and "− ISAC" not in main  # beside, not instead of, the reference's pairing
    assert "br-TD3-d minus ITD3; br-SAC-d minus ISAC" in twin
    assert "| br-SAC-d − ISAC | +0.100 [+0.100, +0.100], 6/6 ahead" in twin
    assert "| br-TD3-d − ITD3 | +0.025 [" in twin
    over = across_settings_section(runs, "br_td3-d", list(values), {"final success": (lambda r: r.success_rate, 3, ["s"])},
                                   {"br_sac-d": "br-SAC-d", "isac": "ISAC"}, reps=REPS, twins=study_twins(study))
    assert "## Paired with the independent twin, over the settings" in over
    assert "| br-SAC-d − ISAC | +0.100 [+0.100, +0.100], 6/6 ahead" in over
    without = load_study(_study_file(tmp_path, variants=[v for v in variants if v["name"] != "isac"]))
    assert study_twins(without) == {"br_td3-d": "itd3"}


def test_also_paired_with_adds_a_second_reference_beside_the_first(tmp_path: pathlib.Path) -> None:
    """MAPPO 0.2 above br-TD3-d and 0.05 below ISAC on every seed: its row stays in the reference's section
    and a section of ISAC as its second reference shows −0.050, per setting and over the settings; the key
    names another variant, not the variant's own reference."""
    from sb3_br.zoo.lab.runs import Record
    from sb3_br.zoo.lab.study_report import across_settings_report, paired_report, study_second_references

    variants = [{"name": "br_td3-d", "algo": "br_td3-d"}, {"name": "isac", "algo": "isac"},
                {"name": "mappo", "algo": "mappo", "also_paired_with": "isac"}]
    study = load_study(_study_file(tmp_path, variants=variants, seeds=list(range(6))))
    assert study_second_references(study) == {"mappo": ("isac",)}
    values = {"br_td3-d": 0.1, "isac": 0.35, "mappo": 0.3}
    runs = [_summary(label, seed, base + 0.01 * seed) for label, base in values.items() for seed in range(6)]
    records = {i: Record(tmp_path / f"{i}.json", run) for i, run in enumerate(runs)}
    main, second = paired_report(study, records).split("## Paired with ISAC too")
    assert "| MAPPO | +0.200 [+0.200, +0.200], 6/6 ahead" in main
    assert "another reference of MAPPO" in second and "| MAPPO | −0.050 [−0.050, −0.050], 0/6 ahead" in second
    assert "## Paired with the independent twin" not in second  # br-TD3-d's twin, ITD3, is not in the study
    over = across_settings_report(study, records, {"s": 0.0}).split("## Paired with ISAC too, over the settings")[1]
    assert "| MAPPO | " in over and "−0.050 [−0.050, −0.050]" in over
    variants[2]["also_paired_with"] = "br_td3-d"
    with pytest.raises(ZooError, match=r"\(mappo\): 'also_paired_with': 'br_td3-d' is its reference already"):
        load_study(_study_file(tmp_path, variants=variants))
    variants[2]["also_paired_with"] = ["isac", "z"]
    with pytest.raises(ZooError, match=r"'also_paired_with' must name one of the variants .*got 'z'"):
        load_study(_study_file(tmp_path, variants=variants))
    variants[2]["also_paired_with"] = [1]
    with pytest.raises(ZooError, match=r"'also_paired_with' must name another variant, or a list of them, got \[1\]"):
        load_study(_study_file(tmp_path, variants=variants))
