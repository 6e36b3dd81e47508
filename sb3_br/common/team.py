"""The team façade: N independent SB3 learners run in lockstep on one multi-agent env.

The team owns the loop (act, step, store, train) and nothing of any agent's learning: each
agent's ``train()`` is its own SB3 method, fed from its own buffer, with its own random stream.
This module builds the team and holds what is not the loop (the SB3 protocol, save and load);
acting and the loop of ``learn()`` are :class:`~sb3_br.common.rollout.TeamRollout`'s.
"""

from __future__ import annotations

import copy
import io
from collections import deque
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.utils import configure_logger

from sb3_br.common import checks, compute, remote, save_load
from sb3_br.common.agent_view import AgentSpaceEnv, PendingRows, PrefixedLogger
from sb3_br.common.layout import AgentLayout
from sb3_br.common.rng import AgentRNG
from sb3_br.common.rollout import TeamRollout
from sb3_br.common.sb3_protocol import TeamProtocol
from sb3_br.common.utils import with_defaults
from sb3_br.common.vec_env import MultiAgentVecEnv, as_team_env

# Keyword arguments that belong to the team, never forwarded to a learner as such.
_TEAM_KWARGS = ("seed", "verbose", "tensorboard_log", "device")
# Team attributes that are rebuilt on load, not saved: the env, the learners (saved one by one) and their
# handles (workers), the logger (and whether the user set it: SB3 saves neither), and the (at most B - 1 per
# agent) transitions waiting for a whole buffer row.
_NOT_SAVED = ("env", "agents", "_handles", "_logger", "_custom_logger", "_last_obs", "ep_info_buffer", "_pending_rows",
              "_acting", "_predict_plans", "_auto_threads")


def _own_copy(kwargs: dict[str, Any]) -> dict[str, Any]:
    """Keyword arguments a learner may keep and change: its own dicts (SB3 writes ``use_sde``
    into ``policy_kwargs``) and its own noise process (a shared one would couple the agents'
    exploration), never the caller's."""
    return {k: copy.deepcopy(v) if isinstance(v, (dict, ActionNoise)) else v for k, v in kwargs.items()}


ACTING = ("exact", "batched")  # TeamAlgorithm's `acting`


