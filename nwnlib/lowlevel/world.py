"""The VMAS world of an environment and the potential-field controller (paper §III-C, docs/design.md §8).

``MallScenario`` is a VMAS ``BaseScenario`` built from an environment's geometry: every wall is a
fixed, colliding box; each robot is a holonomic disc (VMAS's double-integrator dynamics: the
action is a force, mass 1, VMAS drag), with a per-robot maximum speed and actuator gain
(``u_multiplier``) so that anomaly profiles change the physics of one robot; each label's goal
point is drawn as a coloured disc (the label zones). It is batched over ``num_envs`` like every
VMAS scenario.

The controller is a potential field computed in torch over the whole batch: a PD attraction to
the robot's current waypoint, repulsion from the other robots (with a small tangential part that
breaks head-on symmetry) and from the walls within a radius, saturated to the action range.

Running this file opens the mall interactively (needs a display, e.g. ``xvfb-run``).
"""

from __future__ import annotations

from typing import Any

import torch
from vmas.simulator.core import Agent, Box, Landmark, Sphere, World
from vmas.simulator.scenario import BaseScenario
from vmas.simulator.utils import Color, ScenarioUtils

from ..core.env import Environment
from .params import SimulationParams

__all__ = ["Controller", "MallScenario"]

# label zones and robot paths in renderings (RGB in [0, 1])
ZONE_COLOURS = [(0.55, 0.80, 0.55), (0.95, 0.75, 0.45), (0.60, 0.75, 0.95), (0.95, 0.60, 0.65),
                (0.80, 0.65, 0.95), (0.60, 0.90, 0.90), (0.95, 0.90, 0.50), (0.75, 0.75, 0.75),
                (0.90, 0.55, 0.90), (0.55, 0.65, 0.55)]
TRAIL_COLOURS = [(0.10, 0.30, 0.90), (0.90, 0.20, 0.10), (0.10, 0.60, 0.20), (0.60, 0.20, 0.70),
                 (0.90, 0.60, 0.00), (0.00, 0.60, 0.70)]


class MallScenario(BaseScenario):
    """VMAS scenario of an environment's geometry (see the module docstring).

    ``make_world`` keywords: ``env`` (an :class:`~nwnlib.core.env.Environment` with geometry),
    ``n_agents``, ``params`` (:class:`SimulationParams`) and ``robot_params`` (one per agent,
    default ``params``); unknown keywords are errors. Positions are set by the caller through
    :meth:`place` before or after ``reset``.
    """

    def make_world(self, batch_dim: int, device: torch.device, **kwargs: Any) -> World:
        self.env: Environment = kwargs.pop("env")
        self.n_agents: int = kwargs.pop("n_agents", self.env.n_robots)
        self.params: SimulationParams = kwargs.pop("params", SimulationParams())
        robot_params = kwargs.pop("robot_params", None) or [self.params] * self.n_agents
        ScenarioUtils.check_kwargs_consumed(kwargs, warn=False)  # unknown keywords: errors
        if self.env.geometry is None:
            raise ValueError(f"environment {self.env.name!r} has no geometry for the simulator")
        if len(robot_params) != self.n_agents:
            raise ValueError(f"robot_params has {len(robot_params)} entries for {self.n_agents} agents")
        p = self.params
        world = World(batch_dim, device, dt=p.dt)
        for i, rp in enumerate(robot_params):
            world.add_agent(Agent(name=f"robot_{i}", shape=Sphere(p.robot_radius),
                                  max_speed=rp.max_speed, u_multiplier=rp.u_multiplier,
                                  color=Color.BLUE))
        self.walls = []
        for k, (x0, y0, x1, y1) in enumerate(self.env.geometry.walls):
            wall = Landmark(name=f"wall_{k}", collide=True, movable=False,
                            shape=Box(length=x1 - x0, width=y1 - y0), color=Color.BLACK)
            world.add_landmark(wall)
            self.walls.append((wall, ((x0 + x1) / 2, (y0 + y1) / 2)))
        # label zones are drawn in extra_render, not added as landmarks: entities that never
        # collide would still enter VMAS's pairwise collision loop
        self.zones = [((x, y), ZONE_COLOURS[k % len(ZONE_COLOURS)])
                      for k, (x, y) in enumerate(self.env.geometry.goals.values())]
        self.start = torch.zeros((batch_dim, self.n_agents, 2), device=device)  # (B, N, 2)
        self.trails: list[list[tuple[float, float]]] = [[] for _ in range(self.n_agents)]
        return world

    def extra_render(self, env_index: int = 0) -> list:
        """The label zones, and the robots' paths so far (``self.trails``, filled by the caller)."""
        from vmas.simulator import rendering

        geoms = []
        for (x, y), colour in self.zones:
            disc = rendering.make_circle(0.06, filled=True)
            xform = rendering.Transform()
            xform.set_translation(x, y)
            disc.add_attr(xform)
            disc.set_color(*colour, alpha=0.6)
            geoms.append(disc)
        for i, trail in enumerate(self.trails):
            if len(trail) > 1:
                line = rendering.PolyLine(trail, close=False)
                line.set_color(*TRAIL_COLOURS[i % len(TRAIL_COLOURS)])
                line.set_linewidth(2)
                geoms.append(line)
        return geoms

    def place(self, positions: torch.Tensor) -> None:
        """Put every agent at ``positions`` ``(B, N, 2)`` with zero velocity."""
        self.start = positions.to(self.world.device).clone()
        for i, agent in enumerate(self.world.agents):
            agent.set_pos(self.start[:, i], batch_index=None)
            agent.set_vel(torch.zeros_like(self.start[:, i]), batch_index=None)

    def reset_world_at(self, env_index: int | None = None) -> None:
        for wall, (x, y) in self.walls:
            wall.set_pos(torch.tensor([x, y], device=self.world.device), batch_index=env_index)
        for i, agent in enumerate(self.world.agents):
            pos = self.start[:, i] if env_index is None else self.start[env_index, i]
            agent.set_pos(pos, batch_index=env_index)

    def observation(self, agent: Agent) -> torch.Tensor:
        return torch.cat([agent.state.pos, agent.state.vel], dim=-1)  # (B, 4)

    def reward(self, agent: Agent) -> torch.Tensor:
        return torch.zeros(self.world.batch_dim, device=self.world.device)  # (B,)


