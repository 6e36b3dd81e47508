"""The centralized-critic family (MADDPG, MASAC): critic mixin, learner mixin, team and its one data seam."""
