"""The zoo's configs and their plumbing: the shipped YAML files hold the paper's protocol (Tables A1-A3),
``key:value`` parsing, kwargs strings that cannot run code, model kwargs, and Figure 3's smoothing."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats
from scipy.signal import savgol_filter
from stable_baselines3.common.noise import NormalActionNoise

from envs.core import WORLD_KEYS
from sb3_br.algos import ALGOS, ON_POLICY
from sb3_br.zoo.config import CONFIG_DIR, load_run_config, make_envs, make_model, read_yaml
from sb3_br.zoo.lab.plots import mean_and_band, smooth
from sb3_br.zoo.schema import env_parameters, eval_kwargs, parse_key_values, parse_value
from sb3_br.zoo.utils import ZooError

CONFIG_ALGOS = ["br_td3", "br_sac", "maddpg", "masac", "itd3", "isac"]
PROTOCOL = {
    "n_timesteps": 1_000_000, "n_envs": 1, "policy": "MlpPolicy", "train_freq": [5, "episode"], "gradient_steps": 5,
    "batch_size": 1024, "buffer_size": 200_000, "gamma": 0.95, "tau": 0.01, "learning_rate": 0.01,
    "policy_kwargs": "dict(net_arch=[64, 64])", "eval_every_episodes": 10, "eval_episodes": 1,
    "eval_env_kwargs": {"max_cycles": 100}, "learning_starts": 1024,
}  # fmt: skip


def test_one_config_file_per_algorithm():
    assert sorted(p.stem for p in CONFIG_DIR.glob("*.yml")) == sorted([*CONFIG_ALGOS, *ON_POLICY]) == sorted(ALGOS)


@pytest.mark.parametrize("algo", CONFIG_ALGOS)
@pytest.mark.parametrize(("env_key", "static"), [("CooperativeCollection-v0", False),
                                                 ("CooperativeCollectionStatic-v0", True)])
def test_config_holds_the_paper_protocol(algo, env_key, static):
    cfg = load_run_config(algo, env_key)  # validates every key against the algorithm
    hp = cfg.hyperparams
    assert {k: hp[k] for k in PROTOCOL} == PROTOCOL
    assert cfg.env_id == "CooperativeCollection-v0"
    assert cfg.env_kwargs == {"n_agents": 3, "max_cycles": 200, "static_goals": static}
    assert cfg.eval_env_kwargs["max_cycles"] == 100 and cfg.eval_env_kwargs["static_goals"] is static
    if algo.endswith("sac"):
        assert hp["ent_coef"] == "auto_0.2" and "noise_type" not in hp
    else:
        assert hp["noise_type"] == "normal" and hp["noise_std"] > 0
    assert (hp.get("br_mode") == "dyadic") == algo.startswith("br_")


def test_default_entry_serves_other_env_ids():
    cfg = load_run_config("br_td3", "CooperativeNavigation-v0")
    assert cfg.env_id == "CooperativeNavigation-v0" and cfg.n_timesteps == 1_000_000


def test_overrides_merge_over_the_file():
    cfg = load_run_config("br_sac", "CooperativeCollectionStatic-v0", hyperparams={"batch_size": 64},
                          env_kwargs={"max_cycles": 50}, eval_env_kwargs={"goal_radius": 0.1})
    assert cfg.hyperparams["batch_size"] == 64
    assert cfg.env_kwargs == {"n_agents": 3, "max_cycles": 50, "static_goals": True}
    assert cfg.eval_env_kwargs == {"n_agents": 3, "max_cycles": 100, "static_goals": True, "goal_radius": 0.1}


def test_static_goals_are_shared_with_the_evaluation_env():
    cfg = load_run_config("br_td3", "CooperativeCollectionStatic-v0")
    train, evaluation, resolved = make_envs(cfg, seed=5)
    assert np.array_equal(train.goals, evaluation.goals)
    assert resolved["eval"]["goals"] == train.goals.tolist() and evaluation.max_cycles == 100
    other, _, _ = make_envs(cfg, seed=6)
    assert not np.array_equal(other.goals, train.goals)  # drawn from the seed
    random_cfg = load_run_config("br_td3", "CooperativeCollection-v0")
    _, random_eval, resolved = make_envs(random_cfg, seed=5)
    assert random_eval.goals is None and "goals" not in resolved["eval"]


def test_model_kwargs_build_noise_schedules_and_policy_kwargs():
    cfg = load_run_config("br_td3", "CooperativeCollection-v0",
                          hyperparams={"learning_rate": "lin_0.003", "policy_kwargs": "dict(net_arch=[32, 16])"})
    policy, kwargs = cfg.model_kwargs([2, 2, 2], ["agent_0", "agent_1", "agent_2"])
    assert policy == "MlpPolicy" and kwargs["train_freq"] == (5, "episode")
    assert kwargs["learning_rate"](1.0) == pytest.approx(0.003) and kwargs["learning_rate"](0.5) == pytest.approx(0.0015)
    assert isinstance(kwargs["action_noise"], NormalActionNoise)
    assert np.allclose(kwargs["action_noise"]._sigma, [0.1, 0.1])
    assert kwargs["policy_kwargs"] == {"net_arch": [32, 16]}
    assert not {"n_timesteps", "env_kwargs", "noise_type", "eval_episodes"} & set(kwargs)
    train, _, _ = make_envs(cfg, seed=0)
    model = make_model(cfg, train, seed=0, verbose=0, device="cpu")
    learner = model.agents["agent_1"]
    assert learner.gamma == 0.95 and learner.batch_size == 1024 and learner.train_freq.unit.value == "episode"
    assert learner.action_noise is not model.agents["agent_0"].action_noise  # one process per agent


@pytest.mark.parametrize(
    ("text", "value"),
    [("0.001", 0.001), ("1e-3", 1e-3), ("64", 64), ("[5, 'episode']", [5, "episode"]), ("(5, 'step')", (5, "step")),
     ("True", True), ("false", False), ("none", None), ("normal", "normal"), ("lin_0.01", "lin_0.01"),
     ("dict(net_arch=[64, 64])", "dict(net_arch=[64, 64])"), ("{'max_cycles': 10}", {"max_cycles": 10})],
)
def test_parse_value(text, value):
    assert parse_value(text) == value


@pytest.mark.parametrize("item", ["batch_size", ":3", "batch_size:", "1x:3", "train_freq:[5,", "noise_type:'normal"])
def test_malformed_items(item):
    with pytest.raises(ZooError, match="malformed item"):
        parse_key_values([item], "-params")


def test_key_value_with_colons_in_the_value():
    assert parse_key_values(["ent_coef:auto_0.1", "x:{'a': 1}"], "-params") == {"ent_coef": "auto_0.1", "x": {"a": 1}}


def test_kwargs_strings_cannot_run_code():
    from torch import nn

    assert eval_kwargs("dict(net_arch=[64, 64], activation_fn=nn.Tanh)", "k") == {"net_arch": [64, 64],
                                                                                  "activation_fn": nn.Tanh}
    for text in ("__import__('os').system('true')", "open('x')", "dict(a=nn.__class__)", "[1, 2]", "dict(a="):
        with pytest.raises(ZooError):
            eval_kwargs(text, "policy_kwargs")


def test_yaml_mistakes_name_the_file_and_key(tmp_path):
    bad = tmp_path / "x.yml"
    for text, message in [
        ("CooperativeCollection-v0:\n  train_freq: [5, epsiode]\n", "'train_freq' must be"),
        ("CooperativeCollection-v0:\n  gamma: high\n", "'gamma' must be a number"),
        ("CooperativeCollection-v0:\n  br_mode: both\n", "'br_mode' must be one of 'dyadic', 'nature'"),
        ("CooperativeCollection-v0:\n  ent_coef: auto_x\n", "'ent_coef' must be"),
        ("CooperativeCollection-v0:\n  noise_type: normal\n", "'noise_type' needs 'noise_std'"),
        ("CooperativeCollection-v0:\n  policy_kwargs: \"open('x')\"\n", "may only hold literals"),
        ("MyVariant-v0:\n  n_timesteps: 10\n", "a config variant needs env_id"),
        ("- 1\n- 2\n", "the top level must map env ids"),
        ("CooperativeCollection-v0: 3\n", "the entry must be a mapping"),
    ]:
        bad.write_text(text)
        env_key = "MyVariant-v0" if "MyVariant" in text else "CooperativeCollection-v0"
        with pytest.raises(ZooError, match=r"x\.yml") as info:
            load_run_config("br_sac" if "ent_coef" in text else "br_td3", env_key, conf_file=bad)
        assert message in str(info.value)
    assert read_yaml(CONFIG_DIR / "br_td3.yml")["default"]["gamma"] == 0.95


def test_variants_work_from_any_file(tmp_path):
    conf = tmp_path / "v.yml"
    conf.write_text("Tiny-v0:\n  env_id: CooperativeNavigation-v0\n  n_timesteps: 10\n  env_kwargs: {n_agents: 2}\n")
    cfg = load_run_config("itd3", "Tiny-v0", conf_file=conf)
    assert (cfg.env_id, cfg.n_timesteps, cfg.env_kwargs) == ("CooperativeNavigation-v0", 10, {"n_agents": 2})


def test_smoothing_is_savgol_31_3_and_shrinks_to_fit():
    rng = np.random.default_rng(0)
    y = rng.normal(size=100)
    smoothed, window = smooth(y)
    assert window == 31 and np.allclose(smoothed, savgol_filter(y, 31, 3))
    assert smooth(y[:10])[1] == 9 and smooth(y[:9])[1] == 9 and smooth(y[:4])[1] == 3
    flat, window = smooth(y[:2])
    assert window == 1 and np.array_equal(flat, y[:2])


def test_band_is_a_70_percent_t_interval_of_the_mean():
    curves = [np.array([1.0, 2.0]), np.array([3.0, 4.0]), np.array([5.0, 9.0, 7.0])]
    mean, low, high = mean_and_band(curves)
    assert np.allclose(mean, [3.0, 5.0])  # cut to the shortest run
    half = stats.t.ppf(0.85, 2) * np.std([1.0, 3.0, 5.0], ddof=1) / np.sqrt(3)
    assert np.allclose([low[0], high[0]], [3.0 - half, 3.0 + half])
    one = mean_and_band([np.array([1.0, 2.0])])
    assert np.array_equal(one[1], one[0]) and np.array_equal(one[2], one[0])


def test_env_keys_are_the_world_settings():
    assert list(env_parameters()) == list(WORLD_KEYS)


def test_env_kwargs_are_checked_against_the_env_of_the_entry():
    # mpe2's own keywords (simple_spread_v3's N, local_ratio) for an mpe2 entry, typed by their defaults
    cfg = load_run_config("itd3", "SimpleSpread-v3", env_kwargs={"N": 2, "local_ratio": 0.25})
    assert cfg.env_kwargs["N"] == 2 and cfg.env_id == "mpe2:simple_spread_v3"
    with pytest.raises(ZooError, match=r"--env-kwargs: 'N' must be an integer, got 'two' \(str\)"):
        load_run_config("itd3", "SimpleSpread-v3", env_kwargs={"N": "two"})
    with pytest.raises(ZooError, match="--env-kwargs: unknown key 'n_agent'"):
        load_run_config("itd3", "SimpleSpread-v3", env_kwargs={"n_agent": 2})
    # a particle world's keywords stay WorldConfig's; a VMAS scenario's are VMAS's to check
    with pytest.raises(ZooError, match="--env-kwargs: unknown key 'N'"):
        load_run_config("itd3", "Collection3-v0", env_kwargs={"N": 2})
    assert env_parameters("vmas:transport") is None
    assert load_run_config("itd3", "VmasTransport-v0", env_kwargs={"package_mass": 2.0}).env_kwargs["package_mass"] == 2.0


def test_kwargs_strings_are_evaluated_once(monkeypatch):
    import sb3_br.zoo.config as config_module
    import sb3_br.zoo.schema as schema_module
    from sb3_br.zoo.exp_manager import with_hyperparams

    calls = []

    def counting(text, where):
        calls.append(text)
        return eval_kwargs(text, where)

    monkeypatch.setattr(config_module, "eval_kwargs", counting)
    monkeypatch.setattr(schema_module, "eval_kwargs", counting)
    cfg = load_run_config("br_td3", "CooperativeCollection-v0", hyperparams={"policy_kwargs": "dict(net_arch=[8])"})
    for _ in range(2):
        assert cfg.model_kwargs([2, 2, 2], ["agent_0", "agent_1", "agent_2"])[1]["policy_kwargs"] == {"net_arch": [8]}
    assert calls == ["dict(net_arch=[8])"] and cfg.hyperparams["policy_kwargs"] == "dict(net_arch=[8])"
    trial = with_hyperparams(cfg, {"policy_kwargs": "dict(net_arch=[4])"})  # a tuning trial: its own string
    assert trial.model_kwargs([2, 2, 2], ["agent_0", "agent_1", "agent_2"])[1]["policy_kwargs"] == {"net_arch": [4]}
    assert calls == ["dict(net_arch=[8])", "dict(net_arch=[4])"]


@pytest.mark.parametrize(
    ("algo", "key", "good", "bad"),
    [
        ("br_td3", "gamma", [0, 0.5, 1, 1.0], [-0.01, 1.01, 2, float("nan"), float("inf"), 10**400]),
        ("br_td3", "tau", [1e-9, 0.01, 1], [0, -0.1, 1.5, 5]),
        ("br_td3", "learning_rate", [1e-4, 3, "lin_0.001", "lin_1e-3"], [0, -1e-3, "lin_0", "lin_-0.1", "lin_1e999"]),
        ("br_td3", "learning_starts", [0, 100, 2.0], [-1, 0.5]),
        ("br_td3", "gradient_steps", [-1, 0, 5], [-2, 1.5]),
        ("br_td3", "target_policy_noise", [0, 0.2], [-0.2, float("inf")]),
        ("br_td3", "target_noise_clip", [0, 0.5], [-0.5]),
        ("br_td3", "n_steps", [1, 3], [0, -1]),
        ("br_td3", "noise_std", [0, 0.1], [-0.1, float("nan")]),
        ("br_td3", "eval_every_episodes", [0, 10], [-1]),
        ("br_sac", "ent_coef", [0, 0.2, "auto", "auto_0.1"], [-0.1, "auto_0", "auto_-1", "auto_x", float("nan")]),
        ("br_sac", "target_entropy", [-2.0, 0, "auto"], [float("nan"), float("-inf"), "high"]),
        ("br_sac", "target_update_interval", [1, 2], [0]),
        ("br_sac", "sde_sample_freq", [-1, 0, 4], [-2]),
    ],
)  # fmt: skip
def test_hyperparameters_with_a_range_refuse_values_outside_it(algo, key, good, bad):
    """gamma:2 or tau:5 used to train without a word; every hyperparameter with a range is checked."""
    from sb3_br.algos import get_algo
    from sb3_br.zoo.schema import validate_hyperparams

    extra = {"noise_type": "normal"} if key == "noise_std" else {}
    for value in good:
        validate_hyperparams({key: value, **extra}, get_algo(algo), "-params")
    for value in bad:
        with pytest.raises(ZooError, match=rf"^-params: '{key}' must be .*, got ") as info:
            validate_hyperparams({key: value, **extra}, get_algo(algo), "-params")
        assert "\n" not in str(info.value)


def test_per_agent_overrides_are_range_checked_too():
    from sb3_br.algos import get_algo
    from sb3_br.zoo.schema import validate_hyperparams

    validate_hyperparams({"agent_kwargs": {"agent_1": {"gamma": 0.9, "own_key": 3}}}, get_algo("br_td3"), "f.yml")
    with pytest.raises(ZooError, match=r"^f\.yml: agent_kwargs\['agent_1'\]: 'tau' must be a number in \(0, 1\], got 2"):
        validate_hyperparams({"agent_kwargs": {"agent_1": {"tau": 2}}}, get_algo("br_td3"), "f.yml")
    with pytest.raises(ZooError, match=r"agent_kwargs\['agent_0'\] must be a mapping of hyperparameters, got 3"):
        validate_hyperparams({"agent_kwargs": {"agent_0": 3}}, get_algo("br_td3"), "f.yml")


@pytest.mark.parametrize("algo", CONFIG_ALGOS)
def test_every_shipped_entry_is_within_the_ranges(algo):
    for env_key in read_yaml(CONFIG_DIR / f"{algo}.yml"):
        if env_key != "default":
            load_run_config(algo, env_key)  # validates every key of the entry, and of the default it extends


# Every shipped entry trains the paper's best response (docs/results_studies.md, "Which best response the
# zoo trains": the anchored one did not meet the anchor studies' rule); the games name it explicitly.
BR_ENTRIES = ["EasyCollection-v0", "Collection3-v0", "SimpleSpread-v3", "VmasNavigation-v0", "VmasBalance-v0",
              "VmasTransport-v0", "VmasGiveWay-v0", "CooperativeCollection-v0", "CooperativeCollectionStatic-v0",
              "CooperativeNavigation-v0", "SimpleAdversary-v3", "SimpleTag-v3", "DifferentialGame-v0",
              "CoordinationTrap-v0"]


@pytest.mark.parametrize("env_key", BR_ENTRIES)
def test_br_entries_train_the_papers_best_response(env_key):
    """No br_td3 or br_sac entry anchors the best response or turns the leader gradient off: both keep
    their Python defaults (br_anchor 0, br_leader_gradient true) wherever an entry names them."""
    for algo in ("br_td3", "br_sac"):
        hp = load_run_config(algo, env_key).hyperparams
        assert hp.get("br_anchor", 0) == 0 and hp.get("br_leader_gradient", True) is True, (algo, env_key)


def test_the_entry_and_params_reach_every_learner():
    """``sb3-br train --algo br_td3 --env Collection3-v0`` builds learners with the paper's method, and
    ``-params br_anchor:100 br_leader_gradient:False`` gives every one of them the anchored one."""
    for overrides, expected in (({}, (0.0, True)), ({"br_anchor": 100, "br_leader_gradient": False}, (100, False))):
        cfg = load_run_config("br_td3", "Collection3-v0", hyperparams={"n_envs": 2, **overrides})
        train, _, _ = make_envs(cfg, seed=0)
        model = make_model(cfg, train, seed=0, verbose=0, device="cpu")
        assert {(a.br_anchor, a.br_leader_gradient) for a in model.agents.values()} == {expected}


# The coordination games' entries: every algorithm's file holds the same learner settings, only the
# algorithms' own keys differ, and br-TD3 trains the paper's best response there.
OWN_KEYS = {"noise_type", "noise_std", "ent_coef", "br_mode", "br_anchor", "br_leader_gradient"}


@pytest.mark.parametrize("env_key", ["DifferentialGame-v0", "CoordinationTrap-v0"])
def test_the_coordination_games_share_learner_settings_and_keep_the_papers_best_response(env_key):
    shared = {algo: {k: v for k, v in load_run_config(algo, env_key).hyperparams.items() if k not in OWN_KEYS}
              for algo in CONFIG_ALGOS}  # fmt: skip
    assert all(settings == shared["itd3"] for settings in shared.values()), shared
    hp = load_run_config("br_td3", env_key).hyperparams
    assert (hp["br_anchor"], hp["br_leader_gradient"], hp["br_mode"]) == (0, True, "dyadic")
    assert load_run_config("br_sac", env_key).hyperparams["ent_coef"] == "auto_0.2"
    with pytest.raises(ZooError, match="unknown key 'goal_radius'"):  # the env's own settings, not a particle world's
        load_run_config("itd3", env_key, env_kwargs={"goal_radius": 0.1})
    assert "heights" in env_parameters(env_key) and "goal_radius" not in env_parameters(env_key)


def test_the_evaluation_schedule_knows_the_games_episode_lengths():
    """A one-step game gives as many episodes as timesteps: the entry's 20 evaluations are there (with
    the particle worlds' 200 steps assumed, 12,800 timesteps would give 64 episodes, fewer than 640)."""
    from sb3_br.zoo.lab.runs import require_evaluations

    require_evaluations(load_run_config("itd3", "DifferentialGame-v0"), "game")
    require_evaluations(load_run_config("itd3", "CoordinationTrap-v0"), "trap")  # 1,000 episodes of 25 steps
    with pytest.raises(ZooError, match="about 600 exploration episodes, fewer than eval_every_episodes=640"):
        require_evaluations(load_run_config("itd3", "DifferentialGame-v0", hyperparams={"n_timesteps": 600}), "game")
    with pytest.raises(ZooError, match="about 20 exploration episodes, fewer than eval_every_episodes=40"):
        require_evaluations(load_run_config("itd3", "CoordinationTrap-v0", hyperparams={"n_timesteps": 500}), "trap")
