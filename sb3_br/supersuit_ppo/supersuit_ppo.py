"""SB3's own ``PPO`` on SuperSuit copies of a PettingZoo env: the multi-agent recipe of PettingZoo's SB3 tutorial.

What SB3 users write for a PettingZoo world (``docs/modules/ppo_supersuit.md``)::

    env = ss.pad_observations_v0(env); env = ss.pad_action_space_v0(env)  # only where spaces differ
    venv = ss.pettingzoo_env_to_vec_env_v1(env)                           # one vec-env slot per agent
    venv = ss.concat_vec_envs_v1(venv, n_envs, num_cpus=0, base_class="stable_baselines3")
    model = PPO("MlpPolicy", venv)                                        # one policy for every agent
    model.learn(total_timesteps)

:func:`make_supersuit_vec_env` builds that vec env and :class:`SuperSuitPPO` trains SB3's ``PPO``
(unchanged, not a subclass) on it, with the team API around it so that its numbers sit in the same
tables as the teams': ``predict`` and ``predict_normalized`` (agent -> action, each from its own
observation), :func:`~sb3_br.common.evaluation.evaluate_team`, the team callbacks
(``TeamEvalCallback``), one atomic ``save`` file, ``load``, the ONNX export and the zoo
(``--algo ppo_supersuit``). What the recipe does is kept as users get it, and said here:

- **Time limits end episodes as terminations.** SuperSuit's SB3 wrapper folds truncation into
  ``done`` and never sets ``TimeLimit.truncated``, so PPO does not bootstrap through a time limit
  (the teams here do). On the easy preset this is the difference between learning and not
  (``docs/modules/ppo_supersuit.md``); ``bootstrap_time_limits=True`` adds the missing flag, and
  ``IPPO(..., share_parameters=True)`` is the same parameter sharing with the bootstrap.
- **SB3 counts agent rows.** Each vec-env slot is one agent of one copy, so PPO's ``num_timesteps``
  grows by ``n_envs x N`` per joint step. :meth:`SuperSuitPPO.learn` asks PPO for ``N x total_timesteps``
  rows and :attr:`SuperSuitPPO.num_timesteps` reports joint steps times worlds, as the teams count: every
  row of a table sees the same number of joint steps. PPO's own logs (``time/total_timesteps``) count rows.
- **Seeding.** SB3's ``PPO(seed=...)`` fails on SuperSuit's vec env (``ConcatVecEnv`` has no ``seed()``):
  the wrapper seeds SB3's generators itself (``set_random_seed``) inside a random stream of its own,
  and resets the copies once with the seed (copy k gets ``seed + k``), so a seed repeats a run.
- **Agents that leave early** are refused by SuperSuit (``pettingzoo_env_to_vec_env_v1`` asserts it).
"""

from __future__ import annotations

import io
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.type_aliases import MaybeCallback
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import VecEnv

from sb3_br.common import checks, save_load
from sb3_br.common.onpolicy import check_ppo_kwargs
from sb3_br.common.rng import AgentRNG
from sb3_br.common.sb3_callbacks import check_callbacks

MEMBER = "shared"  # the one PPO in the team file (agents/shared.zip)
# Team attributes rebuilt on load (the PPO is saved as its own member).
_NOT_SAVED = ("ppo", "vec_env", "agents")


def _as_parallel_env(env: ParallelEnv | Callable[[], ParallelEnv]) -> ParallelEnv:
    if callable(env) and not isinstance(env, ParallelEnv):
        env = env()
    if not isinstance(env, ParallelEnv):
        raise ValueError(f"SuperSuitPPO needs a PettingZoo ParallelEnv or a callable making one (the recipe copies "
                         f"it with SuperSuit), got {type(env).__name__}; an envs.make_vec batch is not one.")
    return env


def _time_limit_wrapper() -> type:
    """SuperSuit's SB3 wrapper with the one thing it drops: ``TimeLimit.truncated`` in the info of a slot
    whose episode a time limit ended (SuperSuit's ``MarkovVectorEnv`` already puts its terminal observation
    there), so that SB3's PPO bootstraps through it."""
    from supersuit.vector.sb3_vector_wrapper import SB3VecEnvWrapper

    class TimeLimitSB3VecEnvWrapper(SB3VecEnvWrapper):
        def step_wait(self) -> tuple[Any, Any, np.ndarray, list[dict[str, Any]]]:
            observations, rewards, terminations, truncations, infos = self.venv.step_wait()
            terminated, truncated = np.asarray(terminations, bool), np.asarray(truncations, bool)
            dones = terminated | truncated
            for k in np.flatnonzero(dones):
                infos[k]["TimeLimit.truncated"] = bool(truncated[k] and not terminated[k])
            return observations, rewards, dones, infos

    return TimeLimitSB3VecEnvWrapper


