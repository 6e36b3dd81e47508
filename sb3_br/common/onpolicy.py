"""The on-policy team (IPPO, MAPPO): SB3 ``PPO`` learners collecting rollouts in lockstep on one multi-agent env.

The off-policy loop (:mod:`sb3_br.common.rollout`) stores every transition in a replay buffer and trains
whenever a ``train_freq`` falls due. An on-policy learner cannot: its update needs the whole rollout
of the current policy, with the value and log-probability of every action as they were when it was
taken. :class:`OnPolicyTeam` therefore runs SB3's ``OnPolicyAlgorithm.collect_rollouts`` and ``learn``
for a team, the numbers and the order of SB3's calls kept:

- every joint step, each learner acts on its rows: ``policy(obs) -> (actions, values, log_probs)``
  (one agent's worlds, or with ``share_parameters=True`` every agent's worlds at once), the actions
  clipped to [-1, 1] for the env and stored unclipped, as SB3 stores them;
- a time-limit cut is not a terminal state: where an agent was truncated, ``gamma * V(terminal
  observation)`` is added to its reward (SB3's bootstrap of ``TimeLimit.truncated``), and GAE stops
  at every episode end (SB3's ``episode_starts``);
- after ``n_steps`` joint steps (``n_steps`` per world times ``n_envs`` worlds per update, as SB3's
  PPO with a VecEnv) each learner computes its returns and advantages, then trains with its own
  SB3 ``train()`` (clipping, value loss, entropy, epochs over minibatches) in its own random stream.

What a learner's policy reads is :meth:`OnPolicyTeam.policy_inputs`: each agent's own observation
here; MAPPO overrides it with the one seam through which its value function reads the other agents'
observations (:mod:`sb3_br.mappo.mappo`).

Construction, ``predict``, callbacks, the logger, ``save``/``load`` (one atomic file) and ``export`` are
the team façade's (:class:`~sb3_br.common.team.TeamAlgorithm`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.type_aliases import MaybeCallback
from stable_baselines3.common.utils import configure_logger

from sb3_br.common import checks, compute, save_load
from sb3_br.common.agent_view import AgentSpaceEnv, PrefixedLogger
from sb3_br.common.episodes import RunningEpisodes
from sb3_br.common.rng import AgentRNG
from sb3_br.common.team import TeamAlgorithm
from sb3_br.common.utils import DEFAULT_NET_ARCH
from sb3_br.common.vec_env import TeamStep

_Team = TypeVar("_Team", bound="OnPolicyTeam")
SHARED = "shared"  # the member name (file, logger prefix) of the one learner of a team that shares parameters


def check_ppo_kwargs(owner: str, kwargs: Mapping[str, Any]) -> None:
    """Refuse, in one line naming ``owner`` and the key, what SB3's PPO takes and fails on later: an
    ``ent_coef`` that is not a number (SAC's ``"auto"``: PPO does not learn it; the shared checks of
    :mod:`sb3_br.common.checks` allow it for SAC) and ``batch_size < 2`` with advantage normalization
    (SB3's bare ``assert``)."""
    ent_coef = kwargs.get("ent_coef", 0.0)
    if isinstance(ent_coef, (bool, np.bool_)) or not isinstance(ent_coef, (int, float, np.integer, np.floating)):
        raise ValueError(f"{owner}: PPO's 'ent_coef' must be a number >= 0 (PPO does not learn it), got {ent_coef!r}.")
    if kwargs.get("normalize_advantage", True) and kwargs.get("batch_size", 64) < 2:
        raise ValueError(f"{owner}: PPO's 'batch_size' must be at least 2 with normalize_advantage=True, "
                         f"got {kwargs['batch_size']!r}.")


class OnPolicyLearner(PPO):
    """Agent i's learner in an on-policy team: SB3's ``PPO`` (its rollout buffer, GAE, clipping, value
    loss, defaults and argument names), driven by the team, which steps the env for every agent at once.

    Only what the team needs is added: :meth:`act` and :meth:`values` on a batch of the rows the learner
    owns, and one check of the settings SB3 would take and fail on later (``ent_coef`` a number,
    ``batch_size > 1`` with advantage normalization). Its ``train()`` is SB3's, unchanged.
    """

    def __init__(self, policy: Any, env: Any, *args: Any, **kwargs: Any) -> None:
        check_ppo_kwargs(type(self).__name__, kwargs)
        super().__init__(policy, env, *args, **kwargs)

    @property
    def policy_input_space(self) -> Any:
        """What the policy reads and the rollout buffer stores: the agent's own observation space here."""
        return self.observation_space

    def _setup_model(self) -> None:
        super()._setup_model()
        space = self.policy_input_space
        if space != self.observation_space:  # MAPPO: the buffer holds the value function's input too
            assert self.rollout_buffer_class is not None
            self.rollout_buffer = self.rollout_buffer_class(
                self.n_steps, space, self.action_space, device=self.device, gamma=self.gamma,
                gae_lambda=self.gae_lambda, n_envs=self.n_envs, **self.rollout_buffer_kwargs,
            )

    def act(self, inputs: np.ndarray) -> tuple[np.ndarray, th.Tensor, th.Tensor]:
        """SB3's ``policy(obs)`` of ``collect_rollouts`` on (rows, ...) inputs, in the learner's own torch stream:
        the sampled actions (numpy, unclipped), their values and log-probabilities."""
        with self.team_rng.scope(numpy=False), th.no_grad():  # type: ignore[attr-defined]
            actions, values, log_probs = self.policy(th.as_tensor(inputs, device=self.device))
        return actions.cpu().numpy(), values, log_probs

    def values(self, inputs: np.ndarray) -> th.Tensor:
        """``V(inputs)``, (rows, 1): the bootstrap values of SB3's ``collect_rollouts``."""
        with th.no_grad():
            return self.policy.predict_values(th.as_tensor(inputs, device=self.device))


class OnPolicyTeam(TeamAlgorithm):
    """Base of the on-policy teams (:class:`~sb3_br.ippo.IPPO`, :class:`~sb3_br.mappo.MAPPO`).

    :param share_parameters: ``False`` (default): one PPO per agent, each on its own rows (``n_steps x
        n_envs`` per update); ``True``: one PPO over every agent's rows (``n_steps x n_envs x N`` per
        update), the parameter sharing of SuperSuit's recipe; refused unless every agent has the same
        observation and action space
    :param learner_kwargs: SB3 ``PPO`` keyword arguments of every learner (``learning_rate``, ``n_steps``,
        ``batch_size``, ``n_epochs``, ``gamma``, ``gae_lambda``, ``clip_range``, ``ent_coef``, ``vf_coef``,
        ``max_grad_norm``, ``target_kl``, ``policy_kwargs``, ...); SB3's defaults apply, with (64, 64)
        hidden layers (SB3's default for PPO too)

    Other arguments: see :class:`~sb3_br.common.team.TeamAlgorithm`. ``learners`` must be ``"local"``
    and ``acting`` ``"exact"``: a rollout is collected and trained in the team's process. Every learner
    uses the same ``n_steps`` (the team collects one rollout for all). ``log_interval`` of ``learn()``
    counts rollouts (SB3's on-policy meaning, default 1), not episodes.

    Agents that finish before the others and a world reset between an agent's steps cannot be laid out
    in a rollout buffer of one cell per world and step: an env where an agent leaves early is refused
    at that step, in one line naming the agent. ``total_timesteps`` counts transitions of one world
    times the number of worlds, as for the off-policy teams, so every team of a table sees the same
    number of joint steps.
    """

    learner_class: ClassVar[type[OnPolicyLearner]]  # type: ignore[assignment]
    default_learner_kwargs: ClassVar[dict[str, Any]] = {"policy_kwargs": {"net_arch": DEFAULT_NET_ARCH}}
    net_arch_critic_key: ClassVar[str] = "vf"
    share_parameters: bool = False

    def __init__(self, policy: str | type, env: Any, *, share_parameters: bool = False, learners: str = "local",
                 acting: str = "exact", **kwargs: Any) -> None:
        name = type(self).__name__
        if learners != "local":
            raise ValueError(f"{name} trains in the team's process (a rollout is collected and used at once): "
                             f"learners must be 'local', got {learners!r}.")
        if acting != "exact":
            raise ValueError(f"{name} samples from each PPO policy itself: acting must be 'exact', got {acting!r}.")
        if not isinstance(share_parameters, (bool, np.bool_)):
            raise ValueError(f"share_parameters must be True or False, got {share_parameters!r}.")
        self.share_parameters = bool(share_parameters)
        super().__init__(policy, env, learners=learners, acting=acting, **kwargs)

    # ------------------------------------------------------------------ construction
    def _setup_model(self) -> None:
        if self.share_parameters:
            self._check_shareable()
            learner = self._build_learner(self.agent_names[0], 0, self.n_envs * self.n_agents, owner=SHARED)
            self.agents = dict.fromkeys(self.agent_names, learner)
            self._use_logger(self.logger)
            self._eval_mode()
            self._learners_built()
            self._start_learners()
        else:
            super()._setup_model()
        steps = {name: learner.n_steps for name, learner in self.agents.items()}
        if len(set(steps.values())) > 1:
            raise ValueError(f"Every agent of a {type(self).__name__} team collects one rollout: they need the same "
                             f"n_steps, got {steps}.")

    def _check_shareable(self) -> None:
        """One PPO for every agent needs one observation space and one action space, and no per-agent settings."""
        if self.agent_kwargs:
            raise ValueError(f"share_parameters=True trains one PPO for every agent: agent_kwargs for "
                             f"{sorted(self.agent_kwargs)} cannot apply; pass the settings to the team.")
        first = self.agent_names[0]
        for name in self.agent_names[1:]:
            for kind, spaces_ in (("observation", self.observation_spaces), ("action", self.env_action_spaces)):
                if spaces_[name] != spaces_[first]:
                    raise ValueError(
                        f"share_parameters=True needs identical spaces: agent {name!r} has {kind} space "
                        f"{spaces_[name]} but {first!r} has {spaces_[first]} (use share_parameters=False, or pad "
                        "them as sb3_br.SuperSuitPPO does)."
                    )

    def _learner_groups(self) -> list[tuple[OnPolicyLearner, list[str]]]:
        """Each distinct learner and the agents whose rows it owns, agent order (computed, never stored:
        an attribute holding the learners would be pickled into the team file beside them)."""
        groups: dict[int, tuple[OnPolicyLearner, list[str]]] = {}
        for name in self.agent_names:
            learner = self.agents[name]
            groups.setdefault(id(learner), (learner, []))[1].append(name)
        return list(groups.values())

    def _use_logger(self, logger: Logger) -> None:
        """``logger`` for the team and every learner (a learner's keys prefixed with its agent, or ``shared``)."""
        self._logger = logger
        for learner, names in self._learner_groups():
            learner.set_logger(PrefixedLogger(logger, SHARED if self.share_parameters else names[0]))

    def set_random_seed(self, seed: int | None = None) -> None:
        """SB3's ``set_random_seed`` for the team (:class:`~sb3_br.common.sb3_protocol.TeamProtocol`); the
        one learner of a team that shares parameters from ``seed`` itself, as at construction."""
        if seed is None or not self.share_parameters:
            super().set_random_seed(seed)
            return
        seed = checks.check_seed(f"{type(self).__name__}.set_random_seed", seed)
        assert seed is not None
        rng = AgentRNG(seed)
        learner = self.agents[self.agent_names[0]]
        with rng:
            learner.set_random_seed(seed)
        learner.team_rng = rng  # type: ignore[attr-defined]
        self._env_seed = seed

    def _saved_learners(self) -> dict[str, Any]:
        if not self.share_parameters:
            return super()._saved_learners()
        return {SHARED: self.agents[self.agent_names[0]]}

    def _load_learners(self, saved: save_load.TeamFile, device: str, kwargs: dict[str, Any]) -> None:
        if not self.share_parameters:
            super()._load_learners(saved, device, kwargs)
            return
        space_env = None
        if self.env is not None:
            name = self.agent_names[0]
            space_env = AgentSpaceEnv(self.observation_spaces[name], self.action_spaces[name],
                                      self.n_envs * self.n_agents, SHARED)
        learner = save_load.load_learner(self.learner_class, saved, SHARED, env=space_env, device=device, **kwargs)
        self.agents = dict.fromkeys(self.agent_names, learner)

    # ------------------------------------------------------------------ no replay buffer
    @property
    def replay_buffer(self) -> None:
        """On-policy learners keep no replay buffer (``None``: SB3's ``CheckpointCallback`` saves none)."""
        return None

    @property
    def rollout_buffers(self) -> dict[str, Any]:
        """Every learner's SB3 ``RolloutBuffer``, by agent (one buffer for every agent with ``share_parameters``)."""
        return {name: learner.rollout_buffer for name, learner in self.agents.items()}

    def save_replay_buffer(self, path: Any) -> None:
        """Refused: an on-policy team keeps no replay buffer."""
        raise ValueError(f"{type(self).__name__} is on-policy: it keeps no replay buffer to save (its rollout is "
                         "used once, then discarded).")

    def load_replay_buffer(self, path: Any) -> None:
        """Refused: an on-policy team keeps no replay buffer."""
        raise ValueError(f"{type(self).__name__} is on-policy: it has no replay buffer to load.")

    # ------------------------------------------------------------------ acting
    def predict_normalized(self, observation: dict[str, np.ndarray], deterministic: bool = False) -> dict[str, np.ndarray]:
        """Each agent's action from its own observation only, clipped to [-1, 1] (SB3's ``predict`` clips
        the Gaussian's action to the box the same way)."""
        actions = super().predict_normalized(observation, deterministic)
        return {name: np.clip(act, -1.0, 1.0) for name, act in actions.items()}

    def policy_inputs(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """What each agent's policy reads during training, agent -> (B, ...): its own observation (IPPO).

        :param observations: agent -> (B, obs_dim) observation of every world
        """
        return dict(observations)

    def _group_inputs(self, inputs: Mapping[str, np.ndarray], names: list[str]) -> np.ndarray:
        """The rows of one learner: its agents' inputs stacked agent-major, (len(names) * B, ...)."""
        return inputs[names[0]] if len(names) == 1 else np.concatenate([inputs[n] for n in names], axis=0)

    # ------------------------------------------------------------------ learning
    def _setup_learn(  # type: ignore[override]
        self, total_timesteps: int, callback: MaybeCallback, reset_num_timesteps: bool, tb_log_name: str,
        progress_bar: bool,
    ) -> tuple[int, BaseCallback]:
        total_timesteps = self._start_counting(total_timesteps, reset_num_timesteps)
        if reset_num_timesteps or self._last_obs is None:
            seed, self._env_seed = self._env_seed, None  # seeded once per model (SB3)
            self._last_obs = self.env.reset(seed=seed)
            self._episodes = RunningEpisodes(self.n_envs, self.n_agents)
            # SB3's _last_episode_starts: every row starts an episode.
            self._last_episode_starts = {names[0]: np.ones(len(names) * self.n_envs, dtype=bool)
                                         for _, names in self._learner_groups()}
        if not self._custom_logger:  # SB3's _setup_learn: a logger given to set_logger() is kept
            self._use_logger(configure_logger(self.verbose, self.tensorboard_log, tb_log_name, reset_num_timesteps))
        for learner, _ in self._learner_groups():
            learner.num_timesteps = self.num_timesteps
            learner._total_timesteps = total_timesteps
        self._eval_mode()
        self._auto_threads = compute.round_threads(self.threads) if self.threads == compute.AUTO else None
        return total_timesteps, self._init_callback(callback, progress_bar)

    def learn(  # type: ignore[override]
        self: _Team,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int | None = 1,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> _Team:
        """Collect a rollout of ``n_steps`` joint steps, train every learner on it, until ``total_timesteps``
        transitions (SB3's ``OnPolicyAlgorithm.learn`` for a team).

        :param callback: SB3 callback(s); ``self.model`` in them is this team
        :param log_interval: dump the logs every ``log_interval`` rollouts (``None``: never)
        :param tb_log_name: TensorBoard run name (default: the class name)
        :param reset_num_timesteps: start counting from 0 (False: continue a previous run)
        :param progress_bar: show a progress bar (tqdm/rich)
        """
        tb_log_name = tb_log_name or type(self).__name__
        total_timesteps, callback = self._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name,
                                                      progress_bar)
        callback.on_training_start(locals(), globals())
        iteration = 0
        with compute.torch_threads(None if self.threads is None else 1):
            while self.num_timesteps < total_timesteps:
                if not self._collect_rollout(callback):
                    break
                iteration += 1
                for learner, _ in self._learner_groups():
                    learner._update_current_progress_remaining(self.num_timesteps, total_timesteps)
                if log_interval is not None and iteration % log_interval == 0:
                    self.logger.record("time/iterations", iteration, exclude="tensorboard")
                    self.dump_logs()
                self.train_agents()  # type: ignore[call-arg]
        callback.on_training_end()
        return self

    def _collect_rollout(self, callback: BaseCallback) -> bool:
        """Fill every learner's rollout buffer with ``n_steps`` joint steps of all worlds (SB3's
        ``collect_rollouts``); False when a callback stopped training."""
        assert self.env is not None and self._last_obs is not None
        groups = self._learner_groups()
        n_steps = groups[0][0].n_steps
        for learner, _ in groups:
            learner.policy.set_training_mode(False)
            learner.rollout_buffer.reset()
        callback.on_rollout_start()
        for _ in range(n_steps):
            obs = self._last_obs
            inputs = self.policy_inputs(obs)
            acted = []
            actions: dict[str, np.ndarray] = {}
            for learner, names in groups:
                rows = self._group_inputs(inputs, names)
                sampled, values, log_probs = learner.act(rows)
                acted.append((learner, names, rows, sampled, values, log_probs))
                # SB3 clips the unbounded Gaussian's action to the box and stores it unclipped.
                clipped = np.clip(sampled, -1.0, 1.0).astype(np.float32)
                for k, name in enumerate(names):
                    actions[name] = clipped[k * self.n_envs : (k + 1) * self.n_envs]
            step = self.env.step(actions)
            self.num_timesteps += self.n_envs
            for learner, _ in groups:
                learner.num_timesteps = self.num_timesteps
            # The names SB3's collect_rollouts hands its callbacks (StopTrainingOnMaxEpisodes reads `dones`).
            new_obs, rewards, dones, infos = step.observations, step.joint_reward, step.dones, step.infos
            callback.update_locals(locals())
            if not callback.on_step():
                return False
            self._refuse_agents_leaving(step)
            self._count_episodes(step)
            next_inputs = None
            for learner, names, rows, sampled, values, log_probs in acted:
                index = [self.agent_names.index(n) for n in names]
                group_rewards = step.joint_reward[:, index].T.reshape(-1).astype(np.float32)
                truncated = step.agent_truncated[:, index].T.reshape(-1)
                if truncated.any():  # SB3's bootstrap through a time limit: r += gamma * V(terminal observation)
                    if next_inputs is None:
                        next_inputs = self.policy_inputs(step.next_observations)
                    terminal_rows = self._group_inputs(next_inputs, names)
                    # Row by row, as SB3 does: a batched forward may round its last bit otherwise.
                    for r in np.flatnonzero(truncated):
                        terminal_value = learner.values(terminal_rows[r : r + 1])[0]
                        group_rewards[r] += (learner.gamma * terminal_value).item()  # float32, as SB3 adds it
                learner.rollout_buffer.add(rows, sampled, group_rewards, self._last_episode_starts[names[0]], values,
                                           log_probs)
                self._last_episode_starts[names[0]] = step.agent_dones[:, index].T.reshape(-1)
            self._last_obs = step.observations
        inputs = self.policy_inputs(self._last_obs)
        for learner, names in groups:
            last_values = learner.values(self._group_inputs(inputs, names))
            learner.rollout_buffer.compute_returns_and_advantage(last_values=last_values,
                                                                 dones=self._last_episode_starts[names[0]])
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True

    def _refuse_agents_leaving(self, step: TeamStep) -> None:
        """One line naming the agent that finished while its world's episode goes on (see the class docstring)."""
        left = step.agent_dones & ~step.dones[:, None]
        if left.any():
            name = self.agent_names[int(np.flatnonzero(left.any(axis=0))[0])]
            raise ValueError(
                f"Agent {name!r} left the episode before the others, but {type(self).__name__}'s rollout buffers hold "
                "one transition per world and step for every agent (GAE runs along each world); use an env where "
                "all agents finish together."
            )

    def _count_episodes(self, step: TeamStep) -> None:
        """Each finished episode's returns, lengths and success (the team's ``ep_info_buffer``, ``d_ex``)."""
        done, finished = self._episodes.update(step)
        if len(done):
            self.ep_info_buffer.extend(finished)
            self.n_success_episodes += sum(int(info["success"]) for info in finished)
            self._episode_num += len(done)

    def train_agents(self, agents: list[str] | None = None) -> None:  # type: ignore[override]
        """Run each learner's own SB3 PPO ``train()`` on its rollout, in its own random streams (numpy draws
        the minibatch order, torch nothing else), with the team's ``threads`` and ``precision``.

        :param agents: restrict to the learners of these agents (default: all)
        """
        if agents is not None and (isinstance(agents, (int, dict)) or not all(a in self.agents for a in agents)):
            raise ValueError(f"{type(self).__name__}.train_agents takes the agents to train (a list of names in "
                             f"{self.agent_names}), not gradient steps: PPO trains n_epochs on its rollout, got {agents!r}.")
        with self._round_scope():
            for learner, names in self._learner_groups():
                if agents is not None and not set(names) & set(agents):
                    continue
                with learner.team_rng:  # type: ignore[attr-defined]
                    learner.train()
                learner.policy.set_training_mode(False)  # acting calls the policy directly, in eval mode
