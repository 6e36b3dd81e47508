"""The learners' settings, checked once where the team builds them (API, YAML and CLI alike).

SB3 takes ``gamma=2``, ``buffer_size=0`` or ``learn(total_timesteps=-5)`` without a word and fails
much later (or never) on others: ``tau=5`` as "Action of 'agent_0' contains NaN or inf" thousands
of steps on, ``batch_size=0`` as a reshape error, a 3-d ``NormalActionNoise`` on a 2-d action as a
broadcast error. :func:`check_learner_kwargs` refuses such a setting before any learner exists,
in one line naming the team class, the agent and the key; the zoo's ``make_model`` turns that
``ValueError`` into its one-line error naming the config file. The ranges are the zoo schema's
(``sb3_br.zoo.schema``), so a value refused in a YAML file is refused with the API too.
"""

from __future__ import annotations

import difflib
import inspect
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.noise import ActionNoise, VectorizedActionNoise

# Arguments only the best-response teams (BRTD3, BRSAC) take: a hint when another team gets one.
BR_ONLY = ("teams", "opponents", "br_mode", "br_consensus", "cost_estimate", "use_native_critic", "use_best_response",
           "br_anchor", "br_leader_gradient", "br_target", "br_diagnostics", "br_diagnostics_every", "br_search",
           "leader_search", "search_weight")


