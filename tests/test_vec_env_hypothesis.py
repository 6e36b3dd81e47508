"""Property-based tests of the multi-agent wrapper's input checks (hypothesis, profile ``ci`` in conftest).

:class:`~sb3_br.common.vec_env.MultiAgentVecEnv` takes normalized actions in [-1, 1] and maps them to
the env's bounds. Whatever malformed value it is given (actions, ``n_envs``, a seed, an env with
spaces it cannot normalize) it answers with a one-line ``ValueError`` naming the agent or argument,
before the source env is stepped; a hair outside [-1, 1] (float32 rounding) is clipped, and a
clipped step is exactly the step with the clipped action.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from extras import need
from gymnasium import spaces
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from hypothesis_helpers import finite
from pettingzoo import ParallelEnv

import envs
from sb3_br.common.vec_env import _ACTION_TOLERANCE, MultiAgentVecEnv

simple_spread_v3 = need("mpe2.simple_spread_v3", "mpe")

B = 3  # worlds of the batched source


def team_of(kind: str) -> MultiAgentVecEnv:
    if kind == "make_vec":
        team = MultiAgentVecEnv(envs.make_vec("CooperativeCollection-v0", B, n_agents=3))
    else:
        team = MultiAgentVecEnv(envs.cooperative_collection_v0.parallel_env(n_agents=3))
    team.reset(seed=0)
    return team


def world_state(team: MultiAgentVecEnv) -> dict[str, np.ndarray]:
    source = team.source.env if hasattr(team.source, "env") else team.source
    return source.get_state()


def assert_one_line_naming(exc: BaseException, *names: str) -> None:
    message = str(exc)
    assert "\n" not in message, message
    for name in names:
        assert name in message, (name, message)


def bad_action(shape: tuple[int, ...]) -> st.SearchStrategy[Any]:
    """A normalized action that must be refused: wrong shape, NaN/inf, not reals, outside [-1, 1]."""
    good = finite(-1.0, 1.0)

    @st.composite
    def with_one(draw: st.DrawFn, value: st.SearchStrategy[float]) -> np.ndarray:
        arr = draw(hnp.arrays(np.float64, shape, elements=good))
        arr[draw(st.tuples(*(st.integers(0, s - 1) for s in shape)))] = draw(value) * draw(st.sampled_from([1, -1]))
        return arr

    return st.one_of(
        hnp.arrays(np.float32, hnp.array_shapes(min_dims=0, max_dims=3, max_side=4), elements=finite(-1.0, 1.0, width=32))
        .filter(lambda a: a.shape != shape),
        with_one(st.sampled_from([np.nan, np.inf])),
        with_one(st.floats(1.0 + 10 * _ACTION_TOLERANCE, 1e300)),
        hnp.arrays(hnp.scalar_dtypes().filter(lambda d: d.kind not in "iuf"), shape),
        hnp.arrays(np.float32, shape, elements=finite(-1.0, 1.0, width=32)).map(lambda a: a.astype(str)),
        st.just(None), st.just("0.5"), st.just({"x": 0.5}), st.just([[0.1, 0.2], [0.3]]),
        st.just(np.full(shape, 10**400, dtype=object)),
    )  # fmt: skip


@pytest.mark.parametrize("kind", ["single", "make_vec"])
@given(data=st.data())
def test_a_malformed_action_is_refused_before_the_env_steps(kind: str, data: st.DataObject) -> None:
    team = team_of(kind)
    shape = (team.num_envs, 2)
    agent = data.draw(st.sampled_from(team.agents), label="agent")
    actions = {a: np.zeros(shape, np.float32) for a in team.agents}
    actions[agent] = data.draw(bad_action(shape), label="action")
    before = world_state(team)
    with pytest.raises(ValueError) as info:
        team.step(actions)
    assert_one_line_naming(info.value, repr(agent))
    for key, value in world_state(team).items():
        np.testing.assert_array_equal(value, before[key])


@pytest.mark.parametrize("kind", ["single", "make_vec"])
@given(data=st.data())
def test_missing_extra_or_no_dict_of_actions_is_named(kind: str, data: st.DataObject) -> None:
    team = team_of(kind)
    actions: Any = {a: np.zeros((team.num_envs, 2), np.float32) for a in team.agents}
    choice = data.draw(st.sampled_from(["drop", "extra", "not a dict"]))
    if choice == "drop":
        dropped = data.draw(st.sets(st.sampled_from(team.agents), min_size=1))
        actions = {a: x for a, x in actions.items() if a not in dropped}
        names = [repr(a) for a in sorted(dropped)]
    elif choice == "extra":
        extra = data.draw(st.one_of(st.text(max_size=6), st.integers(), st.none()).filter(lambda k: k not in team.agents))
        actions[extra] = np.zeros((team.num_envs, 2), np.float32)
        names = [repr(extra)]
    else:
        actions = data.draw(st.sampled_from([list(actions.values()), np.zeros((3, team.num_envs, 2)), None, "a"]))
        names = ["actions"]
    with pytest.raises(ValueError) as info:
        team.step(actions)
    assert_one_line_naming(info.value, *names)


@pytest.mark.parametrize("kind", ["single", "make_vec"])
@given(data=st.data(), excess=st.floats(0.0, _ACTION_TOLERANCE * 0.99, exclude_min=True))
def test_an_action_within_the_tolerance_is_exactly_the_clipped_action(kind: str, data: st.DataObject,
                                                                       excess: float) -> None:  # fmt: skip
    team, twin = team_of(kind), team_of(kind)
    shape = (team.num_envs, 2)
    actions = {a: data.draw(hnp.arrays(np.float32, shape, elements=finite(-1.0, 1.0, width=32)))
               for a in team.agents}  # fmt: skip
    agent = data.draw(st.sampled_from(team.agents))
    index = data.draw(st.tuples(st.integers(0, shape[0] - 1), st.integers(0, 1)))
    actions[agent][index] = np.float32(data.draw(st.sampled_from([1.0, -1.0])) * (1.0 + excess))
    step = team.step(actions)
    clipped = twin.step({a: np.clip(x, -1.0, 1.0) for a, x in actions.items()})
    assert np.abs(step.joint_action).max() <= 1.0
    np.testing.assert_array_equal(step.joint_action, clipped.joint_action)
    for key, value in world_state(team).items():
        np.testing.assert_array_equal(value, world_state(twin)[key])


@given(data=st.data())
def test_normalized_actions_land_in_the_env_bounds(data: st.DataObject) -> None:
    """mpe2 acts in [0, 1]: every normalized action in [-1, 1] maps inside it and back."""
    team = MultiAgentVecEnv(simple_spread_v3.parallel_env(N=2, continuous_actions=True, max_cycles=5))
    team.reset(seed=0)
    agent = data.draw(st.sampled_from(team.agents))
    shape = (1, *team.action_space(agent).shape)
    a = data.draw(hnp.arrays(np.float32, shape, elements=finite(-1.0, 1.0, width=32)))
    env_a = team.unscale_action(agent, a)
    box = team.env_action_spaces[agent]
    assert (env_a >= box.low).all() and (env_a <= box.high).all()
    np.testing.assert_allclose(team.scale_action(agent, env_a), a, atol=1e-6)
    team.step({b: a if b == agent else np.zeros((1, *team.action_space(b).shape), np.float32) for b in team.agents})


@given(n_envs=st.one_of(st.integers(max_value=0), st.floats(), st.text(max_size=3), st.none(), st.booleans()))
def test_a_malformed_n_envs_is_named(n_envs: Any) -> None:
    with pytest.raises(ValueError) as info:
        MultiAgentVecEnv(lambda: simple_spread_v3.parallel_env(N=2, continuous_actions=True), n_envs=n_envs)
    assert_one_line_naming(info.value, "n_envs")


@given(seed=st.one_of(st.integers(max_value=-1), st.floats(), st.text(max_size=3), st.booleans(), st.just({})))
def test_a_malformed_seed_is_named(seed: Any) -> None:
    team = MultiAgentVecEnv(simple_spread_v3.parallel_env(N=2, continuous_actions=True, max_cycles=5))
    with pytest.raises(ValueError) as info:
        team.reset(seed=seed)
    assert_one_line_naming(info.value, "seed")


class _SpacesEnv(ParallelEnv):
    """A parallel env that only has spaces: enough for the wrapper's checks of them."""

    metadata: dict[str, Any] = {"name": "spaces_only"}  # noqa: RUF012

    def __init__(self, action_space: spaces.Space) -> None:
        self.possible_agents = ["a", "b"]
        self.agents = list(self.possible_agents)
        self._act = {"a": spaces.Box(-1.0, 1.0, (2,), np.float32), "b": action_space}

    def observation_space(self, agent: str) -> spaces.Space:
        return spaces.Box(-np.inf, np.inf, (3,), np.float32)

    def action_space(self, agent: str) -> spaces.Space:
        return self._act[agent]


@given(
    space=st.one_of(
        st.integers(1, 4).map(spaces.Discrete),
        hnp.arrays(np.float32, 2, elements=finite(-5, 5, width=32)).map(lambda lo: spaces.Box(lo, lo.copy(), dtype=np.float32)),
        st.sampled_from([(-np.inf, 1.0), (0.0, np.inf)]).map(lambda b: spaces.Box(b[0], b[1], (2,), np.float32)),
    )
)
def test_an_action_space_that_cannot_be_normalized_is_named(space: spaces.Space) -> None:
    with pytest.raises(ValueError) as info:
        MultiAgentVecEnv(_SpacesEnv(space))
    assert_one_line_naming(info.value, "'b'", "action space")