class TeamAlgorithm(TeamRollout, TeamProtocol):
    """Base class of the team algorithms (BRTD3, BRSAC, MADDPG, MASAC, ITD3, ISAC; IPPO and MAPPO through
    :class:`~sb3_br.common.onpolicy.OnPolicyTeam`).

    :param policy: the learners' policy (``"MlpPolicy"`` or a class), kept as ``policy_class``; the
        team's ``policy`` is agent -> that agent's SB3 policy (:mod:`sb3_br.common.sb3_protocol`)
    :param env: a PettingZoo ``ParallelEnv`` with Box spaces, an ``envs.make_vec`` batch, or a
        :class:`~sb3_br.common.vec_env.MultiAgentVecEnv`
    :param agent_kwargs: per-agent overrides of the learner keyword arguments, agent -> dict
    :param seed: team seed; agent i's learner is seeded ``seed + i`` and the env ``seed``, once per
        model as SB3 does (at the first reset; a later ``learn()`` continues the env's stream)
    :param verbose: 0 silent, 1 progress logs (stdout), 2 debug
    :param tensorboard_log: folder for TensorBoard logs (``None``: none)
    :param device: torch device of every learner
    :param learners: where each agent's learner trains: ``"local"`` (in this process, one after
        another), ``"process"`` (each in a worker process of its own, in parallel) or ``"ray"``
        (each a Ray actor, possibly on other machines); see :mod:`sb3_br.common.remote`. Same seed,
        same numbers in every mode. Not for MADDPG and MASAC, which train on every agent's data at once
    :param ray_address: ``HOST:PORT`` of the Ray cluster for ``learners="ray"`` (``None``: the Ray
        this process runs, or a new local one)
    :param threads: torch intra-op threads of the gradient steps: ``None`` (default) leaves torch's
        setting as it is; ``n`` trains with n threads and acts with one; ``"auto"`` picks n from this
        process's cores (all of them for ``"local"`` learners, an equal share per worker process); see
        :mod:`sb3_br.common.compute`
    :param precision: ``"float32"`` (default) or ``"bf16"``: the gradient steps' forward and backward
        passes under bfloat16 autocast, parameters and optimizer state in float32 (refused where the CPU
        or GPU lacks bfloat16)
    :param acting: how ``learn()`` computes the exploration actions of agents with TD3's MLP actor
        (:mod:`sb3_br.common.acting`): ``"exact"`` (default) agent by agent, SB3's numbers bit for bit;
        ``"batched"`` one batched forward per group of agents with the same layers and sizes, fewer
        kernel calls on few worlds, its actions SB3's to about 1e-7 (still the same run for the same seed)
    :param learner_kwargs: SB3 keyword arguments of every learner (``learning_rate``,
        ``buffer_size``, ``learning_starts``, ``batch_size``, ``tau``, ``gamma``, ``train_freq``,
        ``gradient_steps``, ``action_noise``, ``policy_kwargs``, ...)

    ``total_timesteps`` and ``num_timesteps`` count transitions: joint steps of one world times
    the number of worlds, as SB3 counts steps of a VecEnv. ``train_freq`` counts transitions
    (``(k, "step")``) or finished episodes (``(k, "episode")``) summed over all worlds, and every
    ``k`` of them trigger one round of ``gradient_steps``: with B worlds the update-to-data ratio
    is the same as with one (SB3 instead refuses episodic ``train_freq`` with several envs).

    Agents that finish early (PettingZoo removes them from ``env.agents``): the team stores such an
    agent's last transition (with its terminal observation), then asks it for no action and stores
    nothing for it until its world's episode ends; meanwhile the others see zeros in its slot of
    the joint action and a reward of 0 for it. Each agent's return and length are its own
    (``ep_info_buffer`` entries hold ``r_agents`` and ``l_agents``). The centralized teams (MADDPG,
    MASAC) read every agent's buffer at the same row and refuse such envs.

    With ``learners="process"`` or ``"ray"`` the team's process keeps an acting copy of each learner
    (``agents``), whose actor follows every training round and whose whole state follows at the end
    of ``learn()`` and on ``save()``; the buffers live with the workers (read them through
    ``replay_buffer``). ``close()`` ends the workers.

    SB3's ``BaseAlgorithm`` API beside learning (``policy``, ``observation_space``, ``action_space``,
    ``get_parameters``, ``set_parameters``, ``set_random_seed``) answers per agent, as mappings agent ->
    that agent's answer (:class:`~sb3_br.common.sb3_protocol.TeamProtocol`). A logger given to
    :meth:`set_logger` is kept by every later ``learn()``, as SB3 keeps one.
    """

    learner_class: ClassVar[type[OffPolicyAlgorithm]]
    # The algorithm's learner defaults where they differ from SB3's, for learners that cannot carry
    # them (SB3's own classes: ITD3, ISAC); the learners written here carry theirs (``default_kwargs``).
    default_learner_kwargs: ClassVar[dict[str, Any]] = {}
    # Whether the learner takes ``layout=AgentLayout`` (the families written here); SB3's own do not.
    learner_takes_layout: ClassVar[bool] = False
    # The critic's key of a dict ``net_arch``, as SB3's learners read it (PPO's value network: "vf").
    net_arch_critic_key: ClassVar[str] = "qf"
    # What a team saved before these options existed trains with.
    threads: int | str | None = None
    precision: str = "float32"
    acting: str = "exact"
    # Whether set_logger() gave the logger (then learn() keeps it, as SB3's _custom_logger).
    _custom_logger: bool = False

    def __init__(
        self,
        policy: str | type,
        env: Any,
        *,
        agent_kwargs: dict[str, dict[str, Any]] | None = None,
        seed: int | None = None,
        verbose: int = 0,
        tensorboard_log: str | None = None,
        device: str = "auto",
        learners: str = "local",
        ray_address: str | None = None,
        threads: int | str | None = None,
        precision: str = "float32",
        acting: str = "exact",
        _init_setup_model: bool = True,
        **learner_kwargs: Any,
    ) -> None:
        remote.check_learners(learners, type(self).__name__, hasattr(self, "_centralized_batch"), ray_address)
        self.threads = compute.check_threads(threads)
        self.precision = compute.check_precision(precision, device)
        if acting not in ACTING:
            raise ValueError(f"acting must be one of {ACTING}, got {acting!r}.")
        self.acting = acting
        self.learners = learners
        self.ray_address = ray_address
        self._handles: dict[str, remote.LearnerHandle] = {}
        self.policy_class = policy
        self.seed = checks.check_seed(type(self).__name__, seed)  # SB3 meets seed="a" as a TypeError at seed + i
        self.verbose = verbose
        self.tensorboard_log = tensorboard_log
        self.device = device
        self.learner_kwargs = learner_kwargs
        self.agent_kwargs = dict(agent_kwargs or {})
        self.env: MultiAgentVecEnv | None = None
        self.agents: dict[str, OffPolicyAlgorithm] = {}
        # The env is seeded at its first reset only (SB3's set_random_seed, once per model).
        self._env_seed: int | None = seed
        self.num_timesteps = 0
        self._total_timesteps = 0
        self._num_timesteps_at_start = 0
        self._episode_num = 0
        self.n_success_episodes = 0
        self.stats_window_size = int(learner_kwargs.get("stats_window_size", 100))
        self.ep_info_buffer: deque[dict[str, Any]] = deque(maxlen=self.stats_window_size)
        self._logger: Logger | None = None
        self._last_obs: dict[str, np.ndarray] | None = None
        self._pending_rows: dict[str, PendingRows] | None = None
        if env is not None:
            self._set_spaces_from(as_team_env(env))
        if _init_setup_model:
            if self.env is None:
                raise ValueError(f"{type(self).__name__} needs an env to build its learners.")
            self._setup_model()

    # ------------------------------------------------------------------ construction
    def _set_spaces_from(self, env: MultiAgentVecEnv) -> None:
        self.env = env
        self.agent_names = list(env.agents)
        self.observation_spaces = dict(env.observation_spaces)
        self.action_spaces = dict(env.action_spaces)
        self.env_action_spaces = dict(env.env_action_spaces)
        obs_dims = [int(np.prod(self.observation_spaces[name].shape)) for name in self.agent_names]
        # Each agent's place in the team, made once here and handed to its learner, buffer and policy.
        self.layouts = dict(zip(self.agent_names, AgentLayout.for_team(env.action_dims, obs_dims)))

    @property
    def n_agents(self) -> int:
        """Number of agents N."""
        return len(self.agent_names)

    @property
    def n_envs(self) -> int:
        """Number of worlds B stepped together."""
        assert self.env is not None
        return self.env.num_envs

    def _learner_kwargs_for(self, agent: str) -> dict[str, Any]:
        unknown = sorted(set(self.agent_kwargs) - set(self.agent_names))
        if unknown:
            raise ValueError(f"agent_kwargs names unknown agents {unknown}; the env's agents are {self.agent_names}.")
        given = {**self.learner_kwargs, **self.agent_kwargs.get(agent, {})}
        # Before the merge with the defaults, which reads policy_kwargs as a mapping.
        checks.check_policy_kwargs(type(self).__name__, agent, given.get("policy_kwargs"), self.net_arch_critic_key)
        kwargs = with_defaults(self.default_learner_kwargs, given)
        for key in _TEAM_KWARGS:
            if key in kwargs:
                raise ValueError(f"{key!r} is a team-level argument; pass it to the team, not per agent ({agent!r}).")
        kwargs.pop("stats_window_size", None)
        # Every setting once, here, whoever gave it (API, YAML, CLI): one line naming the agent and the key.
        checks.check_learner_kwargs(type(self).__name__, self.learner_class, agent, kwargs,
                                    self.action_spaces.get(agent))
        return _own_copy(kwargs)

    def _build_learner(self, name: str, index: int, n_envs: int, owner: str | None = None) -> Any:
        """Agent ``name``'s learner with the team's seed ``seed + index`` on ``n_envs`` rows per step, in its own
        random stream (``owner``: what its view of the env names, the agent by default)."""
        seed_i = None if self.seed is None else self.seed + index
        rng = AgentRNG(seed_i)
        space_env = AgentSpaceEnv(self.observation_spaces[name], self.action_spaces[name], n_envs, owner or name)
        layout = {"layout": self.layouts[name]} if self.learner_takes_layout else {}
        with rng:  # SB3 seeds the global generators while it builds the networks.
            learner = self.learner_class(
                self.policy_class,
                space_env,
                seed=seed_i,
                device=self.device,
                verbose=0,
                **layout,
                **self._learner_kwargs_for(name),
            )
        learner.team_rng = rng
        return learner

    def _setup_model(self) -> None:
        assert self.env is not None
        for i, name in enumerate(self.agent_names):
            self.agents[name] = self._build_learner(name, i, self.n_envs)
        self._use_logger(self.logger)  # train_agents() works before learn(), with a stdout-only logger
        self._eval_mode()
        self._learners_built()
        self._start_learners()

    def _start_learners(self) -> None:
        """One handle per agent (``learners``): with workers, each started from the agent's learner here."""
        remote.close_handles(self._handles)
        env_spaces = None
        if self.env is not None:
            env_spaces = {name: (self.observation_spaces[name], self.action_spaces[name], self.n_envs)
                          for name in self.agent_names}
        # A worker's threads: the team's (an equal share of the cores each, with "auto"), one by default.
        threads = compute.round_threads(self.threads, n_workers=len(self.agents)) or 1
        self._handles = remote.start_handles(self.learners, self.agents, self.layouts, env_spaces, self.device,
                                             self.ray_address, threads=threads, precision=self.precision)

    def _sync_learners(self) -> None:
        """Bring each worker's learner (all networks, optimizers, counters) into its acting copy here."""
        remote.sync_handles(self._handles)

    def close(self) -> None:
        """End the learners' workers (``learners="process"`` or ``"ray"``), after bringing their state here.

        The team still predicts, saves and exports afterwards; the workers' replay buffers are gone
        (save them first with :meth:`save_replay_buffer`). Nothing to do with ``"local"`` learners.
        """
        remote.close_handles(self._handles, sync=True)

    def _eval_mode(self) -> None:
        """Every policy in eval mode: acting and predict call the policies directly."""
        for learner in self.agents.values():
            learner.policy.set_training_mode(False)

    def _learners_built(self) -> None:
        """Once the learners exist: the device they sit on (``"cuda"`` without CUDA is SB3's cpu) and,
        with ``verbose``, one line saying what was built (once: not again at every ``learn()``)."""
        self.device = str(next(iter(self.agents.values())).device)
        if self.verbose >= 1:
            # A team loaded without an env has no worlds yet (predict only, until set_env).
            worlds = f"{self.n_envs} world(s)" if self.env is not None else "no env"
            print(f"{type(self).__name__}: {self.n_agents} agents on {worlds}, device {self.device}")

    # ------------------------------------------------------------------ SB3 protocol
    @property
    def logger(self) -> Logger:
        """The team's SB3 logger (agents log through prefixed views of it)."""
        if self._logger is None:
            self._logger = configure_logger(self.verbose, None, "", True)
        return self._logger

    def set_logger(self, logger: Logger) -> None:
        """Use ``logger`` for the team and every agent (agent keys are prefixed with its name), in every
        later ``learn()`` too: as in SB3, a logger set here replaces the one ``verbose`` and
        ``tensorboard_log`` would configure (until ``load``, which starts with the team's own again)."""
        self._custom_logger = True
        self._use_logger(logger)

    def _use_logger(self, logger: Logger) -> None:
        """``logger`` for the team and, prefixed, every agent (whoever chose it)."""
        self._logger = logger
        for name, learner in self.agents.items():
            learner.set_logger(PrefixedLogger(logger, name))

    @property
    def replay_buffer(self) -> Mapping[str, Any] | None:
        """Every agent's replay buffer, agent -> buffer, read from its learner when asked for (``None``
        before the learners exist)."""
        return remote.ReplayBuffers({name: self._handles[name] for name in self.agents}) if self.agents else None

    def get_env(self) -> MultiAgentVecEnv | None:
        """The team's multi-agent vec env."""
        return self.env

    def get_vec_normalize_env(self) -> None:
        """No observation normalization wrapper is used by teams (SB3 callback protocol)."""
        return None

    def _check_env(self, env: MultiAgentVecEnv) -> None:
        """Refuse an env whose agents or spaces differ from the team's, saying which."""
        if list(env.agents) != list(self.agent_names):
            raise ValueError(f"The env's agents {env.agents} differ from the model's agents {self.agent_names}.")
        for name in self.agent_names:
            for kind, mine, theirs in (
                ("observation", self.observation_spaces[name], env.observation_spaces[name]),
                ("action", self.env_action_spaces[name], env.env_action_spaces[name]),
            ):
                if mine != theirs:
                    raise ValueError(f"Agent {name!r}: the env's {kind} space {theirs} differs from the model's {mine}.")

    def set_env(self, env: Any) -> None:
        """Attach a new env with the same agents and spaces (refuses one that differs)."""
        team_env = as_team_env(env)
        self._check_env(team_env)
        if self.env is not None and team_env.num_envs != self.n_envs:
            raise ValueError(
                f"The new env runs {team_env.num_envs} worlds but the learners were built for {self.n_envs}; "
                f"use {type(self).__name__}.load(path, env) to change the number of worlds."
            )
        self._set_spaces_from(team_env)
        self._last_obs = None

    # ------------------------------------------------------------------ persistence
    def export(self, folder: Any, opset: int | None = None) -> dict[str, Any]:
        """Write each agent's actor alone as ``{folder}/{agent}.onnx`` with ``{agent}.json`` (per-robot deployment).

        :return: agent -> path of its ``.onnx`` file (see :func:`sb3_br.common.export.export_team`)
        """
        # Imported here: torch.onnx and the export module are only needed by those who deploy.
        from sb3_br.common.export import DEFAULT_OPSET, export_team

        return export_team(self, folder, DEFAULT_OPSET if opset is None else opset)

    def save(self, path: Any) -> None:
        """Write every agent (and the team's layout) to one zip file, atomically."""
        self._sync_learners()
        state = {k: v for k, v in self.__dict__.items() if k not in _NOT_SAVED}
        agent_files = {}
        for member, learner in self._saved_learners().items():
            buf = io.BytesIO()
            learner.save(buf)
            agent_files[member] = buf.getvalue()
        save_load.save_team_zip(path, type(self).__name__, state, agent_files)

    def _saved_learners(self) -> dict[str, Any]:
        """The learners the team file holds, by member name (``agents/{member}.zip``): one per agent."""
        return {name: self.agents[name] for name in self.agent_names}

    def _load_learners(self, saved: save_load.TeamFile, device: str, kwargs: dict[str, Any]) -> None:
        """Rebuild ``agents`` from the members of ``saved`` (:meth:`_saved_learners` wrote them)."""
        for name in self.agent_names:
            space_env = None
            if self.env is not None:
                space_env = AgentSpaceEnv(self.observation_spaces[name], self.action_spaces[name], self.n_envs, name)
            # SB3's load puts its kwargs on the learner as they are: each agent gets its own copy.
            self.agents[name] = save_load.load_learner(  # a damaged member: one line naming it and the agent
                self.learner_class, saved, name, env=space_env, device=device, **_own_copy(kwargs)
            )

    @classmethod
    def load(
        cls,
        path: Any,
        env: Any = None,
        device: str = "auto",
        learners: str = "local",
        ray_address: str | None = None,
        **kwargs: Any,
    ) -> TeamAlgorithm:
        """Load a team saved by :meth:`save`; ``env`` must have the same agents and spaces.

        :param env: the env to continue on (``None``: predict only, until :meth:`set_env`)
        :param device: torch device of every learner
        :param learners: where the learners train from now on (whatever the saved team used), see
            :class:`TeamAlgorithm`
        :param ray_address: the Ray cluster for ``learners="ray"``
        :param kwargs: passed to each learner's SB3 ``load``
        """
        remote.check_learners(learners, cls.__name__, hasattr(cls, "_centralized_batch"), ray_address)
        saved = save_load.load_team_zip(path)
        if saved.meta["class"] != cls.__name__:
            raise ValueError(
                f"{saved.path} holds a {saved.meta['class']} team; load it with {saved.meta['class']}.load, "
                f"not {cls.__name__}."
            )
        team = cls.__new__(cls)
        state = dict(saved.state)
        if "policy" in state:  # a team saved when it kept the constructor's argument as `policy`
            state["policy_class"] = state.pop("policy")
        team.__dict__.update(state)
        team.__dict__.update(env=None, agents={}, _handles={}, _logger=None, _custom_logger=False, _last_obs=None,
                             _pending_rows=None)
        team.device, team.learners, team.ray_address = device, learners, ray_address
        compute.check_precision(team.precision, device)  # saved with bf16, loaded where there is none: one line
        team.ep_info_buffer = deque(maxlen=team.stats_window_size)
        # SB3's load seeds the env it is given (its _setup_model); without one, nothing is seeded.
        team._env_seed = team.seed if env is not None else None
        if env is not None:
            team_env = as_team_env(env)
            team._check_env(team_env)
            team._set_spaces_from(team_env)
        team._load_learners(saved, device, kwargs)
        team._use_logger(team.logger)
        team._eval_mode()
        team._learners_built()
        team._start_learners()
        return team

    def save_replay_buffer(self, path: Any) -> None:
        """Write every agent's replay buffer to one file, atomically."""
        save_load.save_buffers_zip(path, {name: self._handles[name].replay_buffer() for name in self.agent_names})

    def load_replay_buffer(self, path: Any) -> None:
        """Load every agent's replay buffer written by :meth:`save_replay_buffer`."""
        buffers = save_load.load_buffers_zip(path)
        if list(buffers) != self.agent_names:
            raise ValueError(
                f"{path} holds buffers of agents {list(buffers)}, but the model's agents are {self.agent_names}."
            )
        for name, buffer in buffers.items():
            learner = self.agents[name]
            if buffer.n_envs != learner.n_envs:
                raise ValueError(
                    f"Agent {name!r}: the saved buffer holds {buffer.n_envs} worlds, the learner runs {learner.n_envs}."
                )
            self._handles[name].set_replay_buffer(buffer)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(agents={self.agent_names}, n_envs={self.env.num_envs if self.env else None})"
