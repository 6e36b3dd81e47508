"""The ``sb3-br`` command line (also ``python -m sb3_br.zoo``), with rl-zoo's flags.

    sb3-br train --algo br_td3 --env CooperativeCollection-v0 --seed 0 [-n N] [-params key:value ...]
    sb3-br train --algo br_td3 --env CooperativeCollection-v0 -optimize --n-trials 20 --storage study.log
    sb3-br enjoy --algo br_td3 --env CooperativeCollection-v0 -f logs [--exp-id 0] [--load-best] [--gif out.gif]
    sb3-br export --algo br_td3 --env CooperativeCollection-v0 -f logs [--exp-id 0] [--load-best] -o deploy
    sb3-br plot --algos br_td3 br_sac --env CooperativeCollection-v0 -f logs -o curves.png
    sb3-br reproduce -f reproduction [--algos ...] [--seeds 0 1 ...] [--budget 0.001] [--n-jobs 2] [--records DIR]
    sb3-br study --config studies/sensitivity.yml [-f OUT] [--records DIR] [--n-jobs 2] [--report-only | --no-report]
    sb3-br --version

A user error (unknown algorithm or env id, malformed ``key:value``, bad config key or value, a
storage that cannot be opened) prints one line on stderr and exits with status 2, before anything
is written to the log folder.
"""

from __future__ import annotations

import argparse
import functools
import shlex
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from sb3_br.zoo.utils import ZooError

PROG = "sb3-br"


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line on stderr and exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