def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def _is_real(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def number_check(low: float, high: float = math.inf, *, open_low: bool = False, integer: bool = False,
                 is_int: Callable[[Any], bool] = _is_int, is_real: Callable[[Any], bool] = _is_real
                 ) -> Callable[[Any], str | None]:
    """A check for a finite number (an integer with ``integer``) in ``[low, high]`` (``(low, high]`` with
    ``open_low``): it returns ``None`` when ``v`` is one, else what was expected, in the words every
    error message uses. ``is_int`` and ``is_real`` say which types count: the API's take numpy
    scalars, the zoo schema's (``sb3_br.zoo.schema``) take what YAML gives, ``3.0`` as an integer."""
    kind = "an integer" if integer else "a number"
    if high == math.inf:
        what = f"{kind} {'>' if open_low else '>='} {low:g}"
    else:
        what = f"{kind} in {'(' if open_low else '['}{low:g}, {high:g}]"

    def check(v: Any) -> str | None:
        typed = is_int(v) if integer else is_real(v)
        # An integer is finite; math.isfinite(10**400) would raise OverflowError converting it to float.
        finite = typed and (isinstance(v, (int, np.integer)) or math.isfinite(v))
        ok = finite and (v > low if open_low else v >= low) and v <= high
        return None if ok else what

    return check


def _learning_rate(v: Any) -> str | None:
    if callable(v):
        return None  # a schedule: SB3 calls it with the progress remaining
    return number_check(0.0, open_low=True)(v) and "a number > 0 or a schedule (a callable of the progress remaining)"


def _train_freq(v: Any) -> str | None:
    if _is_int(v) and v >= 1:
        return None
    ok = (isinstance(v, (tuple, list)) and len(v) == 2 and _is_int(v[0]) and v[0] >= 1
          and str(getattr(v[1], "value", v[1])) in ("step", "episode"))
    return None if ok else "a positive integer or (n >= 1, 'step' | 'episode')"


def _ent_coef(v: Any) -> str | None:
    if _is_real(v):
        return number_check(0.0)(v)
    if v == "auto":
        return None
    if isinstance(v, str) and v.startswith("auto_"):
        try:
            initial = float(v[len("auto_"):])
        except ValueError:
            initial = math.nan
        if math.isfinite(initial) and initial > 0:
            return None
    return "a number >= 0, 'auto' or 'auto_<initial value > 0>'"


def _target_entropy(v: Any) -> str | None:
    return None if v == "auto" or (_is_real(v) and math.isfinite(float(v))) else "a finite number or 'auto'"


# Key -> check of the value (None: fits; else what was expected). Only keys a caller gave are checked.
CHECKS: dict[str, Callable[[Any], str | None]] = {
    "learning_rate": _learning_rate,
    "buffer_size": number_check(1, integer=True),
    "learning_starts": number_check(0, integer=True),
    "batch_size": number_check(1, integer=True),
    "tau": number_check(0.0, 1.0, open_low=True),  # 0 freezes the target networks, > 1 overshoots them
    "gamma": number_check(0.0, 1.0),
    "train_freq": _train_freq,
    "gradient_steps": number_check(-1, integer=True),  # -1: as many as transitions collected (SB3)
    "policy_delay": number_check(1, integer=True),
    "target_policy_noise": number_check(0.0),
    "target_noise_clip": number_check(0.0),
    "target_update_interval": number_check(1, integer=True),
    "ent_coef": _ent_coef,
    "target_entropy": _target_entropy,
    "sde_sample_freq": number_check(-1, integer=True),
    "n_steps": number_check(1, integer=True),
}


def _layer_sizes(v: Any) -> bool:
    """Whether ``v`` is a list of hidden layer sizes, integers >= 1 (empty: no hidden layer), as SB3 takes."""
    return isinstance(v, list) and all(_is_int(h) and h >= 1 for h in v)


def _net_arch(v: Any, critic: str = "qf") -> str | None:
    # SB3 asserts a list or a dict (a tuple fails its isinstance check) and only later meets a layer size
    # that is no integer, as a TypeError deep in torch. The dict's critic key is SB3's: ``qf`` for the
    # off-policy learners' Q-networks, ``vf`` for PPO's value network.
    if _layer_sizes(v):
        return None
    if isinstance(v, dict) and set(v) == {"pi", critic} and all(_layer_sizes(v[k]) for k in ("pi", critic)):
        return None
    what = "critics" if critic == "qf" else "value function"
    return f"a list of layer sizes (integers >= 1, e.g. [64, 64]) or dict(pi=[...], {critic}=[...]) (actor, {what})"


def _br_net_arch(v: Any) -> str | None:
    ok = v is None or (isinstance(v, (list, tuple)) and all(_is_int(h) and h >= 1 for h in v))
    return None if ok else "None or a list of layer sizes (integers >= 1, e.g. [64, 64])"


# policy_kwargs keys -> check of the value, as CHECKS (the rest is the policy's to refuse).
POLICY_CHECKS: dict[str, Callable[[Any], str | None]] = {"net_arch": _net_arch, "br_net_arch": _br_net_arch}


def check_policy_kwargs(algo: str, agent: str, policy_kwargs: Any, critic_key: str = "qf") -> None:
    """Refuse a ``policy_kwargs`` that is not a mapping, or a ``net_arch`` / ``br_net_arch`` SB3 would
    meet with an assertion or a torch ``TypeError`` (one line naming the agent and the key).

    :param algo: the team class's name, for the message
    :param agent: the agent the arguments are for
    :param policy_kwargs: the agent's ``policy_kwargs`` (``None``: nothing to check)
    :param critic_key: the critic's key of a dict ``net_arch``, as SB3 names it: ``"qf"`` (TD3, SAC),
        ``"vf"`` (PPO)
    """
    if policy_kwargs is None:
        return
    if not isinstance(policy_kwargs, Mapping):
        raise ValueError(f"{algo}, agent {agent!r}: 'policy_kwargs' must be a dict such as dict(net_arch=[64, 64]), "
                         f"got {policy_kwargs!r}.")
    checks = {**POLICY_CHECKS, "net_arch": lambda v: _net_arch(v, critic_key)}
    for key, check in checks.items():
        if key in policy_kwargs and (expected := check(policy_kwargs[key])) is not None:
            raise ValueError(f"{algo}, agent {agent!r}: policy_kwargs[{key!r}] must be {expected}, "
                             f"got {policy_kwargs[key]!r}.")


def _critic_key(learner_class: type) -> str:
    """``"vf"`` for an SB3 on-policy learner (PPO's value network), ``"qf"`` otherwise."""
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

    return "vf" if isinstance(learner_class, type) and issubclass(learner_class, OnPolicyAlgorithm) else "qf"


def check_seed(owner: str, seed: Any) -> int | None:
    """``seed`` as an int when it is ``None`` or an integer >= 0 (what numpy and the env accept); a
    one-line ``ValueError`` naming ``owner`` otherwise (SB3 meets ``seed="a"`` with a ``TypeError``
    when it first adds to it)."""
    if seed is None:
        return None
    if not _is_int(seed) or seed < 0:
        raise ValueError(f"{owner}: seed must be None or an integer >= 0, got {seed!r}.")
    return int(seed)


def learner_parameters(learner_class: type) -> set[str]:
    """The keyword arguments ``learner_class`` takes: its ``__init__``'s, and its bases' while they pass ``**kwargs`` on."""
    names: set[str] = set()
    for klass in learner_class.__mro__:
        init = klass.__dict__.get("__init__")
        if init is None or klass is object:
            continue
        params = inspect.signature(init).parameters.values()
        names |= {p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
        if not any(p.kind is p.VAR_KEYWORD for p in params):
            break
    return names - {"self"}


def _noise_shape(noise: ActionNoise) -> tuple[int, ...] | None:
    """The shape of one draw of ``noise`` (SB3's Gaussian and Ornstein-Uhlenbeck keep it in ``_mu``)."""
    if isinstance(noise, VectorizedActionNoise):
        noise = noise.base_noise
    mu = getattr(noise, "_mu", None)
    return None if mu is None else tuple(np.shape(mu))


def check_action_noise(algo: str, agent: str, noise: Any, action_space: spaces.Box) -> None:
    """Refuse an SB3 ``ActionNoise`` whose draws do not fit the agent's action (one line naming both shapes)."""
    if noise is None or not isinstance(noise, ActionNoise):
        return
    shape = _noise_shape(noise)
    if shape is None:
        return  # a noise process of the caller's own: its draws are its business
    try:
        fits = np.broadcast_shapes(shape, action_space.shape) == tuple(action_space.shape)
    except ValueError:
        fits = False
    if not fits:
        raise ValueError(
            f"{algo}, agent {agent!r}: action_noise draws shape {shape}, but the agent's action has shape "
            f"{tuple(action_space.shape)}; build it as NormalActionNoise(np.zeros({int(np.prod(action_space.shape))}), ...) "
            "or give each agent its own in agent_kwargs."
        )


def check_learner_kwargs(algo: str, learner_class: type, agent: str, kwargs: Mapping[str, Any],
                         action_space: spaces.Box | None = None) -> None:
    """Refuse a learner keyword argument the learner does not take, or a value out of its range.

    :param algo: the team class's name (``"BRTD3"``), for the message
    :param learner_class: the agent's SB3 learner class
    :param agent: the agent the arguments are for
    :param kwargs: the agent's learner keyword arguments (the team's, then its ``agent_kwargs``)
    :param action_space: the agent's (normalized) action space, to check ``action_noise`` against
    :raises ValueError: one line naming the team class, the agent and the key
    """
    accepted = learner_parameters(learner_class)
    for key, value in kwargs.items():
        if key not in accepted:
            if key == "teams" and "agent_teams" in accepted:  # a br-AC team's own argument, given per agent
                raise ValueError(f"'teams' is a team-level argument; pass teams= to the team, not per agent ({agent!r}).")
            if key in BR_ONLY:
                raise ValueError(f"{algo} has no {key!r}: it is an argument of the best-response teams "
                                 f"(BRTD3, BRSAC) only (agent {agent!r}).")
            close = difflib.get_close_matches(key, sorted(accepted), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ValueError(f"{algo}, agent {agent!r}: unknown argument {key!r} of its learner "
                             f"{learner_class.__name__}{hint}")
        check = CHECKS.get(key)
        expected = check(value) if check is not None else None
        if expected is not None:
            raise ValueError(f"{algo}, agent {agent!r}: {key!r} must be {expected}, got {value!r}.")
    check_policy_kwargs(algo, agent, kwargs.get("policy_kwargs"), _critic_key(learner_class))
    if action_space is not None:
        check_action_noise(algo, agent, kwargs.get("action_noise"), action_space)


def check_positive_int(name: str, value: Any, owner: str = "") -> int:
    """``value`` as an int when it is an integer >= 1; a one-line ``ValueError`` naming ``name`` otherwise.

    For ``learn(total_timesteps=...)`` and ``evaluate_team(n_eval_episodes=...)``: SB3 does nothing
    silently on 0 or a negative count, and an evaluation of no episodes averages to NaN.
    """
    if not _is_int(value) or value < 1:
        raise ValueError(f"{owner + ': ' if owner else ''}{name} must be an integer >= 1, got {value!r}.")
    return int(value)