def _success_survives_reset(env: ParallelEnv) -> ParallelEnv:
    """``env`` with ``success`` left out of its reset infos. SuperSuit's ``MarkovVectorEnv`` resets a finished
    copy inside ``step`` and merges the reset's infos over the last step's (``{**step_info, **reset_info}``),
    so a reset info's ``success: False`` would overwrite the flag of the episode that just ended, and no
    exploration episode would ever count as a success. Training reads no info, so it is unchanged."""
    from pettingzoo.utils.wrappers import BaseParallelWrapper

    class SuccessSurvivesReset(BaseParallelWrapper):
        def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, Any]:
            observations, infos = self.env.reset(seed=seed, options=options)
            return observations, {a: {k: v for k, v in info.items() if k != "success"} for a, info in infos.items()}

    return SuccessSurvivesReset(env)


def make_supersuit_vec_env(env: ParallelEnv | Callable[[], ParallelEnv], n_envs: int,
                           bootstrap_time_limits: bool = False) -> VecEnv:
    """The PettingZoo tutorial's SB3 vec env: ``n_envs`` copies of ``env``, one slot per agent and copy
    (copy-major, agent order within a copy), observations and actions padded where the agents' differ.

    :param env: a PettingZoo ``ParallelEnv`` (SuperSuit copies it) or a callable returning one
    :param n_envs: copies of the world stepped together
    :param bootstrap_time_limits: ``False`` (the recipe): SuperSuit's SB3 wrapper, which folds time limits
        into ``done``; ``True``: the same wrapper marking them ``TimeLimit.truncated``, as SB3 wants
    """
    import supersuit as ss

    env = _success_survives_reset(_as_parallel_env(env))
    agents = list(env.possible_agents)
    for kind, get, pad in (("observation", env.observation_space, ss.pad_observations_v0),
                           ("action", env.action_space, ss.pad_action_space_v0)):
        for agent in agents:
            if not isinstance(get(agent), spaces.Box):
                raise ValueError(f"Agent {agent!r}: {kind} space must be a gymnasium Box, got {get(agent)}.")
        if any(get(a) != get(agents[0]) for a in agents[1:]):
            env = pad(env)
    venv = ss.pettingzoo_env_to_vec_env_v1(env)
    n_envs = checks.check_positive_int("n_envs", n_envs, "SuperSuitPPO")
    if bootstrap_time_limits:
        return _time_limit_wrapper()(ss.concat_vec_envs_v1(venv, n_envs, num_cpus=0, base_class="gymnasium"))
    return ss.concat_vec_envs_v1(venv, n_envs, num_cpus=0, base_class="stable_baselines3")


@dataclass
class WorldSteps:
    """What the team callbacks read of one step of the copies (``TeamEvalCallback`` reads ``step``):
    ``dones`` and ``success`` per copy, (B,), from PPO's per-slot ``dones`` and ``infos``."""

    dones: np.ndarray
    success: np.ndarray


class _TeamCallbacks(BaseCallback):
    """SB3's callback events of PPO's own loop, handed on to the team's callbacks (``self.model`` in
    them is the :class:`SuperSuitPPO`), with ``step`` and ``dones`` per copy instead of per slot."""

    def __init__(self, team: SuperSuitPPO, callback: BaseCallback, total_timesteps: int) -> None:
        super().__init__(verbose=0)
        self.team, self.callback, self.total_timesteps = team, callback, total_timesteps

    def _team_locals(self) -> dict[str, Any]:
        return {**self.locals, "total_timesteps": self.total_timesteps}

    def _on_training_start(self) -> None:
        self.callback.on_training_start(self._team_locals(), self.globals)

    def _on_rollout_start(self) -> None:
        self.callback.on_rollout_start()

    def _on_step(self) -> bool:
        n_agents, n_envs = self.team.n_agents, self.team.n_envs
        dones = np.asarray(self.locals["dones"], dtype=bool).reshape(n_envs, n_agents).all(axis=1)
        infos = self.locals["infos"]
        success = np.array([any(bool(infos[b * n_agents + j].get("success", False)) for j in range(n_agents))
                            for b in range(n_envs)], dtype=bool)
        step = WorldSteps(dones=dones, success=success)
        self.callback.update_locals({**self._team_locals(), "step": step, "dones": dones})
        keep = self.callback.on_step()
        # As the teams: the callbacks see the step before the team counts its episodes.
        self.team._episode_num += int(dones.sum())
        self.team.n_success_episodes += int(success[dones].sum())
        return keep

    def _on_rollout_end(self) -> None:
        self.callback.on_rollout_end()

    def _on_training_end(self) -> None:
        self.callback.on_training_end()


