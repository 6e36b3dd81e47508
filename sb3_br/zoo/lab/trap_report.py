"""The report of a coordination-trap study (``report: trap``, ``studies/trap.yml``).

On the max-of-two-quadratics game (``DifferentialGame-v0``) and its particle form
(``CoordinationTrap-v0``) the question is whether a team ends at the global peak or in the local
one. Per setting and variant the report gives:

- the seeds that end in the global basin: a seed does when its final model's greedy evaluation
  succeeds on at least half its episodes (on the one-step game every episode is the same), with a
  95% Wilson interval of that fraction;
- the final team return (mean ± standard deviation over seeds) and the median wall time;
- on the game, which part failed first at the end of each run (data, critic, head, leader:
  :mod:`sb3_br.common.game_diagnostics`), counted over seeds, and the diagnostics' means;
- every variant paired seed by seed with its independent twin (br-TD3-x with ITD3, br-SAC-x with
  ISAC) on reaching the basin, final success and final return (:mod:`sb3_br.zoo.lab.paired`);
- the figure: the game's reward as a contour map, each variant's greedy joint action over training,
  a panel per variant and a line per seed.
"""

from __future__ import annotations

import math
import pathlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sb3_br.common.game_diagnostics import KEYS, STAGES, failure_stage
from sb3_br.zoo.lab.run_summary import RunSummary

GAME_ENV = "DifferentialGame-v0"
# A seed ends in the global basin when its final greedy evaluation succeeds on at least this share of episodes.
BASIN_SHARE = 0.5


def in_basin(summary: RunSummary) -> float:
    """1.0 when the run's final greedy evaluation succeeds on at least :data:`BASIN_SHARE` of its episodes, else 0.0."""
    return 1.0 if summary.success_rate >= BASIN_SHARE else 0.0


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion ``k / n`` (95% by default); ``(nan, nan)`` for ``n = 0``."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def twin_of(algo: str) -> str | None:
    """The independent twin of a best-response algorithm (``br_td3`` -> ``itd3``, ``br_sac`` -> ``isac``:
    :data:`~sb3_br.zoo.lab.paired.TWIN_ALGOS`), else ``None``."""
    from sb3_br.zoo.lab.paired import TWIN_ALGOS

    return TWIN_ALGOS.get(algo)


def game_arrays(path: pathlib.Path | None) -> dict[str, np.ndarray]:
    """The ``game_*`` arrays of a record's ``evaluations.npz`` (empty when it has none)."""
    if path is None or not path.is_file():
        return {}
    with np.load(path) as data:
        return {key: np.asarray(data[key]) for key in KEYS if key in data.files}


def game_payoff(env_kwargs: Mapping[str, Any]) -> Any:
    """The payoff of the game built with ``env_kwargs`` (the setting's)."""
    import envs

    return envs.make(GAME_ENV, **dict(env_kwargs)).payoff


def trap_table(settings: Sequence[tuple[str, str, Any]], variants: Sequence[tuple[str, str]],
               runs: Mapping[pathlib.Path, RunSummary]) -> str:
    """Markdown: per setting, each variant's seeds in the global basin, final return, wall time and
    (on the game) the stage that failed first.

    :param settings: ``(name, env id, payoff or None)`` of each setting; the payoff where the
        diagnostics apply (the game)
    :param variants: ``(name, title)`` of each variant
    :param runs: record path -> its summary
    """
    lines = ["## Where each team ends", "",
             f"A seed ends in the global basin when its final model's greedy evaluation succeeds on at least "
             f"{BASIN_SHARE:.0%} of its episodes; the interval is the 95% Wilson interval of that fraction over "
             "seeds. Final return: the team return of the final evaluation, mean ± std over seeds. On the game, "
             "'failed first' counts, over seeds, the first part that fails at the run's last evaluation: data (the "
             "critic values the local peak at least as high as the global one, on under 1% of the buffer rows in the "
             "global basin), critic (the same on more data), head (π_br's response to the leader's global action is not the global one), leader "
             "(the actor misses the basin although the rest holds), none (the team reached it).", ""]
    for setting, env_id, payoff in settings:
        lines += [f"### {setting} ({env_id})", ""]
        header = "| variant | seeds | in the global basin | fraction [95% interval] | final return | median wall |"
        if payoff is not None:
            header += " failed first (" + ", ".join(STAGES) + ") |"
        lines += [header, "|" + "---|" * (header.count("|") - 1)]
        for name, title in variants:
            mine = [(p, s) for p, s in runs.items() if s.setting == setting and s.label == name]
            if not mine:
                continue
            k, n = int(sum(in_basin(s) for _, s in mine)), len(mine)
            low, high = wilson(k, n)
            returns = np.array([s.team_return for _, s in mine])
            walls = [s.wall_time_s for _, s in mine if s.wall_time_s is not None]
            wall = f"{np.median(walls):.0f} s" if walls else "—"
            row = (f"| {title} | {n} | {k}/{n} | {k / n:.2f} [{low:.2f}, {high:.2f}] | "
                   f"{returns.mean():.2f} ± {returns.std():.2f} | {wall} |")
            if payoff is not None:
                row += " " + stage_counts([(p, s) for p, s in mine], payoff) + " |"
            lines.append(row)
        lines.append("")
    return "\n".join(lines)


