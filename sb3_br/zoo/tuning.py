"""Hyperparameter search with Optuna, wired as rl-zoo wires it (``sb3-br train ... -optimize``).

- Storage: a local SQLite file ``{log_folder}/optuna.db`` by default (no server), a journal file
  (a path ending in ``.log``: ``JournalStorage`` over a locked ``JournalFileBackend``, safe for
  several processes and for NFS), or any SQLAlchemy RDB URL (``sqlite:///x.db``,
  ``postgresql://user:password@host/db``: psycopg 3, the ``postgres`` extra, see :func:`rdb_url`).
  Workers started separately on one storage and study name share the study. Messages and the
  report name the storage with its password replaced by ``***`` (:func:`sb3_br.zoo.utils.redact`).
- ``--n-jobs J`` starts J local worker *processes* on the storage, not Optuna threads as rl-zoo
  does: each agent's learner swaps its own random state into the process-global generators
  (``sb3_br.common.rng``), which two threads would interleave. The workers end with the command,
  on ``SIGTERM`` or ``kill -9`` (:func:`sb3_br.zoo.workers.worker_pool`).
- Each trial trains with sampled hyperparameters (``hyperparams_opt``) and reports the mean
  evaluation reward ``--n-evaluations`` times to the pruner (:class:`TrialEvalCallback`).
- Results: ``{log_folder}/{algo}/report_{env}_{n}-trials-{steps}-{sampler}-{pruner}_{time}.csv``
  (every trial) and ``..._best.yml`` (the best trial as a config entry, usable with ``-conf``).
"""

from __future__ import annotations

import csv
import importlib.util
import io
import os
import pathlib
import time
import warnings
from dataclasses import dataclass
from typing import Any

from sb3_br.zoo.callbacks import TrialEvalCallback
from sb3_br.zoo.config import RunConfig, make_envs, make_model
from sb3_br.zoo.environments import make_env
from sb3_br.zoo.exp_manager import EVAL_SEED_OFFSET, TrainOptions, eval_schedule, with_hyperparams
from sb3_br.zoo.hyperparams_opt import HYPERPARAMS_SAMPLER
from sb3_br.zoo.schema import plain, validate_hyperparams
from sb3_br.zoo.utils import ZooError, first_line, redact, write_text
from sb3_br.zoo.workers import worker_pool


@dataclass
class TuneOptions:
    """``-optimize`` flags (rl-zoo's names)."""

    n_trials: int = 10
    max_total_trials: int | None = None
    n_jobs: int = 1
    sampler: str = "tpe"
    pruner: str = "median"
    n_startup_trials: int = 10
    n_evaluations: int | None = None
    storage: str | None = None
    study_name: str | None = None
    optimization_log_path: str | None = None


def _import_optuna() -> Any:
    try:
        import optuna
    except ImportError:
        raise ZooError("-optimize needs optuna: pip install 'sb3-br[tune]'") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    return optuna


def storage_url(tune: TuneOptions, log_folder: str) -> str:
    """The storage to use: ``--storage``, else the SQLite file ``{log_folder}/optuna.db``."""
    if tune.storage:
        return tune.storage
    return f"sqlite:///{pathlib.Path(log_folder).resolve() / 'optuna.db'}"


def open_storage(url: str) -> Any:
    """Open ``url`` as an Optuna storage; a one-line ``ZooError`` when it cannot be opened."""
    optuna = _import_optuna()
    if url.endswith(".log") and "://" not in url:
        from optuna.storages.journal import JournalFileBackend, JournalFileOpenLock

        parent = pathlib.Path(url).resolve().parent
        if not parent.is_dir() or not os.access(parent, os.W_OK):
            raise ZooError(f"cannot open storage {redact(url)!r}: folder {parent} does not exist or is not writable")
        try:
            # An open-based lock (O_EXCL) rather than a symlink: it works on every local file system.
            return optuna.storages.JournalStorage(JournalFileBackend(url, lock_obj=JournalFileOpenLock(url)))
        except OSError as exc:
            raise ZooError(f"cannot open storage {redact(url)!r}: {redact(first_line(exc))}") from None
    if "://" not in url:
        raise ZooError(f"cannot open storage {redact(url)!r}: expected an RDB URL (sqlite:///path.db, "
                       "postgresql://...) or a journal file ending in .log")
    return _open_rdb(optuna, url)