class Controller:
    """The potential-field controller over a batch (see the module docstring)."""

    def __init__(self, env: Environment, params: SimulationParams, device: str = "cpu"):
        self.p = params
        boxes = torch.tensor(env.geometry.walls, dtype=torch.float32, device=device)  # (W, 4)
        self.lo, self.hi = boxes[:, :2], boxes[:, 2:]

    def clear(self, pos: torch.Tensor, target: torch.Tensor, samples: int = 12) -> torch.Tensor:
        """Whether the straight run from ``pos`` to ``target`` ``(B, N, 2)`` keeps the robot
        radius plus clearance off every wall (checked at ``samples`` points): ``(B, N)`` bool."""
        t = torch.linspace(0.0, 1.0, samples, device=pos.device)[:, None]           # (S, 1)
        pts = pos[:, :, None, :] + t * (target - pos)[:, :, None, :]                 # (B, N, S, 2)
        nearest = torch.maximum(torch.minimum(pts[..., None, :], self.hi), self.lo)  # (B, N, S, W, 2)
        dist = (pts[..., None, :] - nearest).norm(dim=-1)                          # (B, N, S, W)
        return (dist >= self.p.robot_radius + self.p.clearance).flatten(2).all(dim=-1)

    def force(self, pos: torch.Tensor, vel: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """Action forces ``(B, N, 2)`` for positions, velocities and targets ``(B, N, 2)``."""
        p = self.p
        f = p.k_att * (target - pos) - p.k_damp * vel                             # (B, N, 2)
        diff = pos[:, :, None, :] - pos[:, None, :, :]                            # (B, N, N, 2)
        d = diff.norm(dim=-1).clamp_min(1e-6)                                     # (B, N, N)
        n = pos.shape[1]
        near = (d < p.robot_range) & ~torch.eye(n, dtype=torch.bool, device=pos.device)
        mag = torch.where(near, p.k_robot * (p.robot_range - d) / p.robot_range, 0.0)
        away = diff / d[..., None]                                                # (B, N, N, 2)
        side = torch.stack([-away[..., 1], away[..., 0]], dim=-1)                 # rotated +90°
        f = f + (mag[..., None] * (away + p.k_swirl * side)).sum(dim=2)
        nearest = torch.maximum(torch.minimum(pos[:, :, None, :], self.hi), self.lo)  # (B, N, W, 2)
        dv = pos[:, :, None, :] - nearest                                         # (B, N, W, 2)
        dist = dv.norm(dim=-1).clamp_min(1e-6)                                    # (B, N, W)
        gap = dist - p.robot_radius
        wmag = torch.where(gap < p.wall_range,
                           p.k_wall * (p.wall_range - gap).clamp_max(p.wall_range) / p.wall_range, 0.0)
        f = f + (wmag[..., None] * dv / dist[..., None]).sum(dim=2)
        norm = f.norm(dim=-1, keepdim=True).clamp_min(1e-9)
        return torch.where(norm > 1.0, f / norm, f)                               # |u| <= 1


if __name__ == "__main__":  # pragma: no cover - interactive
    from vmas import render_interactively

    from ..core.env import load

    render_interactively(MallScenario(), control_two_agents=True, env=load("shopping_mall"))