def stage_counts(runs: Sequence[tuple[pathlib.Path, RunSummary]], payoff: Any) -> str:
    """``a, b, c, d, e``: how many runs failed first at each of :data:`STAGES`, the runs without the
    stages' diagnostics counted beside (an on-policy team's records hold its greedy actions only), or
    ``—`` when no run has them."""
    counts = dict.fromkeys(STAGES, 0)
    missing = 0
    for path, summary in runs:
        arrays = game_arrays(summary.evaluations_path(path))
        if len(arrays) < len(KEYS):
            missing += 1
            continue
        counts[failure_stage(arrays, payoff)] += 1
    if missing == len(runs):
        return "— (no critic or buffer to read)"
    text = ", ".join(str(counts[s]) for s in STAGES)
    return text + (f" ({missing} without diagnostics)" if missing else "")


def diagnostics_means(setting: str, variants: Sequence[tuple[str, str]], runs: Mapping[pathlib.Path, RunSummary],
                      payoff: Any) -> str:
    """Markdown: per variant, the means over seeds and agents of the game diagnostics at the last evaluation."""
    shown = ("game_data_global", "game_q_global", "game_q_local", "game_head_global", "game_head_error",
             "game_leader_value")
    (h_local, h_global) = payoff.heights
    lines = [f"### Diagnostics on {setting} at the end of training", "",
             f"Means over seeds and agents at each run's last evaluation. The truth: r = {h_global:g} at the global "
             f"peak, {h_local:g} at the local one; the true best response to the leader's global action earns "
             f"{h_global:g}, and the true Stackelberg value's maximum is {h_global:g}. An independent learner's "
             "critic is read at its own action (a value averaged over the teammates), the head's columns are "
             "br-AC's only.", "",
             "| variant | data in the global basin | Q at the global peak | Q at the local peak | r of the head's "
             "global response | head error | r at the leader's estimated argmax |",
             "|---|---|---|---|---|---|---|"]
    for name, title in variants:
        rows = [game_arrays(s.evaluations_path(p)) for p, s in runs.items() if s.setting == setting and s.label == name]
        rows = [r for r in rows if len(r) == len(KEYS)]
        if not rows:
            continue
        cells = []
        for key in shown:
            values = np.concatenate([np.asarray(r[key], dtype=np.float64)[-1].reshape(-1) for r in rows])
            values = values[np.isfinite(values)]
            digits = 3 if key == "game_data_global" else 2
            cells.append(f"{values.mean():.{digits}f}" if len(values) else "—")
        lines.append(f"| {title} | " + " | ".join(cells) + " |")
    lines.append("")
    return "\n".join(lines)


def twin_references(variants: Sequence[tuple[str, str]], present: set[str]) -> dict[str, str]:
    """variant -> its independent twin's variant name, for the variants whose algorithm has one in the study
    (:func:`~sb3_br.zoo.lab.paired.independent_twins`, the every-report twin pairing's rule).

    :param variants: ``(name, algo)`` of every variant
    :param present: the names of the study's variants
    """
    from sb3_br.zoo.lab.paired import independent_twins

    return {name: twin for name, twin in independent_twins(variants).items() if twin in present}


def trajectory_figure(runs: Mapping[pathlib.Path, RunSummary], setting: str, variants: Sequence[tuple[str, str]],
                      payoff: Any, action_scale: float, path: pathlib.Path) -> pathlib.Path:
    """The game's reward as a contour map over the first two agents' actions, each variant's greedy
    joint action over training on top (a panel per variant, a line per seed, a dot at its end: filled
    when it ends in the global basin)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = [(name, title) for name, title in variants
             if any(s.setting == setting and s.label == name for s in runs.values())]
    cols = min(4, max(1, len(shown)))
    rows = max(1, math.ceil(len(shown) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.1 * cols, 3.1 * rows), squeeze=False, sharex=True, sharey=True)
    grid = np.linspace(-action_scale, action_scale, 201)
    x, y = np.meshgrid(grid, grid)
    points = np.stack([x, y], axis=-1)
    reward = payoff.evaluate(points, axes=(-1,))[2]
    levels = np.linspace(max(float(reward.min()), -60.0), float(payoff.heights[1]), 16)
    for ax in axes.flat:
        ax.set_visible(False)
    for ax, (name, title) in zip(axes.flat, shown):
        ax.set_visible(True)
        ax.contourf(x, y, np.maximum(reward, levels[0]), levels=levels, cmap="viridis")
        ax.contour(x, y, reward, levels=[payoff.threshold], colors="white", linewidths=1.0)
        for p, s in sorted(runs.items(), key=lambda item: item[1].seed):
            if s.setting != setting or s.label != name:
                continue
            joint = game_arrays(s.evaluations_path(p)).get("game_joint_action")
            if joint is None or joint.shape[-1] < 2:
                continue
            ax.plot(joint[:, 0], joint[:, 1], color="tab:orange", alpha=0.6, linewidth=0.9)
            ax.plot(joint[-1, 0], joint[-1, 1], "o", markersize=4, color="tab:red",
                    markerfacecolor="tab:red" if in_basin(s) else "none")
        ax.set_title(title, fontsize=9)
        ax.set_xlim(-action_scale, action_scale)
        ax.set_ylim(-action_scale, action_scale)
        ax.set_aspect("equal")
    for ax in axes[-1]:
        ax.set_xlabel("agent 0's action")
    for ax in axes[:, 0]:
        ax.set_ylabel("agent 1's action")
    fig.suptitle(f"{setting}: greedy joint action over training (white: the global basin's edge)", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
