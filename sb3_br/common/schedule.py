"""When each agent of a team trains: its own ``train_freq`` and ``gradient_steps``, counted over every world."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import TrainFrequencyUnit


class TrainSchedule:
    """Every agent's own training schedule, SB3's ``train_freq``/``gradient_steps`` for B worlds.

    ``train_freq`` counts transitions (``(k, "step")``) or finished episodes (``(k, "episode")``)
    summed over all worlds, and every ``k`` of them owe one round of ``gradient_steps``, so the
    update-to-data ratio does not depend on B (SB3 refuses episodic ``train_freq`` with several
    envs). ``gradient_steps=-1`` owes as many steps as transitions collected since the agent's
    last round (SB3). Nothing is owed until ``learning_starts`` transitions were collected.

    :param agent_names: the agents, in agent order
    """

    def __init__(self, agent_names: Sequence[str]) -> None:
        self.counters = dict.fromkeys(agent_names, 0)
        self.since_last_round = dict.fromkeys(agent_names, 0)

    def due(
        self, learners: Mapping[str, OffPolicyAlgorithm], n_transitions: int, n_finished: int, num_timesteps: int
    ) -> dict[str, int]:
        """Count one joint step and return the gradient steps each agent owes now (agent -> steps > 0).

        :param n_transitions: transitions of this joint step (the number of worlds B)
        :param n_finished: episodes that finished in this joint step, over all worlds
        :param num_timesteps: the team's transitions so far, this step included
        """
        due = {}
        for name, learner in learners.items():
            freq = learner.train_freq
            self.since_last_round[name] += n_transitions
            self.counters[name] += n_transitions if freq.unit == TrainFrequencyUnit.STEP else n_finished
            rounds, self.counters[name] = divmod(self.counters[name], freq.frequency)
            if rounds == 0:
                continue
            since, self.since_last_round[name] = self.since_last_round[name], 0
            if num_timesteps <= learner.learning_starts:
                continue
            steps = learner.gradient_steps * rounds if learner.gradient_steps >= 0 else since
            if steps > 0:
                due[name] = steps
        return due
