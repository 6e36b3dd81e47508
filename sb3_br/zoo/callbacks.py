"""The zoo's callbacks: rl-zoo's ``TrialEvalCallback`` for teams (Optuna pruning)."""

from __future__ import annotations

from typing import Any, Protocol

from sb3_br.common.callbacks import TeamEvalCallback


class TrialLike(Protocol):
    """What :class:`TrialEvalCallback` needs of an ``optuna.Trial`` (kept optional: optuna is an extra)."""

    def report(self, value: float, step: int) -> None: ...

    def should_prune(self) -> bool: ...


class TrialEvalCallback(TeamEvalCallback):
    """rl-zoo's ``TrialEvalCallback`` for teams: report every evaluation to Optuna, stop when pruned.

    :param trial: the Optuna trial
    Other arguments: see :class:`TeamEvalCallback`.
    """

    def __init__(self, eval_env: Any, trial: TrialLike, **kwargs: Any) -> None:
        kwargs.setdefault("verbose", 0)
        super().__init__(eval_env, **kwargs)
        self.trial = trial
        self.is_pruned = False

    def _after_evaluation(self) -> bool:
        """Report this evaluation's mean reward at its index; stop when Optuna prunes the trial."""
        self.trial.report(self.last_mean_reward, self.n_evaluations)
        if self.trial.should_prune():
            self.is_pruned = True
            return False
        return True
