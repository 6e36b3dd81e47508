"""A small VMAS scenario for the adapter's tests: two agents that differ in what they observe and how hard they push.

- ``agent_0``: force bound (u_range) 0.5, observes its position and velocity (4 numbers);
- ``agent_1``: force bound 2.0, observes its position, velocity and ``agent_0``'s relative position (6);
- a world terminates when ``agent_0`` is right of ``x = goal_x``; ``info`` reports that as ``success``
  and the distance of ``agent_0`` to the line as ``gap``; every agent's reward is ``-gap``.

Agents start uniformly in [-0.1, 0.1]^2, drawn per world from VMAS's stream (``env_index``).
"""

from __future__ import annotations

import torch
from vmas.simulator.core import Agent, World
from vmas.simulator.scenario import BaseScenario
from vmas.simulator.utils import ScenarioUtils


class TwoPushers(BaseScenario):
    """See the module docstring."""

    def make_world(self, batch_dim: int, device: torch.device, **kwargs) -> World:
        self.goal_x = kwargs.pop("goal_x", 0.3)
        ScenarioUtils.check_kwargs_consumed(kwargs)
        world = World(batch_dim, device, dt=0.1, drag=0.0)
        world.add_agent(Agent(name="agent_0", collide=False, u_range=0.5))
        world.add_agent(Agent(name="agent_1", collide=False, u_range=2.0))
        return world

    def reset_world_at(self, env_index: int | None = None) -> None:
        rows = 1 if env_index is not None else self.world.batch_dim
        for agent in self.world.agents:
            pos = torch.empty((rows, 2), device=self.world.device).uniform_(-0.1, 0.1)
            agent.set_pos(pos, batch_index=env_index)
            agent.set_vel(torch.zeros((rows, 2), device=self.world.device), batch_index=env_index)

    def observation(self, agent: Agent) -> torch.Tensor:
        own = [agent.state.pos, agent.state.vel]
        if agent.name == "agent_1":
            own.append(self.world.agents[0].state.pos - agent.state.pos)
        return torch.cat(own, dim=-1)

    def gap(self) -> torch.Tensor:
        return (self.goal_x - self.world.agents[0].state.pos[:, 0]).clamp(min=0.0)

    def reward(self, agent: Agent) -> torch.Tensor:
        return -self.gap()

    def done(self) -> torch.Tensor:
        return self.world.agents[0].state.pos[:, 0] > self.goal_x

    def info(self, agent: Agent) -> dict[str, torch.Tensor]:
        return {"success": self.done(), "gap": self.gap()}