class _DefaultsFormatter(argparse.HelpFormatter):
    """``--help`` shows each flag's default (one that means something: not None, False or empty) unless
    its help already says it."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        shown = action.default not in (None, False, "", argparse.SUPPRESS) and action.option_strings
        if shown and "default" not in text and "%(default)" not in text:
            text += " (default: %(default)s)"
        return text


def _add_kwargs_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("-params", "--hyperparams", nargs="+", metavar="KEY:VALUE",
                   help="override hyperparameters, e.g. learning_rate:0.001 train_freq:[5,'episode']")
    p.add_argument("--env-kwargs", nargs="+", metavar="KEY:VALUE", help="override env kwargs, e.g. max_cycles:50")
    p.add_argument("--eval-env-kwargs", nargs="+", metavar="KEY:VALUE",
                   help="override the evaluation env's kwargs (over --env-kwargs)")


def _add_backend_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--backend", choices=["local", "ray"], default="local",
                   help="where the runs train: local processes (--n-jobs), or one Ray task per run")
    p.add_argument("--ray-address", default=None, metavar="HOST:PORT",
                   help="with --backend ray: the head of a running Ray cluster (ray start --head --port=6379); "
                        "default: start a local Ray with --n-jobs CPUs")


def _train_parser(sub: Any) -> None:
    p = sub.add_parser("train", help="train a team (or tune it with -optimize)")
    # Required (no default): a bare `sb3-br train` would otherwise start the paper's 1,000,000-step protocol.
    p.add_argument("--algo", required=True, help="algorithm (sb3_br.algos.ALGOS: br_td3, br_sac, maddpg, masac, "
                                                 "itd3, isac, ippo, mappo, ppo_supersuit)")
    p.add_argument("--env", required=True, help="env id or config variant (an entry of zoo_configs/{algo}.yml, "
                                                "e.g. EasyCollection-v0 for a run of minutes)")
    p.add_argument("-i", "--trained-agent", default="", metavar="MODEL.zip",
                   help="continue training this saved team (its replay buffers too when saved beside it)")
    p.add_argument("--save-replay-buffer", action="store_true",
                   help="save every agent's replay buffers with each checkpoint and the final model (for -i)")
    p.add_argument("-conf", "--conf-file", default=None, help="YAML file instead of zoo_configs/{algo}.yml")
    p.add_argument("-f", "--log-folder", default="logs", help="log folder")
    p.add_argument("-tb", "--tensorboard-log", default="", help="TensorBoard log folder")
    p.add_argument("-n", "--n-timesteps", type=int, default=None,
                   help="override the number of timesteps (>= 1; default: the config's n_timesteps)")
    p.add_argument("--n-envs", type=int, default=None, help="override the number of worlds stepped together")
    p.add_argument("--seed", type=int, default=-1, help="random seed (-1: drawn at random)")
    p.add_argument("--eval-freq", type=int, default=None,
                   help="evaluate every n timesteps (<= 0: no evaluation; default: the config's episode schedule)")
    p.add_argument("--eval-every-episodes", type=int, default=None, help="evaluate after every k-th episode")
    p.add_argument("--eval-episodes", type=int, default=None, help="episodes per evaluation")
    p.add_argument("--n-eval-envs", type=int, default=1, help="worlds of the evaluation env")
    p.add_argument("--save-freq", type=int, default=-1, help="checkpoint every n timesteps (<= 0: none)")
    p.add_argument("--log-interval", type=int, default=-1, help="dump logs every n episodes (-1: default)")
    p.add_argument("--threads", "--num-threads", dest="num_threads", type=_threads, default=-1,
                   help="torch threads of this run (-1: torch's default; 'auto': the team's threads='auto', every "
                        "core for the gradient steps, one for acting; reproduce and -optimize --n-jobs > 1 use 1 per process)")
    p.add_argument("--precision", choices=("float32", "bf16"), default=None,
                   help="the team's precision: bf16 runs the gradient steps under bfloat16 autocast (CPUs with "
                        "AVX-512 BF16 / AMX, or CUDA; default: the config's, float32)")
    p.add_argument("--device", default="auto", help="torch device (cpu, cuda, auto)")
    p.add_argument("--verbose", type=int, default=1, help="0: quiet, 1: info")
    p.add_argument("-P", "--progress", action="store_true", help="show a progress bar")
    _add_kwargs_flags(p)
    t = p.add_argument_group("hyperparameter optimization (Optuna)")
    t.add_argument("-optimize", "--optimize-hyperparameters", action="store_true", help="run a hyperparameter search")
    t.add_argument("--n-trials", type=int, default=10, help="trials of this call (split over --n-jobs workers)")
    t.add_argument("--max-total-trials", type=int, default=None, help="cap on the study's trials, all workers")
    t.add_argument("--n-jobs", type=int, default=1, help="local worker processes on the storage")
    t.add_argument("--sampler", default="tpe", choices=["tpe", "random"], help="Optuna sampler of the trials")
    t.add_argument("--pruner", default="median", choices=["median", "halving", "none"],
                   help="Optuna pruner that stops trials early on their intermediate evaluations")
    t.add_argument("--n-startup-trials", type=int, default=10, help="trials before the sampler and pruner act")
    t.add_argument("--n-evaluations", type=int, default=None, help="evaluations per trial (default: one per 100k steps)")
    t.add_argument("--storage", default=None,
                   help="RDB URL (sqlite:///x.db, postgresql://...) or journal file (*.log); default {log_folder}/optuna.db")
    t.add_argument("--study-name", default=None, help="study name (default {algo}_{env})")
    t.add_argument("--optimization-log-path", default=None, help="folder for each trial's evaluations and best model")
    p.set_defaults(func=_train)


def _enjoy_parser(sub: Any) -> None:
    p = sub.add_parser("enjoy", help="replay a trained team: print episodes, optionally save a GIF")
    p.add_argument("--algo", default="br_td3", help="algorithm of the run (sb3_br.algos.ALGOS)")
    p.add_argument("--env", default="CooperativeCollection-v0", help="env id or config variant of the run")
    p.add_argument("-f", "--log-folder", default="logs", help="log folder of sb3-br train")
    p.add_argument("--exp-id", type=int, default=0, help="run number (0: latest)")
    p.add_argument("--load-best", action="store_true", help="load best_model.zip")
    p.add_argument("--load-checkpoint", type=int, default=None, help="load rl_model_{N}_steps.zip")
    p.add_argument("-n", "--n-timesteps", type=int, default=None,
                   help="steps to play at most (default: no step limit, --n-episodes decides)")
    p.add_argument("--n-episodes", type=int, default=None,
                   help="episodes to play at most (default: 3 when -n is not given either; Ctrl-C stops early "
                        "and still saves the GIF of what was played)")
    p.add_argument("--gif", default=None, metavar="PATH", help="save the played frames as a GIF")
    p.add_argument("--stochastic", action="store_true", help="sample actions instead of greedy ones")
    p.add_argument("--seed", type=int, default=0, help="seed of the env's first reset")
    p.add_argument("--device", default="auto", help="torch device to load the model on (cpu, cuda, auto)")
    p.add_argument("--env-kwargs", nargs="+", metavar="KEY:VALUE", help="override the evaluation env kwargs")
    p.set_defaults(func=_enjoy)


def _export_parser(sub: Any) -> None:
    p = sub.add_parser("export", help="write each agent's actor as {agent}.onnx with {agent}.json (one robot each)")
    p.add_argument("--algo", default="br_td3", help="algorithm of the run (sb3_br.algos.ALGOS)")
    p.add_argument("--env", default="CooperativeCollection-v0", help="env id or config variant of the run")
    p.add_argument("-f", "--log-folder", default="logs", help="log folder of sb3-br train")
    p.add_argument("--exp-id", type=int, default=0, help="run number (0: latest)")
    p.add_argument("--load-best", action="store_true", help="export best_model.zip instead of the final model")
    p.add_argument("--load-checkpoint", type=int, default=None, metavar="N", help="export rl_model_{N}_steps.zip")
    p.add_argument("-o", "--output", default="deploy", metavar="FOLDER", help="folder of the .onnx and .json files")
    p.add_argument("--opset", type=int, default=17, help="ONNX opset version")
    p.add_argument("--device", default="cpu", help="torch device to load the model on")
    p.set_defaults(func=_export)


def _plot_parser(sub: Any) -> None:
    p = sub.add_parser("plot", help="learning curves from evaluations.npz as PNG")
    p.add_argument("--algos", nargs="+", required=True, help="algorithms to plot, one curve each (mean ± std of runs)")
    p.add_argument("--env", default="CooperativeCollection-v0", help="env id or config variant of the runs")
    p.add_argument("-f", "--log-folder", default="logs", help="log folder of sb3-br train")
    p.add_argument("-o", "--output", default="curves.png", help="PNG file to write")
    p.add_argument("--metric", default="reward", choices=["reward", "success"],
                   help="mean team episode reward or success rate per evaluation")
    p.set_defaults(func=_plot)


def _reproduce_parser(sub: Any) -> None:
    p = sub.add_parser("reproduce", help="the paper's grid: Table 1 and Figure 3 (resumable)")
    p.add_argument("-f", "--folder", default="reproduction", help="output folder")
    p.add_argument("--algos", nargs="+", default=None,
                   help="columns: maddpg masac br_td3-d br_td3-n br_sac-d br_sac-n (default), itd3, isac, or any algo")
    p.add_argument("--seeds", nargs="+", type=int, default=None, help="seeds (default 0..7)")
    p.add_argument("--n-seeds", type=int, default=None, help="seeds 0..n-1 (instead of --seeds)")
    p.add_argument("--goals", nargs="+", default=None, help="goal settings: random static (default both)")
    p.add_argument("--budget", type=float, default=1.0, help="scale factor on n_timesteps, e.g. 0.001")
    p.add_argument("--n-jobs", type=int, default=1, help="runs in parallel (local processes)")
    p.add_argument("--n-envs", type=int, default=None, help="override the number of worlds per run")
    p.add_argument("--device", default="auto", help="torch device of the runs (cpu, cuda, auto)")
    p.add_argument("--records", default=None, metavar="DIR",
                   help="folder of the per-run records that make the grid resumable (default {folder}/records; "
                        "the committed grid: docs/results/table1)")
    p.add_argument("--report-only", action="store_true",
                   help="train nothing: write table1.md and figure3.png from the records alone")
    _add_backend_flags(p)
    _add_kwargs_flags(p)
    p.set_defaults(func=_reproduce)


def _study_parser(sub: Any) -> None:
    p = sub.add_parser("study", help="a grid of runs from a study file (studies/*.yml), its table and figure (resumable)")
    p.add_argument("--config", required=True, metavar="FILE", help="the study's YAML file, e.g. studies/sensitivity.yml")
    p.add_argument("-f", "--folder", default=None, help="output folder (default studies_output/{study name})")
    p.add_argument("--records", default=None, metavar="DIR",
                   help="folder of the per-run records (default {folder}/records; committed: docs/results/{name})")
    p.add_argument("--n-jobs", type=int, default=1, help="runs in parallel (local processes)")
    p.add_argument("--report-only", action="store_true", help="train nothing: write the report from the records alone")
    p.add_argument("--plan", action="store_true",
                   help="train and write nothing: print the cells recorded, reusable and left, with the time left")
    p.add_argument("--no-report", action="store_true",
                   help="record the trained cells and write no report (workers sharing one records folder; "
                        "--report-only writes it once)")
    p.add_argument("--retrain-other-fingerprint", action="store_true",
                   help="train again the chosen cells whose records were made with another numerics fingerprint "
                        "than this machine's, or with none (each old record stays until its new one replaces it)")
    p.add_argument("--seeds", nargs="+", type=int, default=None, help="seeds (default: the study's)")
    p.add_argument("--budget", type=float, default=None, help="scale factor on n_timesteps (default: the study's)")
    p.add_argument("--variants", nargs="+", default=None, metavar="NAME",
                   help="train only these variants (the report still covers every recorded cell)")
    p.add_argument("--settings", nargs="+", default=None, metavar="NAME",
                   help="train only in these settings (the report still covers every recorded cell)")
    p.add_argument("--device", default="auto", help="torch device of the runs (cpu, cuda, auto)")
    _add_backend_flags(p)
    p.set_defaults(func=_study)


def version_line() -> str:
    """``sb3-br --version``: this package's version and those of what it runs on (for bug reports)."""
    import platform

    import stable_baselines3
    import torch

    from sb3_br import __version__

    return (f"{PROG} {__version__} (stable-baselines3 {stable_baselines3.__version__}, torch {torch.__version__}, "
            f"Python {platform.python_version()})")


