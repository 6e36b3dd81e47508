"""Property-based tests of the particle worlds' input checks (hypothesis, profile ``ci`` in conftest).

Whatever malformed value reaches a constructor, ``reset``, ``step`` or the ``set_state`` hook, the
answer is a one-line ``ValueError`` that names the setting or agent at fault, raised before any
state changes; never an exception from deep inside numpy, and never a step that silently goes on
with a wrong value. Out-of-bounds actions are refused beyond ``ACTION_TOLERANCE`` and clipped
within it (float32 rounding), and the clip is exactly a step with the clipped action.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from hypothesis_helpers import finite

import envs
from envs._common import ACTION_TOLERANCE
from envs.core import FORCE_SCALINGS, MAX_MAGNITUDE, WORLD_KEYS

ENV_IDS = ("CooperativeCollection-v0", "CooperativeNavigation-v0")


# --------------------------------------------------------------------------- strategies
@st.composite
def world_settings(draw: st.DrawFn) -> dict[str, Any]:
    """Valid settings of a small world, anywhere in the accepted ranges (the extremes included)."""
    n = draw(st.integers(1, 4))
    small, large = 1.0 / MAX_MAGNITUDE, MAX_MAGNITUDE
    kwargs: dict[str, Any] = {
        "n_agents": n,
        "max_cycles": draw(st.integers(1, 30)),
        "goal_radius": draw(finite(small, large)),
        "dt": draw(finite(small, large)),
        "damping": draw(finite(0.0, 1.0)),
        "mass": draw(finite(small, large)),
        "max_speed": draw(st.one_of(finite(small, large), st.just(np.inf))),
        "agent_diameter": draw(finite(0.0, large)),
        "collision_cost": draw(finite(0.0, large)),
        "arena_size": draw(finite(small, large)),
        "force_scaling": draw(st.sampled_from(["paper", "dt"])),
        "observe_visited": draw(st.booleans()),
        "static_goals": draw(st.booleans()),
    }
    if kwargs["static_goals"] and draw(st.booleans()):
        kwargs["goals"] = draw(hnp.arrays(np.float64, (n, 2), elements=finite(-MAX_MAGNITUDE, MAX_MAGNITUDE)))
    return kwargs


NOT_A_NUMBER = st.one_of(
    st.none(), st.text(max_size=5), st.booleans(), st.just([1.0]), st.just({"x": 1}), st.just(1 + 2j)
)
NON_FINITE = st.sampled_from([np.nan, np.inf, -np.inf])
HUGE_FLOAT = st.floats(MAX_MAGNITUDE * 1.5, 1e308)
HUGE = st.one_of(HUGE_FLOAT, st.just(10**400), st.just(np.float32(3e38)))


def _bad_real(low: float, low_ok: bool, high: float, inf_ok: bool = False) -> st.SearchStrategy[Any]:
    """Values outside ``[low, high]`` (``(low, high]`` when not ``low_ok``), non-numbers and NaN."""
    below = st.floats(max_value=low, allow_nan=False).filter(lambda x: x < low if low_ok else x <= low)
    above = st.floats(min_value=high, allow_nan=False).filter(lambda x: x > high and not (inf_ok and x == np.inf))
    return st.one_of(NOT_A_NUMBER, st.just(np.nan), below, above, st.just(Fraction(-1, 3)),
                     st.just(-(10**400)), HUGE.filter(lambda x: x > high))  # fmt: skip


BAD_SETTINGS: dict[str, st.SearchStrategy[Any]] = {
    "n_agents": st.one_of(st.integers(max_value=0), st.floats(allow_nan=True), NOT_A_NUMBER, st.just(np.int64(0))),
    "max_cycles": st.one_of(st.integers(max_value=0), st.just(2.5), st.just(np.nan), NOT_A_NUMBER),
    "static_goals": st.one_of(st.integers(), st.text(max_size=3), st.none(), st.floats()),
    "observe_visited": st.one_of(st.integers(), st.text(max_size=3), st.none(), st.floats()),
    "goal_radius": _bad_real(1.0 / MAX_MAGNITUDE, True, MAX_MAGNITUDE),
    "dt": _bad_real(1.0 / MAX_MAGNITUDE, True, MAX_MAGNITUDE),
    "damping": _bad_real(0.0, True, 1.0),
    "mass": _bad_real(1.0 / MAX_MAGNITUDE, True, MAX_MAGNITUDE),
    "max_speed": _bad_real(1.0 / MAX_MAGNITUDE, True, MAX_MAGNITUDE, inf_ok=True),
    "agent_diameter": _bad_real(0.0, True, MAX_MAGNITUDE),
    "collision_cost": _bad_real(0.0, True, MAX_MAGNITUDE),
    "arena_size": _bad_real(1.0 / MAX_MAGNITUDE, True, MAX_MAGNITUDE),
    "force_scaling": st.one_of(st.text(max_size=6).filter(lambda t: t not in FORCE_SCALINGS), st.none(), st.integers()),
    "goals": st.one_of(
        hnp.arrays(np.float64, hnp.array_shapes(max_dims=3, max_side=4)).filter(lambda a: a.shape != (3, 2)),
        hnp.arrays(np.float64, (3, 2), elements=st.one_of(NON_FINITE, HUGE_FLOAT)),
        hnp.arrays(hnp.scalar_dtypes().filter(lambda d: d.kind not in "iuf"), (3, 2)),
        st.just([[0.0, 0.0], [0.1], [0.2, 0.2]]), st.just("goals"), st.just([["0", "0"]] * 3),
        st.just([[10**400, 0]] * 3),
    ),
}  # fmt: skip


def assert_one_line_naming(exc: BaseException, *names: str) -> None:
    message = str(exc)
    assert "\n" not in message, message
    for name in names:
        assert name in message, (name, message)


def factory(kind: str, env_id: str) -> Any:
    if kind == "single":
        return lambda **kw: envs.make(env_id, **kw)
    return lambda **kw: envs.make_vec(env_id, 3, **kw)


# --------------------------------------------------------------------------- constructors
def test_the_bad_settings_cover_every_world_setting() -> None:
    assert sorted(BAD_SETTINGS) == sorted(WORLD_KEYS)


@pytest.mark.parametrize("kind", ["single", "vec"])
@given(data=st.data())
def test_a_malformed_setting_is_a_one_line_value_error_naming_it(kind: str, data: st.DataObject) -> None:
    key = data.draw(st.sampled_from(sorted(BAD_SETTINGS)), label="key")
    value = data.draw(BAD_SETTINGS[key], label="value")
    extra = {"static_goals": True} if key == "goals" else {}
    make = factory(kind, data.draw(st.sampled_from(ENV_IDS)))
    with pytest.raises(ValueError) as info:
        make(**{key: value}, **extra)
    assert_one_line_naming(info.value, key)


@pytest.mark.parametrize("kind", ["single", "vec"])
@given(settings_=world_settings(), seed=st.integers(0, 2**32), data=st.data())
@settings(suppress_health_check=[HealthCheck.too_slow])
def test_valid_settings_step_to_finite_well_formed_output(kind: str, settings_: dict, seed: int,
                                                          data: st.DataObject) -> None:  # fmt: skip
    """Anywhere in the accepted ranges, a few steps of any valid actions stay finite and well formed."""
    env = factory(kind, data.draw(st.sampled_from(ENV_IDS)))(**settings_)
    obs, _ = env.reset(seed=seed)
    shape = (2,) if kind == "single" else (env.num_envs, 2)
    for _ in range(3):
        actions = {a: data.draw(hnp.arrays(np.float32, shape, elements=finite(-1.0, 1.0, width=32)))
                   for a in env.possible_agents}  # fmt: skip
        if kind == "single" and not env.agents:
            obs, _ = env.reset()
        obs, rewards, terms, truncs, _ = env.step(actions)
        for agent in env.possible_agents:
            assert obs[agent].dtype == np.float32 and np.isfinite(obs[agent]).all(), agent
            assert np.isfinite(rewards[agent]).all(), agent
            assert np.asarray(terms[agent]).dtype == bool and np.asarray(truncs[agent]).dtype == bool, agent
        state = env.get_state()
        speeds = np.linalg.norm(state["velocities"], axis=-1)
        assert np.isfinite(state["positions"]).all() and (speeds <= env.max_speed * (1 + 1e-12)).all()


# --------------------------------------------------------------------------- actions
def _shape(kind: str) -> tuple[int, ...]:
    return (2,) if kind == "single" else (3, 2)


def _fresh(kind: str, env_id: str, seed: int) -> Any:
    env = factory(kind, env_id)(n_agents=3)
    env.reset(seed=seed)
    return env


def bad_action(shape: tuple[int, ...]) -> st.SearchStrategy[Any]:
    """An action that must be refused: wrong shape, NaN/inf, not real numbers, or well outside [-1, 1]."""
    good = finite(-1.0, 1.0)
    outside = st.floats(1.0 + 10 * ACTION_TOLERANCE, 1e300) | st.just(1e39) | st.just(10**400)

    @st.composite
    def with_one(draw: st.DrawFn, value: st.SearchStrategy[Any]) -> np.ndarray:
        arr = draw(hnp.arrays(np.float64, shape, elements=good)).astype(object)
        index = draw(st.tuples(*(st.integers(0, s - 1) for s in shape)))
        v = draw(value)
        arr[index] = v * draw(st.sampled_from([1, -1]))
        return arr if isinstance(v, int) else arr.astype(np.float64)

    return st.one_of(
        hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=3, max_side=4), elements=good).filter(
            lambda a: a.shape != shape
        ),
        with_one(NON_FINITE),
        with_one(outside),
        hnp.arrays(hnp.scalar_dtypes().filter(lambda d: d.kind not in "iuf"), shape),
        hnp.arrays(np.float32, shape, elements=finite(-1.0, 1.0, width=32)).map(lambda a: a.astype(str)),
        hnp.arrays(np.float32, shape, elements=finite(-1.0, 1.0, width=32)).map(lambda a: a.tolist()).map(str),
        st.just(None), st.just({"x": 0.5}), st.just([[0.1, 0.2], [0.3]]), st.just("0.5"),
    )  # fmt: skip


@pytest.mark.parametrize("kind", ["single", "vec"])
@given(data=st.data(), seed=st.integers(0, 1000))
def test_a_malformed_action_is_refused_and_nothing_moves(kind: str, data: st.DataObject, seed: int) -> None:
    env_id = data.draw(st.sampled_from(ENV_IDS))
    env, twin = _fresh(kind, env_id, seed), _fresh(kind, env_id, seed)
    agent = data.draw(st.sampled_from(env.possible_agents), label="agent")
    actions = {a: np.zeros(_shape(kind), np.float32) for a in env.possible_agents}
    actions[agent] = data.draw(bad_action(_shape(kind)), label="action")
    before = env.get_state()
    with pytest.raises(ValueError) as info:
        env.step(actions)
    assert_one_line_naming(info.value, agent)
    after = env.get_state()
    for key in before:
        np.testing.assert_array_equal(after[key], before[key])
    # No half-written action survives the refusal: the next step is the twin's.
    good = {a: np.full(_shape(kind), 0.3, np.float32) for a in env.possible_agents}
    np.testing.assert_array_equal(env.step(good)[0][agent], twin.step(good)[0][agent])


@pytest.mark.parametrize("kind", ["single", "vec"])
@given(data=st.data())
def test_a_missing_or_extra_agent_is_named(kind: str, data: st.DataObject) -> None:
    env = _fresh(kind, ENV_IDS[0], 0)
    actions: dict[Any, Any] = {a: np.zeros(_shape(kind), np.float32) for a in env.possible_agents}
    if data.draw(st.booleans(), label="drop"):
        dropped = data.draw(st.sets(st.sampled_from(env.possible_agents), min_size=1), label="dropped")
        for a in dropped:
            del actions[a]
        names = [repr(a) for a in sorted(dropped)]
    else:
        extra = data.draw(st.one_of(st.text(max_size=8), st.integers(), st.none()).filter(
            lambda k: k not in env.possible_agents), label="extra")  # fmt: skip
        actions[extra] = np.zeros(_shape(kind), np.float32)
        names = [repr(extra)]
    before = env.get_state()
    with pytest.raises(ValueError) as info:
        env.step(actions)
    assert_one_line_naming(info.value, *names)
    np.testing.assert_array_equal(env.get_state()["positions"], before["positions"])


@pytest.mark.parametrize("kind", ["single", "vec"])
@given(
    data=st.data(),
    excess=st.floats(0.0, ACTION_TOLERANCE * 0.99, exclude_min=True),
    seed=st.integers(0, 1000),
)
def test_an_action_within_the_tolerance_is_exactly_the_clipped_action(kind: str, data: st.DataObject, excess: float,
                                                                       seed: int) -> None:  # fmt: skip
    """Float32 rounding just outside [-1, 1] is clipped (documented in ``envs._common``), and a
    clipped step is bit for bit the step with the clipped action."""
    env_id = data.draw(st.sampled_from(ENV_IDS))
    env, twin = _fresh(kind, env_id, seed), _fresh(kind, env_id, seed)
    shape = _shape(kind)
    actions = {a: data.draw(hnp.arrays(np.float64, shape, elements=finite(-1.0, 1.0))) for a in env.possible_agents}
    agent = data.draw(st.sampled_from(env.possible_agents))
    index = data.draw(st.tuples(*(st.integers(0, s - 1) for s in shape)))
    sign = data.draw(st.sampled_from([1.0, -1.0]))
    actions[agent][index] = sign * (1.0 + excess)
    clipped = {a: np.clip(x, -1.0, 1.0) for a, x in actions.items()}
    assert env.step(actions)[0].keys() == twin.step(clipped)[0].keys()
    for key, value in env.get_state().items():
        np.testing.assert_array_equal(value, twin.get_state()[key])


@pytest.mark.parametrize("kind", ["single", "vec"])
@given(ints=st.data())
def test_integer_actions_are_their_float_values(kind: str, ints: st.DataObject) -> None:
    env, twin = _fresh(kind, ENV_IDS[0], 3), _fresh(kind, ENV_IDS[0], 3)
    dtype = ints.draw(st.sampled_from([np.int8, np.int64, np.uint8]))
    actions = {a: ints.draw(hnp.arrays(dtype, _shape(kind), elements=st.integers(0 if dtype == np.uint8 else -1, 1)))
               for a in env.possible_agents}  # fmt: skip
    env.step(actions)
    twin.step({a: x.astype(np.float64) for a, x in actions.items()})
    np.testing.assert_array_equal(env.get_state()["velocities"], twin.get_state()["velocities"])


@given(value=st.one_of(st.integers(), st.text(max_size=4), st.floats(), st.none(), st.lists(st.integers(), max_size=2)))
def test_vec_render_index_is_checked(value: Any) -> None:
    vec = envs.make_vec(ENV_IDS[0], 3)
    vec.reset(seed=0)
    assume(not (isinstance(value, int) and not isinstance(value, bool) and 0 <= value < 3))
    with pytest.raises(ValueError) as info:
        vec.render(value)
    assert_one_line_naming(info.value, "index")


# --------------------------------------------------------------------------- reset and the state hook
@pytest.mark.parametrize("kind", ["single", "vec"])
@given(seed=st.one_of(st.integers(max_value=-1), st.floats(), st.text(max_size=3), st.booleans(), st.just([0] * 4),
                     st.just(["0"] * 3), st.just([-1] * 3), st.just([0.5])))
def test_a_malformed_seed_is_named(kind: str, seed: Any) -> None:
    env = factory(kind, ENV_IDS[1])()
    with pytest.raises(ValueError) as info:
        env.reset(seed=seed)
    assert_one_line_naming(info.value, "seed")


STATE_FIELDS = ("positions", "velocities", "goals")


@pytest.mark.parametrize("kind", ["single", "vec"])
@given(data=st.data())
def test_a_malformed_state_is_named(kind: str, data: st.DataObject) -> None:
    env = _fresh(kind, ENV_IDS[0], 0)
    n = env.n_agents
    good: dict[str, Any] = {"positions": np.zeros((n, 2)), "velocities": np.zeros((n, 2)), "goals": np.ones((n, 2)),
                            "visited": np.zeros(n, bool), "steps": 0}  # fmt: skip
    key = data.draw(st.sampled_from([*STATE_FIELDS, "visited", "steps"]), label="key")
    if key in STATE_FIELDS:
        bad = data.draw(st.one_of(
            hnp.arrays(np.float64, (n, 2), elements=st.one_of(NON_FINITE, HUGE_FLOAT)),
            hnp.arrays(np.float64, hnp.array_shapes(max_dims=3, max_side=4)).filter(lambda a: a.shape[-2:] != (n, 2)),
            hnp.arrays(hnp.scalar_dtypes().filter(lambda d: d.kind not in "iuf"), (n, 2)),
            st.just([[0.0, 0.0], [0.1]]), st.just("here"),
        ), label="bad")  # fmt: skip
    elif key == "visited":
        bad = data.draw(st.one_of(hnp.arrays(np.int64, (n,)), st.just([True]), st.just("yes"), st.just([[1, 0]])))
    else:
        bad = data.draw(st.one_of(st.integers(max_value=-1), st.floats(), st.text(max_size=2), st.just([[1]]),
                                  st.just(10**30)))  # fmt: skip
    before = env.get_state()
    with pytest.raises(ValueError) as info:
        env.set_state(**{**good, key: bad})
    assert_one_line_naming(info.value, key)
    np.testing.assert_array_equal(env.get_state()["positions"], before["positions"])
