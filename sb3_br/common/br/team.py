"""The team of br-AC learners (base of :class:`BRTD3` and :class:`BRSAC`): the agents' team names
(§6.1) checked before any learner is built, and the seam that hands each learner its teammates'
best-response predictions (``br_consensus``, §6.2)."""

from __future__ import annotations

import functools
import warnings
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from sb3_br.common.br import consensus
from sb3_br.common.br.teams import check_teams
from sb3_br.common.team import TeamAlgorithm


class BRTeam(TeamAlgorithm):
    """A team of br-AC learners (base of :class:`BRTD3` and :class:`BRSAC`).

    ``br_mode`` (``"dyadic"`` or ``"nature"``), ``cost_estimate`` (``"max"`` or ``"paper_min"``),
    ``opponents`` (``"zero_sum"`` or ``"general_sum"``) and ``br_consensus`` (λ >= 0) are learner
    arguments (:class:`BRLearnerMixin`), given to the team for every agent or per agent in
    ``agent_kwargs``. Other arguments: see :class:`~sb3_br.common.team.TeamAlgorithm`.

    :param teams: agent -> team name, every agent of the env once (§6.1; ``docs/algorithms.md``,
        "Competitive and mixed teams"). ``None`` (default) or one name for all: one team, the
        paper's cooperative br-AC. Agents of other teams are opponents (``opponents``); they need
        ``br_mode="dyadic"``
    """

    learner_takes_layout: ClassVar[bool] = True

    def __init__(self, policy: str | type, env: Any, *, teams: Mapping[str, Any] | None = None, **kwargs: Any) -> None:
        if teams is not None and not isinstance(teams, Mapping):
            raise ValueError(f"teams must map every agent to a team name, got {teams!r}.")
        self.teams = None if teams is None else dict(teams)
        self._agent_teams: tuple[str, ...] | None = None
        super().__init__(policy, env, **kwargs)

    def _setup_model(self) -> None:
        # The env's agents are known now: check the mapping before any learner is built.
        self._agent_teams = check_teams(getattr(self, "teams", None), self.agent_names)
        super()._setup_model()

    def _learner_kwargs_for(self, agent: str) -> dict[str, Any]:
        kwargs = super()._learner_kwargs_for(agent)
        for key in ("teams", "agent_teams"):
            if key in kwargs:
                raise ValueError(f"{key!r} is a team-level argument; pass teams= to the team, not per agent ({agent!r}).")
        if self._agent_teams is not None:
            kwargs["agent_teams"] = self._agent_teams
        return kwargs

    def _start_learners(self) -> None:
        """The learners' handles; with ``br_consensus > 0`` each such learner gets the team's seam."""
        sharing = [name for name, learner in self.agents.items() if getattr(learner, "br_consensus", 0.0) > 0]
        if sharing and self.learners != "local":
            raise ValueError(
                f"br_consensus > 0 (agents {sharing}) needs learners='local': the shared predictions pass "
                f"through the team's process, got learners={self.learners!r}."
            )
        super()._start_learners()
        for name in sharing:
            self.agents[name].shared_predictions = functools.partial(self._shared_predictions, name)  # type: ignore[attr-defined]
        if sharing and not any(self._consensus_pairs(name) for name in sharing):
            warnings.warn(
                "br_consensus has no effect here: no agent has a teammate besides the agent it predicts "
                "(it needs teams of at least 3 agents).", stacklevel=3,
            )

    def _consensus_pairs(self, agent: str) -> list[tuple[int, tuple[int, ...]]]:
        """``(j, teammates that predict j)`` of ``agent``'s shared predictions, for each j with any."""
        learner = self.agents[agent]
        teams = learner.agent_teams or ("",) * self.n_agents  # type: ignore[attr-defined]
        i = self.agent_names.index(agent)
        pairs = [(j, consensus.consensus_peers(teams, i, j)) for j in learner.roles.others]  # type: ignore[attr-defined]
        return [(j, ks) for j, ks in pairs if ks]

    def _shared_predictions(self, agent: str, slots: np.ndarray, worlds: np.ndarray) -> consensus.SharedPredictions:
        """THE seam of ``br_consensus`` (§6.2): agent ``agent``'s teammates' best-response predictions at
        its batch rows ``(slots, worlds)``, each from the teammate's own buffer; nothing else crosses
        (:func:`sb3_br.common.br.consensus.shared_predictions`)."""
        return consensus.shared_predictions(self.agents, self.agent_names, agent, slots, worlds)

    @property
    def br_mode(self) -> str:
        """The best-response form of the team's learners (``"dyadic"`` or ``"nature"``)."""
        modes = {name: learner.br_mode for name, learner in self.agents.items()}  # type: ignore[attr-defined]
        if len(set(modes.values())) != 1:
            raise ValueError(f"The agents use different br_mode values: {modes}.")
        return next(iter(modes.values()))