def rdb_url(url: str) -> str:
    """The SQLAlchemy URL for ``url``: a plain ``postgresql://`` names psycopg 3 when psycopg2 is missing.

    SQLAlchemy 2.0 reads ``postgresql://`` as psycopg2 (2.1 as psycopg 3); the ``postgres`` extra
    installs psycopg 3 only, so the URL is pointed at the driver that is there
    (``postgresql+psycopg://``) rather than pulling in a second driver. An explicit
    ``postgresql+driver://`` is kept as given.

    :param url: the ``--storage`` URL
    :return: the URL to hand to SQLAlchemy
    """
    if url.startswith("postgresql://") and importlib.util.find_spec("psycopg2") is None:
        if importlib.util.find_spec("psycopg") is None:
            raise ZooError(f"cannot open storage {redact(url)!r}: no PostgreSQL driver; "
                           "pip install 'sb3-br[postgres]' (psycopg 3)")
        return "postgresql+psycopg://" + url[len("postgresql://"):]
    return url


def _open_rdb(optuna: Any, url: str) -> Any:
    shown = redact(url)  # every message below names the storage without its password
    engine_kwargs: dict[str, Any] = {}
    sqlite = url.startswith("sqlite:///")
    if sqlite:
        path = url[len("sqlite:///"):]
        if path and path != ":memory:" and not pathlib.Path(path).resolve().parent.is_dir():
            raise ZooError(f"cannot open storage {shown!r}: folder {pathlib.Path(path).resolve().parent} does not exist")
        # Wait for a writer instead of failing with "database is locked" when workers share the file.
        engine_kwargs = {"connect_args": {"timeout": 60}}
    elif url.startswith("postgresql") and "connect_timeout" not in url:
        # A host that drops packets would otherwise hang the command for minutes before the error.
        engine_kwargs = {"connect_args": {"connect_timeout": 10}}
    from sqlalchemy.exc import DBAPIError, IntegrityError, OperationalError, ProgrammingError

    sa_url = rdb_url(url)
    for attempt in range(6):
        try:
            return optuna.storages.RDBStorage(sa_url, engine_kwargs=engine_kwargs)
        except OperationalError as exc:
            if not sqlite:  # the server is not there, or it refused the login: no use retrying
                raise ZooError(f"cannot reach the database of storage {shown!r}: {redact(_driver_error(exc))}") from None
            if attempt == 5:
                raise ZooError(f"cannot open storage {shown!r}: {redact(_driver_error(exc))}") from None
            time.sleep(0.1 * (attempt + 1))  # two workers creating one fresh SQLite file race on its schema
        except (IntegrityError, ProgrammingError) as exc:
            # Two workers creating the schema of one fresh database race on its tables: the loser retries.
            if attempt == 5:
                raise ZooError(f"cannot open storage {shown!r}: {redact(_driver_error(exc))}") from None
            time.sleep(0.1 * (attempt + 1))
        except Exception as exc:  # a bad URL, an unknown dialect, a driver that is not installed
            message = _driver_error(exc) if isinstance(exc, DBAPIError) else first_line(exc)
            raise ZooError(f"cannot open storage {shown!r}: {redact(message)}") from None
    raise AssertionError("unreachable")


def _driver_error(exc: Any) -> str:
    """The first line of the driver's own message (without SQLAlchemy's ``(psycopg.OperationalError)`` prefix)."""
    return first_line(getattr(exc, "orig", None) or exc)


def _sampler(optuna: Any, name: str, seed: int, n_startup_trials: int) -> Any:
    if name == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    return optuna.samplers.TPESampler(n_startup_trials=n_startup_trials, seed=seed, multivariate=True)