class SuperSuitPPO:
    """SB3's ``PPO`` on :func:`make_supersuit_vec_env` copies of a PettingZoo env, behind the team API.

    >>> model = SuperSuitPPO("MlpPolicy", env, n_envs=8, seed=0)      # env: a ParallelEnv or a callable
    >>> model.learn(100_000)                                           # joint steps x worlds, as the teams
    >>> actions, _ = model.predict(observations, deterministic=True)   # agent -> action

    :param policy: SB3 PPO's policy (``"MlpPolicy"``)
    :param env: a PettingZoo ``ParallelEnv`` with Box spaces, or a callable returning one; ``None``
        only inside :meth:`load`
    :param n_envs: copies of the world (``n_envs x N`` vec-env slots)
    :param bootstrap_time_limits: ``False`` (default, the recipe as users write it): a time limit ends an
        episode as a termination; ``True``: SuperSuit's wrapper marks it ``TimeLimit.truncated`` and PPO
        bootstraps through it (one change to the recipe, see :func:`make_supersuit_vec_env`)
    :param seed: seed of SB3's generators (in a stream of their own) and of the copies' first reset
    :param verbose: SB3 PPO's verbosity
    :param tensorboard_log: SB3 PPO's TensorBoard folder
    :param device: torch device
    :param ppo_kwargs: SB3 ``PPO`` keyword arguments (SB3's defaults apply), e.g. ``n_steps``,
        ``batch_size``, ``learning_rate``, ``policy_kwargs``

    ``model.ppo`` is the SB3 ``PPO``; ``model.agents[name]`` is that same PPO for every agent. See the
    module docstring for what the recipe does with time limits, step counts and seeds.
    """

    learner_class: ClassVar[type[PPO]] = PPO  # what the zoo reads the hyperparameters off
    copies_parallel_env: ClassVar[bool] = True  # the zoo hands it a ParallelEnv factory, not a batch

    def __init__(self, policy: str | type, env: Any, *, n_envs: int = 8, bootstrap_time_limits: bool = False,
                 seed: int | None = None, verbose: int = 0, tensorboard_log: str | None = None, device: str = "auto",
                 **ppo_kwargs: Any) -> None:
        if not isinstance(bootstrap_time_limits, (bool, np.bool_)):
            raise ValueError(f"bootstrap_time_limits must be True or False, got {bootstrap_time_limits!r}.")
        self.bootstrap_time_limits = bool(bootstrap_time_limits)
        # The checks every team's learners get (one line naming the key), SB3's PPO as the learner.
        checks.check_learner_kwargs("SuperSuitPPO", PPO, "shared", {k: v for k, v in ppo_kwargs.items()
                                                                   if k not in ("policy", "env")})
        check_ppo_kwargs("SuperSuitPPO", ppo_kwargs)
        self.policy, self.n_envs, self.seed = policy, checks.check_positive_int("n_envs", n_envs, "SuperSuitPPO"), seed
        self.verbose, self.tensorboard_log, self.device = verbose, tensorboard_log, device
        self.ppo_kwargs = ppo_kwargs
        self.n_success_episodes = 0
        self._episode_num = 0
        self._env_seed = seed  # the copies' first reset, once per model
        self.rng = AgentRNG(seed)
        par = _as_parallel_env(env)
        self._set_spaces_from(par)
        self.vec_env: VecEnv | None = make_supersuit_vec_env(par, self.n_envs, self.bootstrap_time_limits)
        with self.rng:  # SB3 draws the networks' initial weights from its global generators
            if seed is not None:
                set_random_seed(seed)
            self.ppo = PPO(policy, self.vec_env, verbose=verbose, tensorboard_log=tensorboard_log, device=device,
                           **ppo_kwargs)
        self.agents = dict.fromkeys(self.agent_names, self.ppo)

    def _set_spaces_from(self, env: ParallelEnv) -> None:
        """Each agent's own spaces (what predict reads and writes) and the padded ones the policy sees."""
        self.agent_names = list(env.possible_agents)
        self.observation_spaces = {a: env.observation_space(a) for a in self.agent_names}
        self.env_action_spaces = {a: env.action_space(a) for a in self.agent_names}
        self.action_spaces = {a: spaces.Box(-1.0, 1.0, s.shape, np.float32) for a, s in self.env_action_spaces.items()}

    @property
    def n_agents(self) -> int:
        """Number of agents N."""
        return len(self.agent_names)

    @property
    def num_timesteps(self) -> int:
        """Transitions so far as the teams count them: joint steps times worlds (PPO's rows / N)."""
        return int(self.ppo.num_timesteps) // self.n_agents

    @property
    def logger(self) -> Logger:
        """SB3 PPO's logger."""
        return self.ppo.logger

    def get_env(self) -> VecEnv | None:
        """The SuperSuit vec env PPO trains on."""
        return self.vec_env

    def get_vec_normalize_env(self) -> None:
        """No observation normalization (SB3 callback protocol)."""
        return None

    # ------------------------------------------------------------------ learning
    def _init_callback(self, callback: MaybeCallback) -> BaseCallback:
        if isinstance(callback, list):
            callback = CallbackList(callback)
        if not isinstance(callback, BaseCallback):
            callback = ConvertCallback(callback)
        check_callbacks(callback, type(self).__name__)
        callback.init_callback(self)  # type: ignore[arg-type]
        return callback

    def learn(self, total_timesteps: int, callback: MaybeCallback = None, log_interval: int = 1,
              tb_log_name: str = "SuperSuitPPO", reset_num_timesteps: bool = True,
              progress_bar: bool = False) -> SuperSuitPPO:
        """Train for ``total_timesteps`` transitions (joint steps x worlds): SB3 PPO's ``learn`` for
        ``N x total_timesteps`` agent rows, the team callbacks called at each of its steps.

        :param callback: SB3 callback(s) in the team's terms (``self.model`` in them is this object)
        :param progress_bar: SB3's own progress bar (it counts agent rows)
        """
        total_timesteps = checks.check_positive_int("total_timesteps", total_timesteps, "SuperSuitPPO.learn")
        if self.vec_env is None:
            raise ValueError("SuperSuitPPO has no env: pass env= to load().")
        if reset_num_timesteps:
            self.n_success_episodes, self._episode_num = 0, 0
        if self._env_seed is not None:
            self.vec_env.venv.reset(seed=int(self._env_seed))  # type: ignore[attr-defined]  # copy k: seed + k
            self._env_seed = None
        team_total = total_timesteps + (0 if reset_num_timesteps else self.num_timesteps)
        forward = _TeamCallbacks(self, self._init_callback(callback), team_total)
        self.ppo.verbose, self.ppo.tensorboard_log = self.verbose, self.tensorboard_log
        with self.rng:
            self.ppo.learn(total_timesteps * self.n_agents, callback=forward, log_interval=log_interval,
                           tb_log_name=tb_log_name, reset_num_timesteps=reset_num_timesteps, progress_bar=progress_bar)
        return self

    # ------------------------------------------------------------------ acting
    def _policy_batch(self, observation: dict[str, np.ndarray]) -> tuple[np.ndarray, list[tuple[str, tuple[int, ...]]]]:
        """Every agent's observations padded as ``pad_observations_v0`` pads them, stacked agent-major."""
        if not isinstance(observation, dict) or sorted(observation) != sorted(self.agent_names):
            raise ValueError(f"observation must be a dict agent -> array with keys {self.agent_names}.")
        padded = self.ppo.observation_space.shape
        rows, shapes = [], []
        for name in self.agent_names:
            obs = np.asarray(observation[name], dtype=np.float32)
            own = self.observation_spaces[name].shape
            if obs.shape[-len(own):] != own:
                raise ValueError(f"Observation of {name!r} has shape {obs.shape}, expected {own} or (n, *{own}).")
            batch = obs.reshape(-1, *own)
            if own != padded:  # zeros after each axis, as SuperSuit's pad_to
                batch = np.pad(batch, [(0, 0), *((0, p - o) for p, o in zip(padded, own))])
            rows.append(batch)
            shapes.append((name, obs.shape[: obs.ndim - len(own)]))
        return np.concatenate(rows), shapes

    def predict(self, observation: dict[str, np.ndarray], state: Any = None, episode_start: Any = None,
                deterministic: bool = False) -> tuple[dict[str, np.ndarray], None]:
        """Every agent's action from its own observation by the one shared policy, in the env's own bounds
        (SB3's ``predict``, clipped to the box; a padded action cut to the agent's size and bounds)."""
        batch, shapes = self._policy_batch(observation)
        with self.rng.scope(numpy=False):
            flat, _ = self.ppo.policy.predict(batch, deterministic=deterministic)
        actions, start = {}, 0
        for name, lead in shapes:
            n = int(np.prod(lead)) if lead else 1
            space = self.env_action_spaces[name]
            act = flat[start : start + n][(slice(None), *(slice(0, d) for d in space.shape))]
            actions[name] = np.clip(act, space.low, space.high).astype(space.dtype).reshape(*lead, *space.shape)
            start += n
        return actions, None

    def predict_normalized(self, observation: dict[str, np.ndarray], deterministic: bool = False) -> dict[str, np.ndarray]:
        """:meth:`predict`'s actions mapped to [-1, 1] (what :func:`~sb3_br.common.evaluation.evaluate_team` steps with)."""
        actions, _ = self.predict(observation, deterministic=deterministic)
        out = {}
        for name, act in actions.items():
            space = self.env_action_spaces[name]
            half = ((space.high - space.low) / 2.0).astype(np.float32)
            out[name] = np.clip((act - space.low.astype(np.float32)) / half - 1.0, -1.0, 1.0).astype(np.float32)
        return out

    # ------------------------------------------------------------------ persistence
    def save(self, path: Any) -> None:
        """Write the wrapper and its PPO to one zip file, atomically (the teams' layout, one member ``shared``)."""
        state = {k: v for k, v in self.__dict__.items() if k not in _NOT_SAVED}
        buf = io.BytesIO()
        self.ppo.save(buf)
        save_load.save_team_zip(path, type(self).__name__, state, {MEMBER: buf.getvalue()})

    @classmethod
    def load(cls, path: Any, env: Any = None, device: str = "auto", **kwargs: Any) -> SuperSuitPPO:
        """Load a file written by :meth:`save`; ``env`` (a ParallelEnv or a callable making one) must have the
        same agents and spaces (``None``: predict only). ``kwargs`` go to SB3's ``PPO.load``."""
        saved = save_load.load_team_zip(path)
        if saved.meta["class"] != cls.__name__:
            raise ValueError(f"{saved.path} holds a {saved.meta['class']} team; load it with "
                             f"{saved.meta['class']}.load, not {cls.__name__}.")
        model = cls.__new__(cls)
        model.__dict__.update(saved.state)
        model.vec_env, model.device = None, device
        if env is not None:
            par = _as_parallel_env(env)
            if list(par.possible_agents) != model.agent_names:
                raise ValueError(f"The env's agents {par.possible_agents} differ from the model's agents "
                                 f"{model.agent_names}.")
            for name in model.agent_names:
                for kind, mine, theirs in (("observation", model.observation_spaces[name], par.observation_space(name)),
                                           ("action", model.env_action_spaces[name], par.action_space(name))):
                    if mine != theirs:
                        raise ValueError(f"Agent {name!r}: the env's {kind} space {theirs} differs from the model's {mine}.")
            model.vec_env = make_supersuit_vec_env(par, model.n_envs, getattr(model, "bootstrap_time_limits", False))
            model._env_seed = model.seed  # as SB3's load seeds the env it is given
        model.ppo = save_load.load_learner(PPO, saved, MEMBER, env=model.vec_env, device=device, **kwargs)
        model.agents = dict.fromkeys(model.agent_names, model.ppo)
        return model

    def export(self, folder: Any, opset: int | None = None) -> dict[str, Any]:
        """Each agent's actor (the shared policy, with the agent's padding) as ``{folder}/{agent}.onnx`` + ``.json``."""
        from sb3_br.common.export import DEFAULT_OPSET, export_team

        return export_team(self, folder, DEFAULT_OPSET if opset is None else opset)  # type: ignore[arg-type]

    def __repr__(self) -> str:
        return f"{type(self).__name__}(agents={self.agent_names}, n_envs={self.n_envs})"


def train_supersuit_ppo(env: ParallelEnv | Callable[[], ParallelEnv], total_timesteps: int, n_envs: int = 8,
                        seed: int | None = None, callback: MaybeCallback = None, **ppo_kwargs: Any) -> SuperSuitPPO:
    """PettingZoo's SB3 recipe in one call: :class:`SuperSuitPPO` on ``n_envs`` copies of ``env``, trained for
    ``total_timesteps`` transitions (joint steps x worlds).

    >>> model = train_supersuit_ppo(lambda: envs.make("CooperativeCollection-v0"), 100_000, seed=0)
    >>> evaluate_team(model, envs.make_vec("CooperativeCollection-v0", 10), 50).summary()
    """
    model = SuperSuitPPO("MlpPolicy", env, n_envs=n_envs, seed=seed, **ppo_kwargs)
    return model.learn(total_timesteps, callback=callback)
