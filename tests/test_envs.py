"""The single particle-world envs: PettingZoo API, and Appendix 1 (Eqs. 28-30) checked against hand-computed numbers."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

import envs
from envs import cooperative_collection_v0, cooperative_navigation_v0

MODULES = [cooperative_collection_v0, cooperative_navigation_v0]
# Goals far from every agent of the hand tests, so that only the physics under test changes rewards.
FAR = [(0.9, 0.9), (-0.9, 0.9), (0.9, -0.9), (-0.9, -0.9), (0.0, 0.9)]


def far_goals(n: int) -> np.ndarray:
    return np.array(FAR[:n])


def zero_actions(env: envs.ParticleParallelEnv) -> dict[str, np.ndarray]:
    return {a: np.zeros(2, dtype=np.float32) for a in env.possible_agents}


def act(env: envs.ParticleParallelEnv, **forces: tuple[float, float]) -> dict[str, np.ndarray]:
    """Zero force for every agent except those named, e.g. ``act(env, agent_0=(0.5, 0))``."""
    actions = zero_actions(env)
    actions.update({a: np.array(f, dtype=np.float32) for a, f in forces.items()})
    return actions


# --------------------------------------------------------------------------- PettingZoo API
@pytest.mark.parametrize("module", MODULES, ids=lambda m: m.NAME)
@pytest.mark.parametrize("static_goals", [False, True])
def test_pettingzoo_api(module, static_goals: bool) -> None:
    with warnings.catch_warnings():
        # Box(-inf, inf) observations are the spec; PettingZoo warns about them for non-MPE names.
        warnings.filterwarnings("ignore", message=".*observation space value is")
        parallel_api_test(module.parallel_env(static_goals=static_goals), num_cycles=250)
        parallel_seed_test(lambda: module.parallel_env(static_goals=static_goals))
        api_test(module.env(static_goals=static_goals), num_cycles=250)


@pytest.mark.parametrize("module", MODULES, ids=lambda m: m.NAME)
def test_metadata_spaces_and_agents(module) -> None:
    env = module.parallel_env(n_agents=4)
    assert env.metadata["name"] == module.NAME
    assert env.metadata["render_modes"] == ["human", "rgb_array"] and env.metadata["is_parallelizable"] is True
    assert env.possible_agents == ["agent_0", "agent_1", "agent_2", "agent_3"]
    assert env.agents == []  # before reset
    space = env.observation_space("agent_1")
    assert space is env.observation_space("agent_1") and space.shape == (4 + 8 + 6,) and space.dtype == np.float32
    assert env.action_space("agent_1") is env.action_space("agent_1")
    assert env.action_space("agent_0") is not env.action_space("agent_1")  # seeded per agent
    assert np.all(env.action_space("agent_0").low == -1) and np.all(env.action_space("agent_0").high == 1)
    obs, infos = env.reset(seed=1)
    assert env.agents == env.possible_agents
    assert all(o.dtype == np.float32 and o.shape == (18,) for o in obs.values())
    assert infos["agent_2"] == {"success": False, "n_visited": 0, "collisions": 0}
    assert envs.make(module.ENV_ID).metadata["name"] == module.NAME


# --------------------------------------------------------------------------- Eq. 29 dynamics
def test_eq29_paper_scaling_steps_and_speed_clip() -> None:
    env = cooperative_collection_v0.parallel_env(n_agents=2, goals=far_goals(2), static_goals=True)
    env.reset(seed=0)
    env.set_state(positions=[(0.0, 0.0), (-0.5, -0.5)])
    # p' = p + dt·v uses the old v; v' = 0.9·v + a/m; dt = 0.02, m = 1, a = (0.5, 0).
    expected = [
        (0.0, 0.5),  # p = 0 + 0.02·0 = 0;         v = 0.9·0 + 0.5 = 0.5
        (0.01, 0.95),  # p = 0 + 0.02·0.5 = 0.01;  v = 0.45 + 0.5 = 0.95
        (0.029, 1.0),  # p = 0.01 + 0.019 = 0.029; v = 0.855 + 0.5 = 1.355 → clipped to 1.0
        (0.049, 1.0),  # p = 0.029 + 0.02 = 0.049; v = 0.9 + 0.5 = 1.4 → 1.0
    ]
    for p, v in expected:
        obs, *_ = env.step(act(env, agent_0=(0.5, 0.0)))
        state = env.get_state()
        np.testing.assert_allclose(state["positions"][0], (p, 0.0), atol=1e-12)
        np.testing.assert_allclose(state["velocities"][0], (v, 0.0), atol=1e-12)
        np.testing.assert_allclose(obs["agent_0"][:4], (p, 0.0, v, 0.0), atol=1e-6)
    np.testing.assert_array_equal(env.get_state()["positions"][1], (-0.5, -0.5))  # never pushed


def test_speed_clip_rescales_the_vector() -> None:
    env = cooperative_collection_v0.parallel_env(n_agents=1, goals=far_goals(1), static_goals=True)
    env.reset(seed=0)
    env.set_state(positions=[(0.0, 0.0)])
    env.step(act(env, agent_0=(1.0, 1.0)))
    # v' = (1, 1), ‖v'‖ = √2 > 1 → (1, 1)/√2: direction kept, speed exactly 1.
    np.testing.assert_allclose(env.get_state()["velocities"][0], (1 / math.sqrt(2), 1 / math.sqrt(2)), rtol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "v1", "v2"),
    [
        # force_scaling="dt": v' = 0.9·v + dt·a/m = 0.02·0.5 = 0.01, then 0.009 + 0.01 = 0.019.
        ({"force_scaling": "dt"}, 0.01, 0.019),
        # mass 2: v' = a/2 = 0.25, then 0.225 + 0.25 = 0.475.
        ({"mass": 2.0}, 0.25, 0.475),
        # damping 0.5, dt 0.1: v' = 0.5, then 0.25 + 0.5 = 0.75 (p after two steps = 0.1·0.5 = 0.05).
        ({"damping": 0.5, "dt": 0.1}, 0.5, 0.75),
    ],
)
def test_eq29_options(kwargs: dict, v1: float, v2: float) -> None:
    env = cooperative_collection_v0.parallel_env(n_agents=1, goals=far_goals(1), static_goals=True, **kwargs)
    env.reset(seed=0)
    env.set_state(positions=[(0.0, 0.0)])
    env.step(act(env, agent_0=(0.5, 0.0)))
    assert env.get_state()["velocities"][0, 0] == pytest.approx(v1, abs=1e-12)
    env.step(act(env, agent_0=(0.5, 0.0)))
    assert env.get_state()["velocities"][0, 0] == pytest.approx(v2, abs=1e-12)
    assert env.get_state()["positions"][0, 0] == pytest.approx(env.dt * v1, abs=1e-12)


# --------------------------------------------------------------------------- collisions
def test_head_on_collision_swaps_velocities_separates_and_costs() -> None:
    env = cooperative_collection_v0.parallel_env(n_agents=2, goals=far_goals(2), static_goals=True)
    env.reset(seed=0)
    env.set_state(positions=[(0.0, 0.0), (0.06, 0.0)], velocities=[(0.5, 0.0), (-0.5, 0.0)])
    _, rewards, *_, infos = env.step(zero_actions(env))
    # Move: p0 = 0 + 0.02·0.5 = 0.01, p1 = 0.06 − 0.01 = 0.05 → distance 0.04 < 0.05: collision.
    # Velocities after Eq. 29: ±0.45; approaching → swapped: v0 = −0.45, v1 = +0.45.
    # Overlap 0.01 → each pushed 0.005 apart: p0 = 0.005, p1 = 0.055 (distance 0.05, no overlap).
    state = env.get_state()
    np.testing.assert_allclose(state["velocities"], [(-0.45, 0.0), (0.45, 0.0)], atol=1e-12)
    np.testing.assert_allclose(state["positions"], [(0.005, 0.0), (0.055, 0.0)], atol=1e-9)
    assert np.linalg.norm(state["positions"][1] - state["positions"][0]) >= env.agent_diameter
    # r_i = −(2 goals not visited) − 1 collision = −3.
    assert rewards == {"agent_0": -3.0, "agent_1": -3.0}
    assert infos["agent_0"]["collisions"] == 1 and infos["agent_1"]["collisions"] == 1
    # Next step they separate: p0 = 0.005 − 0.009 = −0.004, p1 = 0.064; no collision, r = −2.
    _, rewards, *_, infos = env.step(zero_actions(env))
    np.testing.assert_allclose(env.get_state()["positions"][:, 0], (-0.004, 0.064), atol=1e-9)
    assert rewards == {"agent_0": -2.0, "agent_1": -2.0} and infos["agent_0"]["collisions"] == 0


def test_oblique_collision_keeps_tangential_components() -> None:
    env = cooperative_collection_v0.parallel_env(n_agents=2, goals=far_goals(2), static_goals=True)
    env.reset(seed=0)
    # After the move p0 = (0.01, 0) and p1 = (0.05, 0): the normal is x.
    env.set_state(positions=[(0.0, -0.004), (0.06, 0.0)], velocities=[(0.5, 0.2), (-0.5, 0.0)])
    env.step(zero_actions(env))
    # Damped: v0 = (0.45, 0.18), v1 = (−0.45, 0); x (normal) swapped, y (tangential) kept.
    np.testing.assert_allclose(env.get_state()["velocities"], [(-0.45, 0.18), (0.45, 0.0)], atol=1e-9)


def test_separating_overlap_costs_but_keeps_velocities() -> None:
    env = cooperative_collection_v0.parallel_env(n_agents=2, goals=far_goals(2), static_goals=True)
    env.reset(seed=0)
    env.set_state(positions=[(0.0, 0.0), (0.01, 0.0)], velocities=[(-0.5, 0.0), (0.5, 0.0)])
    _, rewards, *_ = env.step(zero_actions(env))
    # Move: p0 = −0.01, p1 = 0.02 → distance 0.03 < 0.05, but the pair separates: no swap.
    # Pushed 0.01 each: p0 = −0.02, p1 = 0.03. Still charged: r = −2 − 1.
    state = env.get_state()
    np.testing.assert_allclose(state["velocities"], [(-0.45, 0.0), (0.45, 0.0)], atol=1e-12)
    np.testing.assert_allclose(state["positions"][:, 0], (-0.02, 0.03), atol=1e-9)
    assert rewards["agent_0"] == -3.0


def test_collision_cost_per_agent_collided_with() -> None:
    env = cooperative_collection_v0.parallel_env(n_agents=3, goals=far_goals(3), static_goals=True, collision_cost=0.5)
    env.reset(seed=0)
    # At rest in a row 0.04 apart: pairs (0,1), (1,2) collide, (0,2) at 0.08 does not.
    env.set_state(positions=[(0.0, 0.0), (0.04, 0.0), (0.08, 0.0)])
    _, rewards, *_, infos = env.step(zero_actions(env))
    assert [infos[a]["collisions"] for a in env.possible_agents] == [1, 2, 1]
    # r = −3 goals − 0.5·collisions.
    assert [rewards[a] for a in env.possible_agents] == [-3.5, -4.0, -3.5]


def test_coincident_centres_are_pushed_apart() -> None:
    env = cooperative_collection_v0.parallel_env(n_agents=2, goals=far_goals(2), static_goals=True)
    env.reset(seed=0)
    env.set_state(positions=[(0.3, 0.3), (0.3, 0.3)])
    env.step(zero_actions(env))
    p = env.get_state()["positions"]
    # No normal exists: +x from agent_0 to agent_1 by convention, half the diameter each.
    np.testing.assert_allclose(p, [(0.275, 0.3), (0.325, 0.3)], atol=1e-9)


def test_speed_limit_holds_in_a_crowded_random_rollout() -> None:
    env = cooperative_collection_v0.parallel_env(n_agents=5, arena_size=0.08, max_cycles=200)
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    total = 0
    while env.agents:
        *_, infos = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
        total += sum(i["collisions"] for i in infos.values())
        assert np.linalg.norm(env.get_state()["velocities"], axis=1).max() <= env.max_speed * (1 + 1e-12)
    assert total > 0  # the crowd really collides


# --------------------------------------------------------------------------- goals, rewards, episode end
def test_goal_radius_boundary_is_inclusive() -> None:
    goals = [(0.0, 0.0), (0.5, 0.0)]
    env = cooperative_collection_v0.parallel_env(n_agents=2, goals=goals, static_goals=True)
    env.reset(seed=0)
    # At rest, so p' = p exactly: agent_0 exactly ζ = 0.02 from goal 0, agent_1 just outside goal 1.
    env.set_state(positions=[(0.02, 0.0), (0.5200001, 0.0)])
    _, rewards, _, _, infos = env.step(zero_actions(env))
    assert env.get_state()["visited"].tolist() == [True, False]
    assert infos["agent_0"]["n_visited"] == 1 and rewards["agent_0"] == -1.0


def test_visits_are_sticky_in_collection() -> None:
    env = cooperative_collection_v0.parallel_env(n_agents=2, goals=[(0.0, 0.0), (0.5, 0.5)], static_goals=True)
    env.reset(seed=0)
    env.set_state(positions=[(0.0, 0.0), (-0.5, -0.5)], velocities=[(1.0, 0.0), (0.0, 0.0)])
    _, rewards, *_ = env.step(zero_actions(env))  # p0 = 0.02: still within ζ → goal 0 visited
    assert rewards["agent_0"] == -1.0
    for _ in range(3):  # agent_0 drifts away; goal 0 stays visited
        _, rewards, terms, _, infos = env.step(zero_actions(env))
        assert rewards == {"agent_0": -1.0, "agent_1": -1.0} and infos["agent_1"]["n_visited"] == 1
        assert not terms["agent_0"]
    assert env.get_state()["positions"][0, 0] > 0.05


def test_coverage_is_not_sticky_in_navigation() -> None:
    env = cooperative_navigation_v0.parallel_env(n_agents=2, goals=[(0.0, 0.0), (0.5, 0.5)], static_goals=True)
    env.reset(seed=0)
    env.set_state(positions=[(0.0, 0.0), (-0.5, -0.5)], velocities=[(1.0, 0.0), (0.0, 0.0)])
    _, rewards, *_ = env.step(zero_actions(env))  # p0 = 0.02 → covered
    assert rewards["agent_0"] == -1.0
    _, rewards, _, _, infos = env.step(zero_actions(env))  # p0 = 0.02 + 0.018 = 0.038 → uncovered
    assert rewards["agent_0"] == -2.0 and infos["agent_0"]["n_visited"] == 0


@pytest.mark.parametrize("module", MODULES, ids=lambda m: m.NAME)
def test_success_terminates(module) -> None:
    goals = [(0.0, 0.0), (0.5, 0.5)]
    env = module.parallel_env(n_agents=2, goals=goals, static_goals=True)
    env.reset(seed=0)
    env.set_state(positions=[(0.01, 0.0), (0.5, 0.49)])  # both within ζ of a goal
    _, rewards, terms, truncs, infos = env.step(zero_actions(env))
    assert rewards == {"agent_0": 0.0, "agent_1": 0.0}
    assert terms == {"agent_0": True, "agent_1": True} and truncs == {"agent_0": False, "agent_1": False}
    assert infos["agent_1"] == {"success": True, "n_visited": 2, "collisions": 0}
    assert env.agents == []
    with pytest.raises(RuntimeError, match="episode is over"):
        env.step(zero_actions(env))


def test_collection_success_can_span_steps_navigation_needs_both_at_once() -> None:
    goals = [(0.0, 0.0), (0.5, 0.5)]
    for module, done in ((cooperative_collection_v0, True), (cooperative_navigation_v0, False)):
        env = module.parallel_env(n_agents=2, goals=goals, static_goals=True)
        env.reset(seed=0)
        # Goal 0 was visited earlier in the episode; now only agent_1 is on its goal.
        env.set_state(positions=[(-0.5, -0.5), (0.5, 0.5)], visited=[True, False])
        _, _, terms, _, infos = env.step(zero_actions(env))
        assert terms["agent_0"] is done and infos["agent_0"]["success"] is done


def test_truncation_at_max_cycles() -> None:
    env = cooperative_collection_v0.parallel_env(n_agents=2, goals=far_goals(2), static_goals=True, max_cycles=3)
    env.reset(seed=0)
    env.set_state(positions=[(0.0, 0.0), (0.3, 0.0)])
    for step in (1, 2, 3):
        _, _, terms, truncs, _ = env.step(zero_actions(env))
        assert truncs["agent_0"] is (step == 3) and terms["agent_0"] is False
    assert env.agents == []
    env.reset()
    assert env.agents == env.possible_agents and env.get_state()["steps"] == 0


def test_success_on_the_last_step_is_termination_not_truncation() -> None:
    env = cooperative_collection_v0.parallel_env(n_agents=1, goals=[(0.0, 0.0)], static_goals=True, max_cycles=1)
    env.reset(seed=0)
    env.set_state(positions=[(0.0, 0.0)])
    _, _, terms, truncs, _ = env.step(zero_actions(env))
    assert terms == {"agent_0": True} and truncs == {"agent_0": False}


# --------------------------------------------------------------------------- observations
def test_observation_layout_by_hand() -> None:
    goals = [(0.7, 0.8), (-0.9, 0.0), (0.0, -0.5)]
    env = cooperative_collection_v0.parallel_env(goals=goals, static_goals=True)
    assert env.obs_layout == {"x": slice(0, 4), "y_e": slice(4, 10), "y_-i": slice(10, 14)}
    env.reset(seed=0)
    obs = env.set_state(
        positions=[(0.1, 0.2), (-0.3, 0.4), (0.5, -0.6)],
        velocities=[(0.01, -0.02), (0.03, 0.04), (-0.05, 0.06)],
    )
    expected_agent_1 = [
        -0.3, 0.4, 0.03, 0.04,  # x: p_1, v_1
        1.0, 0.4, -0.6, -0.4, 0.3, -0.9,  # y_e: g_k − p_1 = (0.7+0.3, 0.8−0.4), (−0.9+0.3, 0−0.4), (0+0.3, −0.5−0.4)
        0.4, -0.2, 0.8, -1.0,  # y_−i: p_0 − p_1 = (0.1+0.3, 0.2−0.4), p_2 − p_1 = (0.5+0.3, −0.6−0.4)
    ]  # fmt: skip
    np.testing.assert_allclose(obs["agent_1"], expected_agent_1, atol=1e-6)
    # agent_2's other agents are agent_0 then agent_1, in agent order.
    np.testing.assert_allclose(obs["agent_2"][env.obs_layout["y_-i"]], [-0.4, 0.8, -0.8, 1.0], atol=1e-6)
    assert obs["agent_1"].dtype == np.float32


def test_observe_visited_appends_flags_to_y_e() -> None:
    env = cooperative_collection_v0.parallel_env(
        n_agents=3, observe_visited=True, goals=far_goals(3), static_goals=True
    )
    layout = env.obs_layout
    assert layout == {"x": slice(0, 4), "y_e": slice(4, 13), "y_-i": slice(13, 17)}
    assert env.observation_space("agent_0").shape == (17,)
    env.reset(seed=0)
    obs = env.set_state(positions=[(0.0, 0.0), (0.3, 0.0), (0.6, 0.0)], visited=[False, True, False])
    np.testing.assert_array_equal(obs["agent_0"][10:13], [0.0, 1.0, 0.0])
    assert envs.obs_layout(5, False) == {"x": slice(0, 4), "y_e": slice(4, 14), "y_-i": slice(14, 22)}


# --------------------------------------------------------------------------- seeding and goals
def _rollout(env: envs.ParticleParallelEnv, seed: int, steps: int) -> list[np.ndarray]:
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(123)
    trace = [np.concatenate(list(obs.values()))]
    for _ in range(steps):
        obs, rewards, *_ = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
        trace.append(np.concatenate([*obs.values(), list(rewards.values())]))
    return trace


def test_determinism_under_a_seed() -> None:
    a = _rollout(cooperative_collection_v0.parallel_env(), seed=7, steps=30)
    b = _rollout(cooperative_collection_v0.parallel_env(), seed=7, steps=30)
    c = _rollout(cooperative_collection_v0.parallel_env(), seed=8, steps=30)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[0], c[0])


def test_static_and_random_goals() -> None:
    static = cooperative_collection_v0.parallel_env(static_goals=True)
    static.reset(seed=5)
    layout = static.goals
    assert layout.shape == (3, 2) and np.abs(layout).max() <= 1.0
    for seed in (None, 6):  # later resets, seeded or not, keep the layout drawn at the first seeded one
        static.reset(seed=seed)
        np.testing.assert_array_equal(static.get_state()["goals"], layout)
    again = cooperative_collection_v0.parallel_env(static_goals=True)
    again.reset(seed=5)
    np.testing.assert_array_equal(again.goals, layout)

    random_goals = cooperative_collection_v0.parallel_env(static_goals=False)
    random_goals.reset(seed=5)
    first = random_goals.get_state()["goals"]
    random_goals.reset()
    assert not np.array_equal(first, random_goals.get_state()["goals"]) and random_goals.goals is None

    given = np.array([(0.1, 0.2), (0.3, 0.4), (0.5, 0.6)])
    explicit = cooperative_collection_v0.parallel_env(static_goals=True, goals=given)
    explicit.reset(seed=0)
    np.testing.assert_array_equal(explicit.get_state()["goals"], given)
    np.testing.assert_array_equal(explicit.goals, given)


def test_agents_start_uniform_at_rest_in_the_arena() -> None:
    env = cooperative_collection_v0.parallel_env(n_agents=5, arena_size=2.0)
    starts = []
    for seed in range(40):
        env.reset(seed=seed)
        state = env.get_state()
        assert np.all(state["velocities"] == 0) and not state["visited"].any()
        starts.append(state["positions"])
        starts.append(state["goals"])
    starts = np.concatenate(starts)
    assert np.abs(starts).max() <= 2.0 and np.abs(starts).max() > 1.8  # fills [-2, 2]^2
    assert abs(starts.mean()) < 0.2


def test_agent_starts_do_not_depend_on_static_goals() -> None:
    # Static goals come from a stream of their own: the same seed gives the same first agent starts.
    starts = []
    for static in (False, True):
        env = cooperative_collection_v0.parallel_env(static_goals=static)
        env.reset(seed=11)
        starts.append(env.get_state()["positions"])
    np.testing.assert_array_equal(starts[0], starts[1])


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_copies_are_independent_and_replay(how: str) -> None:
    import copy
    import pickle

    env = cooperative_collection_v0.parallel_env(arena_size=0.1)
    env.reset(seed=0)
    twin = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    rng = np.random.default_rng(0)
    for _ in range(20):
        actions = {a: rng.uniform(-1, 1, 2) for a in env.possible_agents}
        assert env.step(actions)[1] == twin.step(actions)[1]
    np.testing.assert_array_equal(env.get_state()["positions"], twin.get_state()["positions"])
    twin.set_state(positions=np.zeros((3, 2)))  # writes the twin's state only
    assert not np.array_equal(env.get_state()["positions"], twin.get_state()["positions"])
    assert np.array_equal(twin.world.pos, np.zeros((1, 3, 2)))


@pytest.mark.parametrize("static", [False, True])
def test_documented_draw_order(static: bool) -> None:
    # Per reset, world seeded s draws from default_rng(s): agents (N, 2), then goals (N, 2) unless static.
    env = cooperative_collection_v0.parallel_env(static_goals=static)
    env.reset(seed=21)
    first = env.get_state()
    env.reset()
    second = env.get_state()
    rng = np.random.default_rng(21)
    draws = [rng.uniform(-1.0, 1.0, size=(3, 2)) for _ in range(4)]
    np.testing.assert_array_equal(first["positions"], draws[0])
    if static:
        np.testing.assert_array_equal(second["positions"], draws[1])
    else:
        np.testing.assert_array_equal(first["goals"], draws[1])
        np.testing.assert_array_equal(second["positions"], draws[2])
        np.testing.assert_array_equal(second["goals"], draws[3])
