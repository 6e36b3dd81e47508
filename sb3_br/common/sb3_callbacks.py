"""SB3's callbacks on a team: which work as they are, and the one that cannot (``EvalCallback``).

Every SB3 callback that reads the model only through the SB3 protocol works on a team as it is:
``CheckpointCallback`` (``save_replay_buffer=True`` included: every agent's buffer in one file),
``StopTrainingOnMaxEpisodes``, ``EveryNTimesteps``, ``LogEveryNTimesteps``, ``CallbackList``,
``ProgressBarCallback``, a plain function (``ConvertCallback``), and, as children of
:class:`~sb3_br.common.callbacks.TeamEvalCallback`, ``StopTrainingOnRewardThreshold`` and
``StopTrainingOnNoModelImprovement``.

SB3's ``EvalCallback`` cannot: its constructor wraps the evaluation env in a ``DummyVecEnv`` of a
single-agent Gymnasium env (so a PettingZoo env fails there, with SB3's "not a Gymnasium
environment" message) and it evaluates with ``evaluate_policy``, one action per step.
:class:`~sb3_br.common.callbacks.TeamEvalCallback` takes its arguments and evaluates the team with
:func:`~sb3_br.common.evaluation.evaluate_team`. One built on a single-agent env and handed to a
team's ``learn()`` is refused here, in one line naming ``TeamEvalCallback``.
"""

from __future__ import annotations

from collections.abc import Iterator

from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EvalCallback, EventCallback


def _walk(callback: BaseCallback | None) -> Iterator[BaseCallback]:
    """``callback`` and every callback it calls (list items, event children, ``callback_on_new_best``)."""
    if callback is None:
        return
    yield callback
    if isinstance(callback, CallbackList):
        for child in callback.callbacks:
            yield from _walk(child)
    if isinstance(callback, EventCallback):
        yield from _walk(callback.callback)
    yield from _walk(getattr(callback, "callback_on_new_best", None))


def check_callbacks(callback: BaseCallback, team: str) -> None:
    """Refuse SB3's ``EvalCallback`` anywhere in ``callback`` (one line naming ``TeamEvalCallback``).

    :param callback: what ``learn()`` got, as one callback (lists already made ``CallbackList``)
    :param team: the team class's name, for the message
    :raises TypeError: an SB3 ``EvalCallback`` (its env is single-agent; it cannot evaluate a team)
    """
    for item in _walk(callback):
        if isinstance(item, EvalCallback):
            raise TypeError(
                f"{team}.learn: SB3's EvalCallback evaluates a single-agent env with evaluate_policy and cannot "
                "evaluate a team; use sb3_br.TeamEvalCallback(eval_env, n_eval_episodes=..., eval_freq=..., "
                "log_path=..., best_model_save_path=...), which takes the same arguments and evaluates the team."
            )
