"""The br-AC family (br-TD3, br-SAC): policy mixin and best-response networks, learner mixin and team, joint buffer."""
