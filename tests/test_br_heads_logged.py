"""The best response's heads logged apart (issue 24, item 10): for a zero-sum agent with one
teammate and one opponent the mean ``br_loss`` is 0 by construction (the opponent's term is the
teammate's negated), so ``br_teammate_loss`` and ``br_opponent_loss`` say what each side learns."""

from __future__ import annotations

import pytest
from br_helpers import fixed_batch, make_learner, train_on

from sb3_br.br_sac import BRSACLearner
from sb3_br.br_td3 import BRTD3Learner

# Agent 0's teammate is agent 2 (red), its opponent agent 1 (blue).
RED_BLUE = ("red", "blue", "red")


@pytest.mark.parametrize("fused", [True, False])
@pytest.mark.parametrize("cls", [BRTD3Learner, BRSACLearner])
def test_a_zero_sum_pair_logs_each_side_of_a_br_loss_of_zero(cls: type, fused: bool) -> None:
    learner = make_learner(cls, fused, agent_teams=RED_BLUE, opponents="zero_sum")
    losses = train_on(learner, [fixed_batch(seed) for seed in (1, 2, 3, 4)])
    teammate, opponent = losses["train/br_teammate_loss"], losses["train/br_opponent_loss"]
    assert losses["train/br_loss"] == pytest.approx(0.0, abs=1e-6)  # why the heads are logged apart
    assert abs(teammate) > 1e-4
    assert teammate == pytest.approx(-opponent, rel=1e-5)


@pytest.mark.parametrize("cls", [BRTD3Learner, BRSACLearner])
def test_one_team_logs_br_loss_alone(cls: type) -> None:
    losses = train_on(make_learner(cls), [fixed_batch(seed) for seed in (1, 2, 3)])
    assert "train/br_loss" in losses
    assert "train/br_teammate_loss" not in losses and "train/br_opponent_loss" not in losses
