"""Write MAPPO's -optimize searches into the on-policy zoo entries, or check that they hold them.

    .venv/bin/python tools/ppo_search_entries.py          # rewrite the benchmark entries of ippo.yml,
                                                           # mappo.yml and ppo_supersuit.yml
    .venv/bin/python tools/ppo_search_entries.py --check  # exit 1 and name the entries that differ
    .venv/bin/python tools/ppo_search_entries.py --table  # the searches as a Markdown table

Each benchmark setting has one committed search journal, ``docs/results/tuning/mappo_{name}.log``
(``sb3-br train --algo mappo --env {ENV} -optimize --n-trials 12 --n-startup-trials 5
--n-evaluations 4 --seed 0``; docs/modules/mappo.md, "Settings chosen by a search"). The entry of
that setting, in each of the three files, takes the search's best trial (the highest last-evaluation
team reward of its one seed), so that IPPO, MAPPO and SB3's PPO on SuperSuit copies train with the
same learner settings and none of them is tuned more than the others. The trial's parameters are
turned into the entry's keys by :func:`sb3_br.zoo.hyperparams_opt.sample_ppo_params` itself (a
fixed trial replays them), so the entries hold exactly what the trial trained with. A setting whose
journal is missing, or has a trial still running, is left as it is and named.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
TUNING = ROOT / "docs" / "results" / "tuning"
FILES = [ROOT / "zoo_configs" / f"{algo}.yml" for algo in ("ippo", "mappo", "ppo_supersuit")]
SETTINGS = ["EasyCollection-v0", "Collection3-v0", "SimpleSpread-v3", "VmasNavigation-v0", "VmasBalance-v0",
            "VmasGiveWay-v0"]
# The learner keys a search sets, in the order the entries list them.
KEYS = ["n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "learning_rate", "clip_range", "ent_coef",
        "vf_coef", "max_grad_norm", "policy_kwargs"]
MARK = "  # MAPPO's -optimize search"


def journal_name(env_key: str) -> str:
    """``VmasGiveWay-v0`` -> ``vmasgiveway``: the journal's and the Optuna study's name after ``mappo_``."""
    return re.sub(r"-v\d+$", "", env_key).lower()


def best_trial(env_key: str) -> tuple[int, float, dict[str, Any]] | None:
    """``(number, value, entry keys)`` of the search's best trial, or ``None`` without a journal or while a
    trial of it is still running."""
    import optuna

    from sb3_br.zoo.config import load_run_config
    from sb3_br.zoo.hyperparams_opt import sample_ppo_params
    from sb3_br.zoo.tuning import open_storage

    path = TUNING / f"mappo_{journal_name(env_key)}.log"
    if not path.is_file():
        return None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.load_study(study_name=f"mappo_{journal_name(env_key)}", storage=open_storage(str(path)))
    if any(t.state == optuna.trial.TrialState.RUNNING for t in study.trials):
        return None  # the search is still running (or was stopped mid-trial): nothing final to copy yet
    trial = study.best_trial
    entry = load_run_config("mappo", env_key).hyperparams
    params = sample_ppo_params(optuna.trial.FixedTrial(trial.params), entry)
    return trial.number, float(trial.value), {k: params[k] for k in KEYS}


def search_row(env_key: str) -> str | None:
    """A Markdown row: the setting, its trials (complete / pruned), their wall time, the best trial."""
    import optuna

    from sb3_br.zoo.tuning import open_storage

    path = TUNING / f"mappo_{journal_name(env_key)}.log"
    if not path.is_file():
        return None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.load_study(study_name=f"mappo_{journal_name(env_key)}", storage=open_storage(str(path)))
    trials = study.trials
    states = [t.state.name for t in trials]
    done = [t for t in trials if t.datetime_start and t.datetime_complete]
    minutes = sum((t.datetime_complete - t.datetime_start).total_seconds() for t in done) / 60
    best = study.best_trial
    p = best.params
    return (f"| {env_key} | {len(trials)} ({states.count('COMPLETE')} complete, {states.count('PRUNED')} pruned) "
            f"| {minutes:.0f} min | {best.number} | {best.value:.3g} | {p['n_steps']} / {min(p['batch_size'], p['n_steps'])} / "
            f"{p['n_epochs']} | {p['learning_rate']:.2g} | {p['gamma']} | {p['net_arch']}, {p['activation_fn']} |")


def _format(value: Any) -> str:
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, float):
        return repr(value)  # the trial's own float, to the last digit
    return str(value)


def entry_block(env_key: str, number: int, value: float, keys: dict[str, Any]) -> list[str]:
    """The entry's learner lines: a comment naming the trial, then every searched key."""
    return [f"{MARK}, trial {number} (team reward {value:.3g}), docs/results/tuning/mappo_{journal_name(env_key)}.log",
            *(f"  {k}: {_format(keys[k])}" for k in KEYS)]


def rewrite(text: str, env_key: str, block: list[str]) -> str:
    """``text`` (one zoo file) with ``env_key``'s learner lines replaced by ``block``: the old search
    block or the hand-chosen keys (``n_steps`` .. ``policy_kwargs``) go, the block comes after the
    entry's last other line."""
    lines = text.split("\n")
    start = next(i for i, line in enumerate(lines) if line.split(":")[0] == env_key)
    # The entry ends at the next line that is not indented: another entry or a comment of the file's own.
    end = next((i for i in range(start + 1, len(lines)) if lines[i] and not lines[i].startswith(" ")), len(lines))
    while end > start + 1 and not lines[end - 1].strip():
        end -= 1
    body = [line for line in lines[start + 1:end]
            if not line.startswith(MARK) and line.split(":")[0].strip() not in KEYS]
    return "\n".join(lines[:start + 1] + body + block + lines[end:])


def main(argv: list[str] | None = None) -> int:
    """Rewrite (or ``--check``) the benchmark entries of the three on-policy files."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 if an entry differs")
    parser.add_argument("--table", action="store_true", help="change nothing; print the searches as a table")
    args = parser.parse_args(argv)
    if args.table:
        print("| setting | trials | trials' wall | best trial | team reward | n_steps / batch / epochs "
              "| learning rate | gamma | network |")
        print("|---|---|---|---|---|---|---|---|---|")
        for env_key in SETTINGS:
            print(search_row(env_key) or f"| {env_key} | not searched yet | | | | | | | |")
        return 0
    stale, missing = [], []
    texts = {f: f.read_text() for f in FILES}
    for env_key in SETTINGS:
        found = best_trial(env_key)
        if found is None:
            missing.append(env_key)
            continue
        block = entry_block(env_key, *found)
        for f in FILES:
            new = rewrite(texts[f], env_key, block)
            if new != texts[f]:
                stale.append(f"{f.name} [{env_key}]")
                texts[f] = new
    if missing:
        print("no finished search journal yet for: " + ", ".join(missing))
    if args.check:
        if stale:
            print("entries that differ from their search's best trial: " + ", ".join(stale))
            return 1
        return 0
    for f, text in texts.items():
        f.write_text(text)
    print(f"rewrote {len(stale)} entr{'y' if len(stale) == 1 else 'ies'}" + (": " + ", ".join(stale) if stale else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