def _pruner(optuna: Any, name: str, n_startup_trials: int, n_evaluations: int) -> Any:
    if name == "median":
        return optuna.pruners.MedianPruner(n_startup_trials=n_startup_trials, n_warmup_steps=n_evaluations // 3)
    if name == "halving":
        return optuna.pruners.SuccessiveHalvingPruner(min_resource=1, reduction_factor=4, min_early_stopping_rate=0)
    return optuna.pruners.NopPruner()


def _n_evaluations(cfg: RunConfig, tune: TuneOptions) -> int:
    # rl-zoo: one intermediate evaluation per 100k timesteps unless told otherwise.
    return max(1, tune.n_evaluations or cfg.n_timesteps // 100_000)


class Objective:
    """One trial: sample, validate, train with pruning evaluations, return the last mean reward."""

    def __init__(self, cfg: RunConfig, opts: TrainOptions, tune: TuneOptions) -> None:
        self.cfg, self.opts, self.tune = cfg, opts, tune
        self.n_evaluations = _n_evaluations(cfg, tune)
        # The entry's team size (one world built once): br_consensus is only sampled where it can act.
        try:
            self.n_agents = len(make_env(cfg.env_id, **cfg.env_kwargs).possible_agents)
        except (TypeError, ValueError) as exc:
            raise ZooError(f"{cfg.blame(str(exc), ('--env-kwargs',))}: cannot build {cfg.env_id}: {exc}") from None

    def __call__(self, trial: Any) -> float:
        """Train one configuration; pruned trials raise ``optuna.TrialPruned``."""
        optuna = _import_optuna()
        # The entry and its team size decide whether br_consensus is sampled.
        sampled = HYPERPARAMS_SAMPLER[self.cfg.algo](trial, self.cfg.hyperparams, n_agents=self.n_agents)
        validate_hyperparams(sampled, self.cfg.algo_class, "sampler")
        trial.set_user_attr("hyperparams", plain(sampled))
        cfg = with_hyperparams(self.cfg, sampled)
        seed = self.opts.seed + trial.number
        train_env, eval_env, _ = make_envs(cfg, seed)
        model = make_model(cfg, train_env, seed=seed, verbose=0 if self.opts.verbose < 2 else self.opts.verbose,
                           device=self.opts.device)
        eval_freq = max(cfg.n_timesteps // self.n_evaluations // cfg.n_envs, 1)
        path = None
        if self.tune.optimization_log_path:
            path = os.path.join(self.tune.optimization_log_path, f"trial_{trial.number}")
        callback = TrialEvalCallback(
            eval_env, trial, n_eval_episodes=eval_schedule(cfg, self.opts).n_eval_episodes, eval_freq=eval_freq,
            log_path=path, best_model_save_path=path, eval_seed=seed + EVAL_SEED_OFFSET,
        )
        try:
            model.learn(cfg.n_timesteps, callback=callback)
        except (AssertionError, ValueError) as exc:
            # As rl-zoo: sampled settings that break training (NaN, ...) are pruned, not fatal.
            print(f"Trial {trial.number} pruned: {first_line(exc)}; sampled {sampled}")
            raise optuna.TrialPruned() from None
        if callback.is_pruned:
            raise optuna.TrialPruned()
        if callback.n_evaluations == 0:  # too short a run for its period: evaluate once at the end
            callback.evaluate()
        return float(callback.last_mean_reward)


def _share(n: int, k: int, i: int) -> int:
    """Trials of worker ``i`` when ``n`` are split over ``k`` workers."""
    return n // k + int(i < n % k)


def run_worker(cfg: RunConfig, opts: TrainOptions, tune: TuneOptions, url: str, study_name: str,
               worker: int = 0, n_trials: int | None = None) -> None:
    """One worker process: load (or create) the study on the shared storage and run its trials."""
    import torch as th

    if tune.n_jobs > 1:
        th.set_num_threads(1)  # the workers already fill the cores
    objective = Objective(cfg, opts, tune)
    study = create_study(cfg, opts, tune, url, study_name, worker, objective.n_evaluations)
    callbacks = []
    if tune.max_total_trials is not None:
        from optuna.study import MaxTrialsCallback
        from optuna.trial import TrialState

        states = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.RUNNING)
        callbacks.append(MaxTrialsCallback(tune.max_total_trials, states=states))
        if len(study.get_trials(deepcopy=False, states=states)) >= tune.max_total_trials:
            return
    trials = tune.n_trials if n_trials is None else n_trials
    if trials > 0:
        study.optimize(objective, n_trials=trials, callbacks=callbacks, catch=(),
                       show_progress_bar=opts.progress and tune.n_jobs == 1, gc_after_trial=True)


def create_study(cfg: RunConfig, opts: TrainOptions, tune: TuneOptions, url: str, study_name: str,
                 worker: int, n_evaluations: int) -> Any:
    """Create or load the study (each worker seeds its sampler apart, or all would sample alike)."""
    optuna = _import_optuna()
    storage = open_storage(url)
    for attempt in range(5):
        try:
            return optuna.create_study(
                storage=storage, study_name=study_name, load_if_exists=True, direction="maximize",
                sampler=_sampler(optuna, tune.sampler, opts.seed + worker, tune.n_startup_trials),
                pruner=_pruner(optuna, tune.pruner, tune.n_startup_trials, n_evaluations),
            )
        except Exception as exc:  # a concurrent worker created it in between: load it next time
            if attempt == 4:
                raise ZooError(f"cannot create study {study_name!r} in {redact(url)!r}: "
                               f"{redact(first_line(exc))}") from None
            time.sleep(0.1 * (attempt + 1))
    raise AssertionError("unreachable")


def hyperparameters_optimization(cfg: RunConfig, opts: TrainOptions, tune: TuneOptions) -> pathlib.Path:
    """Run the search (``--n-jobs`` worker processes) and write the report; returns the CSV path."""
    if cfg.algo not in HYPERPARAMS_SAMPLER:
        raise ZooError(f"no hyperparameter sampler for {cfg.algo!r}; known: {', '.join(sorted(HYPERPARAMS_SAMPLER))}")
    if opts.n_timesteps > 0:
        cfg.hyperparams["n_timesteps"] = int(opts.n_timesteps)
    if opts.n_envs is not None:
        cfg.hyperparams["n_envs"] = int(opts.n_envs)
    opts.resolved_seed()
    if tune.n_jobs < 1 or tune.n_trials < 0:
        raise ZooError("--n-jobs must be at least 1 and --n-trials at least 0")
    make_envs(cfg, opts.seed)  # fail on a bad env before the storage is touched
    if tune.storage is None:
        os.makedirs(opts.log_folder, exist_ok=True)
    url = storage_url(tune, opts.log_folder)
    study_name = tune.study_name or f"{cfg.algo}_{cfg.env_key}"
    create_study(cfg, opts, tune, url, study_name, 0, _n_evaluations(cfg, tune))  # opens and validates
    if opts.verbose >= 1:
        print(f"Optimizing {cfg.algo} on {cfg.env_key}: study {study_name!r} in {redact(url)}, "
              f"sampler {tune.sampler}, pruner {tune.pruner}, {tune.n_trials} trials on {tune.n_jobs} worker(s)")
    try:
        if tune.n_jobs == 1:
            run_worker(cfg, opts, tune, url, study_name)
        else:
            # Spawned workers that end with this process (SIGTERM or kill -9): nothing sleeps on after it.
            with worker_pool(tune.n_jobs) as pool:
                futures = [pool.submit(run_worker, cfg, opts, tune, url, study_name, i,
                                       _share(tune.n_trials, tune.n_jobs, i)) for i in range(tune.n_jobs)]
                for future in futures:
                    future.result()
    except KeyboardInterrupt:
        print("Interrupted: writing the report of the trials so far.")
    return write_report(cfg, opts, tune, url, study_name)


def write_report(cfg: RunConfig, opts: TrainOptions, tune: TuneOptions, url: str, study_name: str) -> pathlib.Path:
    """Write the trials CSV and the best trial's config entry into ``{log_folder}/{algo}/``."""
    optuna = _import_optuna()
    study = optuna.load_study(study_name=study_name, storage=open_storage(url))
    trials = study.get_trials(deepcopy=False)
    name = (f"report_{cfg.env_key}_{tune.n_trials}-trials-{cfg.n_timesteps}-{tune.sampler}-{tune.pruner}"
            f"_{int(time.time())}")
    folder = pathlib.Path(opts.log_folder, cfg.algo)
    folder.mkdir(parents=True, exist_ok=True)
    param_names = sorted({k for t in trials for k in t.params})
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(["number", "state", "value", "datetime_start", "datetime_complete", "duration_s",
                     "n_reports", *(f"params_{k}" for k in param_names)])
    for t in trials:
        duration = t.duration.total_seconds() if t.duration is not None else ""
        writer.writerow([t.number, t.state.name, "" if t.value is None else t.value, t.datetime_start or "",
                         t.datetime_complete or "", duration, len(t.intermediate_values),
                         *(t.params.get(k, "") for k in param_names)])
    csv_path = write_text(folder / f"{name}.csv", buf.getvalue())
    counts = {s: sum(t.state.name == s for t in trials) for s in ("COMPLETE", "PRUNED", "FAIL", "RUNNING")}
    print(f"Number of trials in study {study_name!r}: {len(trials)} ({counts})")
    completed = [t for t in trials if t.state.name == "COMPLETE" and t.value is not None]
    if completed:
        best = max(completed, key=lambda t: t.value)
        entry = {k: v for k, v in cfg.hyperparams.items()}
        entry.update(best.user_attrs.get("hyperparams", {}))
        import yaml

        header = (f"# Best trial {best.number} of study {study_name!r} ({redact(url)}): mean evaluation reward "
                  f"{best.value:.4g}\n# Params: {best.params}\n")
        write_text(folder / f"{name}_best.yml", header + yaml.safe_dump({cfg.env_key: plain(entry)}, sort_keys=True))
        print(f"Best trial {best.number}: value {best.value:.4g}, params {best.params}")
    else:
        print("No trial completed: no best hyperparameters to write.")
    print(f"Writing report to {folder / name}.csv")
    return csv_path