class _VersionAction(argparse.Action):
    """``--version``: print :func:`version_line` and exit 0 (computed only when asked for)."""

    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS, **kwargs: Any) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        print(version_line())
        parser.exit(0)


def build_parser() -> argparse.ArgumentParser:
    """The parser of every subcommand."""
    parser = _Parser(prog=PROG, description="rl-zoo style training, tuning and reproduction of br-AC teams.")
    parser.add_argument("--version", action=_VersionAction, help="print the version of sb3-br (and of SB3, torch, "
                                                                 "Python) and exit")
    sub = parser.add_subparsers(dest="command", parser_class=functools.partial(_Parser, formatter_class=_DefaultsFormatter),
                                metavar="COMMAND", help="what to do; sb3-br COMMAND --help lists its flags")
    for add in (_train_parser, _enjoy_parser, _export_parser, _plot_parser, _reproduce_parser, _study_parser):
        add(sub)
    return parser


def _threads(value: str) -> int | str:
    """``--threads``: an integer or ``auto``."""
    if value == "auto":
        return value
    try:
        return int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer or 'auto', got {value!r}") from None


def _positive(name: str, value: int | None) -> None:
    if value is not None and value < 1:
        raise ZooError(f"{name} must be at least 1, got {value}")


def _train(args: argparse.Namespace, argv: Sequence[str]) -> int:
    from sb3_br.zoo.config import load_run_config
    from sb3_br.zoo.exp_manager import ExperimentManager, TrainOptions
    from sb3_br.zoo.schema import parse_key_values

    _positive("-n/--n-timesteps", args.n_timesteps)  # 0 or -5 would silently run the config's budget
    _positive("--n-envs", args.n_envs)
    _positive("--n-eval-envs", args.n_eval_envs)
    _positive("--eval-episodes", args.eval_episodes)
    cfg = load_run_config(
        args.algo, args.env, args.conf_file,
        parse_key_values(args.hyperparams, "-params"),
        parse_key_values(args.env_kwargs, "--env-kwargs"),
        parse_key_values(args.eval_env_kwargs, "--eval-env-kwargs"),
    )  # fmt: skip
    if args.num_threads == "auto":
        cfg.hyperparams["threads"] = "auto"  # the team picks (sb3_br.common.compute)
    elif args.num_threads > 0:
        import torch as th

        th.set_num_threads(args.num_threads)
    if args.precision is not None:
        cfg.hyperparams["precision"] = args.precision
    opts = TrainOptions(
        log_folder=args.log_folder, seed=args.seed, n_timesteps=args.n_timesteps or -1, n_envs=args.n_envs,
        eval_freq=args.eval_freq, eval_every_episodes=args.eval_every_episodes, eval_episodes=args.eval_episodes,
        n_eval_envs=args.n_eval_envs, save_freq=args.save_freq, tensorboard_log=args.tensorboard_log,
        verbose=args.verbose, device=args.device, progress=args.progress, log_interval=args.log_interval,
        trained_agent=args.trained_agent, save_replay_buffer=args.save_replay_buffer,
    )  # fmt: skip
    drawn = opts.seed < 0
    opts.resolved_seed()  # --seed -1: drawn now, so that the line below can say which (args.yml records it too)
    if args.verbose >= 1 and not args.optimize_hyperparameters:
        n_envs = args.n_envs or cfg.n_envs
        print(f"{PROG} train: {args.algo} on {args.env} ({cfg.env_id}) for {args.n_timesteps or cfg.n_timesteps:,} "
              f"timesteps on {n_envs} world(s), seed {opts.seed}{' (drawn at random)' if drawn else ''}"
              + (f", continuing {args.trained_agent}" if args.trained_agent else ""))
    if args.optimize_hyperparameters:
        from sb3_br.zoo.tuning import TuneOptions, hyperparameters_optimization

        tune = TuneOptions(
            n_trials=args.n_trials, max_total_trials=args.max_total_trials, n_jobs=args.n_jobs, sampler=args.sampler,
            pruner=args.pruner, n_startup_trials=args.n_startup_trials, n_evaluations=args.n_evaluations,
            storage=args.storage, study_name=args.study_name, optimization_log_path=args.optimization_log_path,
        )  # fmt: skip
        hyperparameters_optimization(cfg, opts, tune)
        return 0
    record = {k: v for k, v in vars(args).items() if k != "func"}
    ExperimentManager(cfg, opts, args_record=record, command=f"{PROG} {shlex.join(argv)}").run()
    return 0


