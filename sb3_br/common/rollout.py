"""How a team acts and learns: its agents' actions, the lockstep loop of ``learn()`` and its episode bookkeeping.

:class:`TeamRollout` is the half of :class:`~sb3_br.common.team.TeamAlgorithm` that runs: ``predict``
(each agent from its own observation), then ``learn``'s loop, one joint step at a time -- act
(one forward per agent, or per group of alike agents with ``acting="batched"``), step every world,
store one transition per agent in its own buffer, count finished episodes, and train the agents
that are due, as SB3's ``OffPolicyAlgorithm.collect_rollouts`` and ``learn`` do for one agent. The
other half (construction, the SB3 protocol, persistence) is the façade in
:mod:`sb3_br.common.team`, which builds the state read here.
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections import deque
from typing import Any, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback, ProgressBarCallback
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import MaybeCallback
from stable_baselines3.common.utils import configure_logger

from sb3_br.common import checks, compute, remote
from sb3_br.common.acting import Plans, TeamActing, run_plan
from sb3_br.common.agent_view import PendingRows, check_agents_may_leave, store_step
from sb3_br.common.episodes import RunningEpisodes, record_rollout
from sb3_br.common.layout import AgentLayout
from sb3_br.common.noise import noise_per_world, reset_finished
from sb3_br.common.sb3_callbacks import check_callbacks
from sb3_br.common.schedule import TrainSchedule
from sb3_br.common.vec_env import MultiAgentVecEnv, TeamStep

_Team = TypeVar("_Team", bound="TeamRollout")


class TeamRollout:
    """Acting and the lockstep learning loop of a team (mixed into :class:`~sb3_br.common.team.TeamAlgorithm`).

    The attributes below are the façade's (set by its constructor, ``set_env`` and ``load``); the
    loop reads them and advances the counters.
    """

    env: MultiAgentVecEnv | None
    agent_names: list[str]
    agents: dict[str, OffPolicyAlgorithm]
    layouts: dict[str, AgentLayout]
    observation_spaces: dict[str, spaces.Space]
    action_spaces: dict[str, spaces.Space]
    env_action_spaces: dict[str, spaces.Box]
    verbose: int
    tensorboard_log: str | None
    num_timesteps: int
    n_success_episodes: int
    stats_window_size: int
    ep_info_buffer: deque[dict[str, Any]]
    _handles: dict[str, remote.LearnerHandle]
    learners: str
    device: str
    threads: int | str | None
    precision: str
    acting: str
    _env_seed: int | None
    _total_timesteps: int
    _num_timesteps_at_start: int
    _episode_num: int
    _last_obs: dict[str, np.ndarray] | None
    _pending_rows: dict[str, PendingRows] | None
    _acting: TeamActing | None  # built at the first step (not saved)
    _predict_plans: Plans | None  # the actors' plans predict() runs (not saved)
    _auto_threads: int | None  # what threads="auto" chose for this learn() (not saved)
    _episodes: RunningEpisodes
    _schedule: TrainSchedule
    n_agents: int  # properties of the façade
    n_envs: int
    logger: Logger
    _custom_logger: bool
    # Also the façade's: _use_logger(), _eval_mode(), _sync_learners().

    # ------------------------------------------------------------------ acting
    def predict_normalized(self, observation: dict[str, np.ndarray], deterministic: bool = False) -> dict[str, np.ndarray]:
        """Actions of every agent, each from its own observation only, in the normalized box [-1, 1]:
        what a :class:`~sb3_br.common.vec_env.MultiAgentVecEnv` steps with (evaluation calls this).

        :param observation: agent -> observation (``(obs_dim,)`` or a batch ``(B, obs_dim)``)
        :return: agent -> action, shaped like the observation's batch
        """
        if not isinstance(observation, dict):
            raise ValueError(f"observation must be a dict agent -> array with keys {self.agent_names}.")
        missing = [a for a in self.agent_names if a not in observation]
        unknown = sorted(set(observation) - set(self.agent_names))
        if missing or unknown:
            raise ValueError(f"observation keys must be {self.agent_names}; missing {missing}, unknown {unknown}.")
        plans = getattr(self, "_predict_plans", None)
        if plans is None:
            plans = self._predict_plans = Plans()
        actions = {}
        for name in self.agent_names:
            learner = self.agents[name]
            obs = np.asarray(observation[name], dtype=np.float32)
            expected = self.observation_spaces[name].shape
            if obs.shape[-len(expected):] != expected:
                raise ValueError(f"Observation of {name!r} has shape {obs.shape}, expected {expected} or (n, *{expected}).")
            batch = obs.reshape(-1, *expected)
            plan = plans.get(name, learner)
            if plan is not None:  # TD3's MLP actor: its layers' functions, bit for bit, nothing drawn
                act = run_plan(plan, np.ascontiguousarray(batch))
            else:  # the policy directly, in eval mode (set after every training round), as in _sample_action
                with learner.team_rng.scope(numpy=False), th.no_grad():
                    act = learner.policy._predict(th.as_tensor(batch, device=learner.device),
                                                  deterministic=deterministic).cpu().numpy()
            actions[name] = act.reshape(*obs.shape[: obs.ndim - len(expected)], *self.action_spaces[name].shape)
        return actions

    def predict(
        self,
        observation: dict[str, np.ndarray],
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[dict[str, np.ndarray], None]:
        """Actions of every agent, each from its own observation only, in the env's own bounds.

        :param observation: agent -> observation (``(obs_dim,)`` or a batch ``(B, obs_dim)``)
        :return: (agent -> action, None), mirroring SB3's ``(action, state)``
        """
        actions = {}
        for name, act in self.predict_normalized(observation, deterministic).items():
            space = self.env_action_spaces[name]
            actions[name] = (space.low + (act + 1.0) * (space.high - space.low) / 2.0).astype(space.dtype)
        return actions, None

    # ------------------------------------------------------------------ learning
    def _init_callback(self, callback: MaybeCallback, progress_bar: bool) -> BaseCallback:
        if isinstance(callback, list):
            callback = CallbackList(callback)
        if not isinstance(callback, BaseCallback):
            callback = ConvertCallback(callback)
        if progress_bar:
            callback = CallbackList([callback, ProgressBarCallback()])
        check_callbacks(callback, type(self).__name__)  # SB3's EvalCallback: one line naming TeamEvalCallback
        callback.init_callback(self)  # type: ignore[arg-type]
        return callback

    def _start_counting(self, total_timesteps: int, reset_num_timesteps: bool) -> int:
        """The first part of SB3's ``_setup_learn``, shared by the off- and on-policy teams: check the
        count and the env, start the clock, reset (or go on with) the counters; returns the total to
        train to."""
        # SB3 does nothing, silently, for 0 or a negative count.
        total_timesteps = checks.check_positive_int("total_timesteps", total_timesteps, f"{type(self).__name__}.learn")
        if self.env is None:
            raise ValueError(f"{type(self).__name__} has no env: pass env= to load() or call set_env() first.")
        self.start_time = time.time_ns()
        if reset_num_timesteps:
            self.num_timesteps = 0
            self._episode_num = 0
            self.n_success_episodes = 0
            self.ep_info_buffer = deque(maxlen=self.stats_window_size)
        else:
            total_timesteps += self.num_timesteps
        self._total_timesteps = total_timesteps
        self._num_timesteps_at_start = self.num_timesteps
        return total_timesteps

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback,
        reset_num_timesteps: bool,
        tb_log_name: str,
        progress_bar: bool,
    ) -> tuple[int, BaseCallback]:
        total_timesteps = self._start_counting(total_timesteps, reset_num_timesteps)
        if reset_num_timesteps or self._last_obs is None:
            # Seeded once per model (SB3): a later learn() goes on with the env's stream, new starts.
            seed, self._env_seed = self._env_seed, None
            self._last_obs = self.env.reset(seed=seed)
            self._episodes = RunningEpisodes(self.n_envs, self.n_agents)
            self._schedule = TrainSchedule(self.agent_names)
        if self._pending_rows is None:
            self._pending_rows = {name: PendingRows(self.n_envs) for name in self.agent_names}
        if not self._custom_logger:  # SB3's _setup_learn: a logger given to set_logger() is kept
            self._use_logger(configure_logger(self.verbose, self.tensorboard_log, tb_log_name, reset_num_timesteps))
        for learner in self.agents.values():
            learner.num_timesteps = self.num_timesteps
            learner._total_timesteps = total_timesteps
            learner.action_noise = noise_per_world(learner.action_noise, self.n_envs)
            if learner.action_noise is not None:
                learner.action_noise.reset()  # as SB3's _setup_learn
        self._eval_mode()
        self._auto_threads = compute.round_threads(self.threads) if self.threads == compute.AUTO else None
        return total_timesteps, self._init_callback(callback, progress_bar)

    def learn(
        self: _Team,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int | None = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> _Team:
        """Train every agent in lockstep for ``total_timesteps`` transitions (SB3 semantics).

        :param callback: SB3 callback(s); ``self.model`` in them is this team
        :param log_interval: dump the logs every ``log_interval`` finished episodes
        :param tb_log_name: TensorBoard run name (default: the class name)
        :param reset_num_timesteps: start counting from 0 (False: continue a previous run)
        :param progress_bar: show a progress bar (tqdm/rich)
        """
        tb_log_name = tb_log_name or type(self).__name__
        total_timesteps, callback = self._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        callback.on_training_start(locals(), globals())
        callback.on_rollout_start()
        # With threads set, everything but the gradient steps (small batches) runs on one thread.
        with compute.torch_threads(None if self.threads is None else 1):
            while self.num_timesteps < total_timesteps:
                if not self._team_step(callback, log_interval):
                    break
        self._sync_learners()  # the workers' learners, whole, in the acting copies (agents)
        callback.on_rollout_end()
        callback.on_training_end()
        return self

    def _team_step(self, callback: BaseCallback, log_interval: int | None) -> bool:
        """Act, step the worlds, store, and train the agents that are due. False stops training."""
        assert self.env is not None and self._last_obs is not None
        obs = self._last_obs
        acting = getattr(self, "_acting", None)
        batched = self.acting == "batched"
        if (acting is None or acting.n_envs != self.n_envs or acting.agent_names != self.agent_names
                or acting.batched != batched):
            acting = self._acting = TeamActing(self.agent_names, self.n_envs, batched)
        actions = acting.actions(self.agents, obs, self.env.active)
        step = self.env.step(actions)
        self.num_timesteps += self.n_envs
        for learner in self.agents.values():
            learner.num_timesteps = self.num_timesteps
        # The names SB3's collect_rollouts hands its callbacks (StopTrainingOnMaxEpisodes reads `dones`).
        new_obs, rewards, dones, infos = step.observations, step.joint_reward, step.dones, step.infos
        callback.update_locals(locals())
        # SB3's order: the callback sees the step before it is stored, so stopping stores nothing more.
        if not callback.on_step():
            return False
        if not step.active.all():
            # The centralized family reads row (k, b) of every agent's buffer as one joint transition
            # (CentralizedTeam._centralized_batch), so every buffer must hold every row.
            check_agents_may_leave(type(self).__name__, hasattr(self, "_centralized_batch"), self.agents, step)
        assert self._pending_rows is not None
        store_step(self._handles, self.layouts, self._pending_rows, obs, step)
        n_finished = self._update_episodes(step, log_interval)
        self._last_obs = step.observations
        due = self._schedule.due(self.agents, self.n_envs, n_finished, self.num_timesteps)
        if due:
            callback.on_rollout_end()
            self.train_agents(due)
            callback.on_rollout_start()
        return True

    def _update_episodes(self, step: TeamStep, log_interval: int | None) -> int:
        """Episode statistics, noise resets and log dumps for worlds that just finished."""
        done, finished = self._episodes.update(step)
        if len(done) == 0:
            return 0
        self.ep_info_buffer.extend(finished)
        self.n_success_episodes += sum(int(info["success"]) for info in finished)
        for learner in self.agents.values():
            reset_finished(learner.action_noise, done)
        before = self._episode_num
        self._episode_num += len(done)
        if log_interval and before // log_interval != self._episode_num // log_interval:
            self.dump_logs()
        return len(done)

    def train_agents(self, gradient_steps: dict[str, int] | int, agents: list[str] | None = None) -> None:
        """Run each agent's own SB3 ``train()`` from its own buffer, in its own random stream
        (with workers, the rounds of all agents run in parallel).

        :param gradient_steps: agent -> number of steps, or one number for every agent
        :param agents: restrict to these agents (default: all, or the keys of ``gradient_steps``)
        """
        if isinstance(gradient_steps, int):
            gradient_steps = {name: gradient_steps for name in (agents or list(self.agents))}
        rounds = {name: steps for name, steps in gradient_steps.items() if agents is None or name in agents}
        with self._round_scope():
            remote.run_rounds(self._handles, rounds, self.num_timesteps, max(self._total_timesteps, 1))

    def _round_scope(self) -> contextlib.AbstractContextManager[Any]:
        """What the rounds of learners in this process run in: the team's ``threads`` and ``precision``
        (workers set their own: :mod:`sb3_br.common.compute`); nothing at all by default."""
        if self.threads is None and self.precision == "float32":
            return contextlib.nullcontext()
        local = self.learners == "local"
        threads = None
        if local and self.threads is not None:  # "auto": chosen once per learn() (the load moves with our threads)
            threads = getattr(self, "_auto_threads", None) if self.threads == compute.AUTO else self.threads
            threads = threads or compute.round_threads(self.threads)
        return compute.round_scope(threads, self.precision if local else "float32", self.device)

    def dump_logs(self) -> None:
        """Write rollout and time statistics (SB3's ``_dump_logs`` for a team)."""
        elapsed = max((time.time_ns() - self.start_time) / 1e9, sys.float_info.epsilon)
        fps = int((self.num_timesteps - self._num_timesteps_at_start) / elapsed)
        log = self.logger
        log.record("time/episodes", self._episode_num, exclude="tensorboard")
        record_rollout(log, self.ep_info_buffer, self.agent_names)
        if any(e.get("success_flag", True) for e in self.ep_info_buffer):  # a world without success counts none
            log.record("rollout/n_success_episodes", self.n_success_episodes)
        log.record("time/fps", fps)
        log.record("time/time_elapsed", int(elapsed), exclude="tensorboard")
        log.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        log.dump(step=self.num_timesteps)
