"""rl-zoo's experiment manager for teams: build everything, then write the run folder, then learn.

Log layout (rl-zoo's)::

    {log_folder}/{algo}/{env_key}_{n}/
        {env_key}.zip              final model
        best_model.zip             best evaluation so far
        evaluations.npz            every evaluation (TeamEvalCallback)
        rl_model_{steps}_steps.zip checkpoints (--save-freq)
        command.txt                the command line
        {env_key}/config.yml       the effective hyperparameters
        {env_key}/args.yml         the parsed command-line arguments
        {env_key}/env_kwargs.yml   resolved env kwargs (training and evaluation, static goals included)

Everything that can fail on bad input (config, env, model) is built before the run folder exists,
and every file is written atomically, so an error never leaves a half-written run behind.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

from sb3_br.algos import ON_POLICY
from sb3_br.common.br.diagnostics import DIAGNOSTICS
from sb3_br.common.callbacks import TeamEvalCallback, TrainDiagnostics
from sb3_br.common.game_diagnostics import GameDiagnostics
from sb3_br.common.team import TeamAlgorithm
from sb3_br.zoo.config import RunConfig, make_envs, make_model
from sb3_br.zoo.environments import episode_limit
from sb3_br.zoo.resume import buffer_beside, load_trained_agent
from sb3_br.zoo.schema import plain
from sb3_br.zoo.utils import ZooError, create_run_folder, redact, write_text, write_yaml

# The evaluation env's seed is the run's seed plus this: never one of the training worlds' seeds
# (world b of the training batch is seeded seed + b).
EVAL_SEED_OFFSET = 10_000
# The final evaluation's seed is the run's seed plus this, on a stream of worlds of its own
# (evaluation.world_seeds): the final model meets worlds no evaluation during training saw.
FINAL_EVAL_SEED_OFFSET = 20_000
# rl-zoo's default evaluation period when the config sets no episode schedule.
DEFAULT_EVAL_FREQ = 25_000


@dataclass
class TrainOptions:
    """Command-line options of one training run (rl-zoo's flags).

    :param log_folder: root of the log layout (``-f``)
    :param seed: seed of the run (``< 0``: drawn at random and recorded in ``args.yml``)
    :param n_timesteps: overrides the config's ``n_timesteps`` when ``> 0``
    :param n_envs: overrides the config's ``n_envs``
    :param eval_freq: evaluate every this many timesteps; ``<= 0`` disables evaluation.
        ``None``: the config's ``eval_every_episodes`` schedule, else every 25,000 timesteps.
    :param eval_every_episodes: evaluate after every k-th exploration episode (overrides the config)
    :param eval_episodes: episodes per evaluation (default: the config's ``eval_episodes``, else 5)
    :param save_freq: checkpoint every this many timesteps (``<= 0``: none)
    :param save_path: fixed run folder (the reproduction grid); ``None``: ``{algo}/{env_key}_{n}``
    :param trained_agent: a saved team's ``.zip`` to continue (``-i``, :mod:`sb3_br.zoo.resume`); ``""``: a new team
    :param save_replay_buffer: also save every agent's replay buffers, with each checkpoint and with the final model
    """

    log_folder: str = "logs"
    seed: int = 0
    n_timesteps: int = -1
    n_envs: int | None = None
    eval_freq: int | None = None
    eval_every_episodes: int | None = None
    eval_episodes: int | None = None
    n_eval_envs: int = 1
    save_freq: int = -1
    tensorboard_log: str = ""
    verbose: int = 1
    device: str = "auto"
    progress: bool = False
    log_interval: int = -1
    save_path: str | None = None
    trained_agent: str = ""
    save_replay_buffer: bool = False

    def resolved_seed(self) -> int:
        """The seed, drawn once at random when negative (rl-zoo's ``--seed -1``)."""
        if self.seed < 0:
            self.seed = int(np.random.SeedSequence().generate_state(1)[0] % (2**31 - 1))
        return self.seed


@dataclass
class EvalSchedule:
    """When and how a run evaluates: timesteps between evaluations, every k episodes, episodes each,
    the worlds each evaluation spreads over (1: one world, the paper's protocol) and the episodes of
    the final model's evaluation (0: none)."""

    eval_freq: int
    eval_every_episodes: int
    n_eval_episodes: int
    eval_worlds: int = 1
    final_eval_episodes: int = 0

    @property
    def enabled(self) -> bool:
        """Whether any evaluation trigger is on."""
        return self.eval_freq > 0 or self.eval_every_episodes > 0


def eval_schedule(cfg: RunConfig, opts: TrainOptions) -> EvalSchedule:
    """Combine the config's protocol (every k-th episode) with rl-zoo's ``--eval-freq``."""
    hp = cfg.hyperparams
    episodes = int(opts.eval_episodes or hp.get("eval_episodes", 5))
    worlds, final = int(hp.get("eval_worlds", 1)), int(hp.get("final_eval_episodes", 0))
    if opts.eval_freq is not None and opts.eval_freq <= 0:
        return EvalSchedule(0, 0, episodes, worlds, 0)
    every = opts.eval_every_episodes
    if every is None:
        # An explicit --eval-freq replaces the config's episode schedule (rl-zoo semantics).
        every = 0 if opts.eval_freq is not None else int(hp.get("eval_every_episodes", 0))
    freq = opts.eval_freq if opts.eval_freq is not None else (0 if every > 0 else DEFAULT_EVAL_FREQ)
    return EvalSchedule(int(freq), int(every), episodes, worlds, final)


def whole_rollouts(n_timesteps: int, n_steps: int, n_envs: int) -> int:
    """The largest number of timesteps, at most ``n_timesteps``, that on-policy learners train in whole
    rollouts of ``n_steps`` joint steps on ``n_envs`` worlds (at least one rollout). SB3's ``learn``
    finishes the rollout it is in, which would train the on-policy rows of a table on more transitions
    than the off-policy rows beside them (up to a quarter more where a search drew a long rollout); the
    zoo stops at the budget instead."""
    rollout = max(n_steps, 1) * max(n_envs, 1)
    return max(n_timesteps // rollout, 1) * rollout


def evaluation_shortfall(n_timesteps: int, n_envs: int, schedule: EvalSchedule, episode_length: int | None) -> str | None:
    """Why a run of ``n_timesteps`` on ``n_envs`` worlds ends before its first evaluation (so that it
    writes no ``evaluations.npz``), in words; ``None`` when one falls due (or evaluation is off).

    A timestep period falls due after ``eval_freq // n_envs`` joint steps; an episode schedule after
    ``eval_every_episodes`` episodes, of which the run finishes at least ``n_timesteps // n_envs //
    episode_length`` per world (more where episodes end early, on success; unknown without a length).
    """
    if not schedule.enabled:
        return None
    steps = n_timesteps // n_envs  # joint steps of all worlds: the callback's calls
    reasons = []
    if schedule.eval_freq > 0:
        if steps >= max(schedule.eval_freq // n_envs, 1):
            return None
        reasons.append(f"fewer than --eval-freq {schedule.eval_freq} timesteps")
    if schedule.eval_every_episodes > 0:
        if episode_length is None:
            return None  # episodes of unknown length may well reach the schedule
        episodes = steps // max(episode_length, 1) * n_envs
        if episodes >= schedule.eval_every_episodes:
            return None
        reasons.append(f"{episodes} episode(s) of {episode_length} steps, fewer than eval_every_episodes="
                       f"{schedule.eval_every_episodes}, unless episodes end early")
    return (f"{n_timesteps:,} timesteps on {n_envs} world(s) give {' and '.join(reasons)}: the run ends before its "
            "first evaluation, writes no evaluations.npz and sb3-br plot will have nothing to draw (raise -n, or "
            "lower --eval-every-episodes / --eval-freq)")


@dataclass
class TrainResult:
    """What a finished run leaves: its folder, model, evaluation callback and wall time."""

    save_path: pathlib.Path
    model: TeamAlgorithm
    eval_callback: TeamEvalCallback | None
    wall_time_s: float
    diagnostics: dict[str, dict[str, float]] = dataclasses.field(default_factory=dict)

    @property
    def d_ex(self) -> int:
        """Successful exploration episodes of the run."""
        return int(self.model.n_success_episodes)

    @property
    def d_ev(self) -> int:
        """Successful evaluation episodes of the run."""
        return 0 if self.eval_callback is None else int(self.eval_callback.n_eval_successes)


class ExperimentManager:
    """Read the settings, build envs and team, lay out the run folder, train and save (rl-zoo's shape).

    :param cfg: the validated run configuration
    :param opts: the command-line options
    :param args_record: the parsed arguments, for ``args.yml``
    :param command: the command line, for ``command.txt``
    """

    def __init__(self, cfg: RunConfig, opts: TrainOptions, args_record: dict[str, Any] | None = None,
                 command: str | None = None) -> None:
        self.cfg = cfg
        self.opts = opts
        self.args_record = dict(args_record or {})
        self.command = command
        self.seed = opts.resolved_seed()
        if opts.n_timesteps > 0:
            cfg.hyperparams["n_timesteps"] = int(opts.n_timesteps)
        if opts.n_envs is not None:
            cfg.hyperparams["n_envs"] = int(opts.n_envs)
        self.schedule = eval_schedule(cfg, opts)
        self.save_path: pathlib.Path | None = None

    # ------------------------------------------------------------------ setup
    def n_eval_envs(self) -> int:
        """Worlds of the evaluation env: enough to play side by side every evaluation that can fall
        due in one step (B training worlds end at most B episodes at once, crossing at most
        ``ceil(B / k)`` multiples of ``eval_every_episodes``), or ``eval_worlds`` when each
        evaluation spreads its episodes over that many worlds. External PettingZoo envs (SuperSuit
        copies, one Python env each, that cannot be seeded one by one) evaluate one after another
        in one world; VMAS steps all its worlds in one call, so it gets them (seeded as one stream)."""
        every, n_envs = self.schedule.eval_every_episodes, int(self.cfg.n_envs)
        env_id = str(self.cfg.env_id)
        if ":" in env_id and not env_id.startswith("vmas:"):
            return self.opts.n_eval_envs
        if self.schedule.eval_worlds > 1:
            return max(self.opts.n_eval_envs, self.schedule.eval_worlds)
        if every <= 0:
            return self.opts.n_eval_envs
        return max(self.opts.n_eval_envs, -(-n_envs // every))

    def setup(self) -> tuple[TeamAlgorithm, Any]:
        """Build the envs and the team (may raise ``ZooError``), then create and fill the run folder."""
        cfg, opts = self.cfg, self.opts
        if opts.save_replay_buffer and cfg.algo in ON_POLICY:
            raise ZooError(f"--save-replay-buffer: {cfg.algo} is on-policy and keeps no replay buffer")
        train_env, eval_env, resolved_env = make_envs(cfg, self.seed, n_eval_envs=self.n_eval_envs())
        tb = os.path.join(opts.tensorboard_log, cfg.env_key) if opts.tensorboard_log else None
        if opts.trained_agent:  # rl-zoo's -i: continue a saved team (and its buffers when beside it)
            model = load_trained_agent(cfg, opts.trained_agent, train_env, self.seed, opts.device, opts.verbose, tb)
        else:
            model = make_model(cfg, train_env, seed=self.seed, verbose=opts.verbose, device=opts.device,
                               tensorboard_log=tb)
        # Only now, with every input validated, does anything touch the disk.
        if opts.save_path is not None:
            self.save_path = pathlib.Path(opts.save_path)
            self.save_path.mkdir(parents=True, exist_ok=True)
        else:
            self.save_path = create_run_folder(os.path.join(opts.log_folder, cfg.algo), cfg.env_key)
        params_path = self.save_path / cfg.env_key
        params_path.mkdir(exist_ok=True)
        write_yaml(params_path / "config.yml", plain(cfg.hyperparams))
        # No password of a --storage URL (or any other) in the run folder: it gets copied and shared.
        write_yaml(params_path / "args.yml", redact(plain({**self.args_record, "seed": self.seed})))
        write_yaml(params_path / "env_kwargs.yml", resolved_env)
        if self.command:
            write_text(self.save_path / "command.txt", redact(self.command) + "\n")
        if opts.verbose >= 1:
            print(f"Log path: {self.save_path}")
        return model, eval_env

    def callbacks(self, eval_env: Any) -> tuple[list[BaseCallback], TeamEvalCallback | None]:
        """Checkpoints and evaluation, with periods in timesteps turned into calls (one per B worlds)."""
        assert self.save_path is not None
        n_envs = self.cfg.n_envs
        callbacks: list[BaseCallback] = []
        if self.opts.save_freq > 0:
            callbacks.append(CheckpointCallback(save_freq=max(self.opts.save_freq // n_envs, 1),
                                                save_path=str(self.save_path), name_prefix="rl_model",
                                                save_replay_buffer=self.opts.save_replay_buffer,
                                                verbose=int(self.opts.verbose >= 2)))
        eval_callback = None
        if self.schedule.enabled:
            eval_callback = TeamEvalCallback(
                eval_env,
                # On the differential game: which part fails (data, critic, head, leader), at every evaluation.
                # The game's stages read a critic and a replay buffer: the off-policy learners' (PPO's teams
                # have neither, so only their greedy joint action is recorded).
                callback_after_eval=GameDiagnostics.for_env(eval_env, actions_only=self.cfg.algo in ON_POLICY),
                n_eval_episodes=self.schedule.n_eval_episodes,
                eval_freq=max(self.schedule.eval_freq // n_envs, 1) if self.schedule.eval_freq > 0 else 0,
                eval_every_episodes=self.schedule.eval_every_episodes,
                log_path=self.save_path,
                best_model_save_path=self.save_path,
                deterministic=True,
                eval_seed=self.seed + EVAL_SEED_OFFSET,
                verbose=self.opts.verbose,
                eval_worlds=self.schedule.eval_worlds,
            )
            callbacks.append(eval_callback)
        return callbacks, eval_callback

    # ------------------------------------------------------------------ run
    def run(self) -> TrainResult:
        """Setup, learn (Ctrl-C stops early and still saves, as in rl-zoo), save the final model."""
        start = time.time()
        model, eval_env = self.setup()
        assert self.save_path is not None
        callbacks, eval_callback = self.callbacks(eval_env)
        team_env = getattr(model, "env", None)  # SuperSuitPPO trains on SuperSuit's vec env: no team env
        length = episode_limit(team_env.source) if team_env is not None else None
        length = length or (self.cfg.env_kwargs.get("max_cycles") if isinstance(self.cfg.env_kwargs.get("max_cycles"), int)
                            else None)
        shortfall = evaluation_shortfall(self.cfg.n_timesteps, self.cfg.n_envs, self.schedule, length)
        if shortfall is not None:  # said now, not when sb3-br plot finds nothing
            print(f"Warning: {shortfall}", file=sys.stderr)
        diagnostics = TrainDiagnostics(DIAGNOSTICS)  # what br-AC's learners log each round, for the record
        callbacks.append(diagnostics)
        kwargs: dict[str, Any] = {"progress_bar": self.opts.progress}
        if self.opts.log_interval > -1:
            kwargs["log_interval"] = self.opts.log_interval or None
        if self.opts.trained_agent:
            kwargs["reset_num_timesteps"] = False  # n_timesteps more, counted on from the saved team's
        n_timesteps = self.cfg.n_timesteps
        if self.cfg.algo in ON_POLICY:
            n_timesteps = whole_rollouts(n_timesteps, int(self.cfg.hyperparams.get("n_steps", 2048)), self.cfg.n_envs)
            if n_timesteps != self.cfg.n_timesteps:
                print(f"{self.cfg.algo} trains {n_timesteps:,} of the {self.cfg.n_timesteps:,} timesteps: whole rollouts "
                      "only (SB3's PPO would finish one more and pass the budget)")
        try:
            model.learn(n_timesteps, callback=callbacks, **kwargs)
        except KeyboardInterrupt:
            print("Interrupted: saving the model as it is.")
        if eval_callback is not None and self.schedule.final_eval_episodes > 0:
            eval_callback.final_evaluation(self.schedule.final_eval_episodes, self.seed + FINAL_EVAL_SEED_OFFSET)
        model.save(self.save_path / self.cfg.env_key)
        if self.opts.save_replay_buffer:
            model.save_replay_buffer(buffer_beside(self.save_path / f"{self.cfg.env_key}.zip"))
        if self.opts.verbose >= 1:
            print(f"Saved {self.save_path / (self.cfg.env_key + '.zip')}")
        return TrainResult(self.save_path, model, eval_callback, time.time() - start, diagnostics.final())


def with_hyperparams(cfg: RunConfig, extra: dict[str, Any]) -> RunConfig:
    """A copy of ``cfg`` with ``extra`` over its hyperparameters (for tuning trials)."""
    return dataclasses.replace(cfg, hyperparams=plain({**cfg.hyperparams, **extra}))