def _enjoy(args: argparse.Namespace, argv: Sequence[str]) -> int:
    from sb3_br.zoo.enjoy import INTERRUPTED, EnjoyOptions, enjoy
    from sb3_br.zoo.schema import parse_key_values

    result = enjoy(EnjoyOptions(
        algo=args.algo, env=args.env, log_folder=args.log_folder, exp_id=args.exp_id, load_best=args.load_best,
        load_checkpoint=args.load_checkpoint, n_timesteps=args.n_timesteps, n_episodes=args.n_episodes, gif=args.gif,
        stochastic=args.stochastic, seed=args.seed, env_kwargs=parse_key_values(args.env_kwargs, "--env-kwargs"),
        device=args.device,
    ))  # fmt: skip
    return INTERRUPTED if result.interrupted else 0


def _export(args: argparse.Namespace, argv: Sequence[str]) -> int:
    from sb3_br.zoo.export import ExportOptions, export_run

    export_run(ExportOptions(
        algo=args.algo, env=args.env, log_folder=args.log_folder, exp_id=args.exp_id, load_best=args.load_best,
        load_checkpoint=args.load_checkpoint, output=args.output, opset=args.opset, device=args.device,
    ))  # fmt: skip
    return 0


def _plot(args: argparse.Namespace, argv: Sequence[str]) -> int:
    from sb3_br.zoo.lab.plots import plot_learning_curves

    plot_learning_curves(args.algos, args.env, args.log_folder, args.output, args.metric)
    return 0


def _reproduce(args: argparse.Namespace, argv: Sequence[str]) -> int:
    from sb3_br.zoo.lab.reproduce import ReproduceOptions, reproduce
    from sb3_br.zoo.schema import parse_key_values

    if args.seeds is not None and args.n_seeds is not None:
        raise ZooError("give --seeds or --n-seeds, not both")
    _positive("--n-seeds", args.n_seeds)
    opts = ReproduceOptions(out=args.folder, budget=args.budget, n_jobs=args.n_jobs, n_envs=args.n_envs,
                            device=args.device, records=args.records, report_only=args.report_only,
                            backend=args.backend, ray_address=args.ray_address,
                            hyperparams=parse_key_values(args.hyperparams, "-params"),
                            env_kwargs=parse_key_values(args.env_kwargs, "--env-kwargs"),
                            eval_env_kwargs=parse_key_values(args.eval_env_kwargs, "--eval-env-kwargs"))
    if args.algos:
        opts.algos = list(args.algos)
    if args.seeds is not None:
        opts.seeds = list(args.seeds)
    elif args.n_seeds is not None:
        opts.seeds = list(range(args.n_seeds))
    if args.goals:
        opts.goals = list(args.goals)
    reproduce(opts)
    return 0


def _study(args: argparse.Namespace, argv: Sequence[str]) -> int:
    from sb3_br.zoo.lab.study import StudyOptions, run_study

    run_study(StudyOptions(config=args.config, out=args.folder, records=args.records, n_jobs=args.n_jobs,
                           report_only=args.report_only, seeds=args.seeds, budget=args.budget, device=args.device,
                           backend=args.backend, ray_address=args.ray_address, variants=args.variants,
                           settings=args.settings, plan=args.plan, no_report=args.no_report,
                           retrain_other_fingerprint=args.retrain_other_fingerprint))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (2 for a user error, printed on one line)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.func(args, argv))
    except ZooError as exc:
        print(f"{PROG} {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C where a command keeps nothing to save: one line, no traceback
        print(f"{PROG} {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # python -m sb3_br.zoo.cli, as python -m sb3_br.zoo (spawned workers import, never run, it)
    sys.exit(main())
