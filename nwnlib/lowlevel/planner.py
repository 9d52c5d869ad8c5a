"""Path planning for the low-level simulation: OMPL 2.x RRT* in the plane (paper §III-C).

The free space is the environment's bounds shrunk by the robot radius, minus every wall box
inflated by the radius plus a clearance. RRT* (path-length objective) runs for a fixed number of
iterations, so that, for one seed and one planning order, the paths are the same in every
process; the solution is then simplified (OMPL's ``simplifyMax``) and checked densely against
the inflated walls. Paths go from the goal point of the start place to the goal point of the
destination place and are cached per (start place, end place).

OMPL seeds every random generator from one process-wide seed that can be set only before its
first use (``ou.RNG.setSeed``). :func:`plan_all` therefore plans every directed move of an
environment in a fixed order; a fresh process with the same seed reproduces the same paths.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..core.env import Environment

__all__ = ["PlanningError", "Planner", "segment_clear"]

_SEEDED: list[int] = []  # the seed given to OMPL in this process, if any


class PlanningError(RuntimeError):
    """No collision-free path was found (the message names the move)."""


@dataclass(frozen=True)
class FreeSpace:
    """Bounds and inflated wall boxes (xmin, ymin, xmax, ymax) for a disc of radius ``margin``."""

    bounds: tuple[float, float, float, float]
    walls: tuple[tuple[float, float, float, float], ...]
    margin: float

    @staticmethod
    def of(env: Environment, radius: float, clearance: float) -> FreeSpace:
        if env.geometry is None:
            raise ValueError(f"environment {env.name!r} ({env.source}) has no geometry to plan in")
        m = radius + clearance
        x0, y0, x1, y1 = env.geometry.bounds
        return FreeSpace((x0 + radius, y0 + radius, x1 - radius, y1 - radius),
                         tuple((a - m, b - m, c + m, d + m) for a, b, c, d in env.geometry.walls), m)

    def valid(self, x: float, y: float) -> bool:
        x0, y0, x1, y1 = self.bounds
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            return False
        return not any(a <= x <= c and b <= y <= d for a, b, c, d in self.walls)


def segment_clear(p: Sequence[float], q: Sequence[float], walls, radius: float,
                  step: float = 0.002) -> bool:
    """Whether a disc of ``radius`` moving straight from ``p`` to ``q`` stays off every wall box
    (dense check every ``step`` metres)."""
    p, q = np.asarray(p, float), np.asarray(q, float)
    n = max(2, int(math.ceil(np.linalg.norm(q - p) / step)) + 1)
    pts = p[None, :] + np.linspace(0.0, 1.0, n)[:, None] * (q - p)[None, :]   # (n, 2)
    boxes = np.asarray(walls, float).reshape(-1, 4)                            # (W, 4)
    nearest = np.clip(pts[:, None, :], boxes[None, :, :2], boxes[None, :, 2:])  # (n, W, 2)
    dist = np.linalg.norm(pts[:, None, :] - nearest, axis=-1)                  # (n, W)
    return bool((dist >= radius).all())


class Planner:
    """RRT* paths between the goal points of an environment's places (see module docstring).

    ``iterations`` bounds each RRT* run; ``clearance`` is added to the robot radius when the
    walls are inflated.
    """

    def __init__(self, env: Environment, radius: float, clearance: float = 0.01,
                 iterations: int = 1500, seed: int = 0):
        self.env, self.radius, self.clearance = env, radius, clearance
        self.iterations, self.seed = iterations, seed
        self.space = FreeSpace.of(env, radius, clearance)
        self.cache: dict[tuple[str, str], np.ndarray] = {}
        for p in env.places:
            x, y = env.goal(p)
            if not self.space.valid(x, y):
                raise PlanningError(f"goal point ({x}, {y}) of {p} is not in free space for a "
                                    f"robot of radius {radius} (+{clearance} clearance)")

    def path(self, a: str, b: str) -> np.ndarray:
        """Waypoints ``(K, 2)`` from the goal point of ``a`` to that of ``b`` (cached)."""
        key = (a, b)
        if key not in self.cache:
            self.cache[key] = self._plan(self.env.goal(a), self.env.goal(b), f"{a} -> {b}")
        return self.cache[key]

    def plan_all(self) -> dict[tuple[str, str], np.ndarray]:
        """Plan every directed move in the environment's order (the reproducible order)."""
        return {(a, b): self.path(a, b) for a, b, _ in self.env.directed_moves()}

    def _plan(self, start: Sequence[float], goal: Sequence[float], what: str) -> np.ndarray:
        if segment_clear(start, goal, self.env.geometry.walls, self.space.margin):
            return np.array([start, goal], dtype=float)  # straight line: nothing to plan
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou

        if not _SEEDED:
            ou.setLogLevel(ou.LogLevel.LOG_WARN)
            ou.RNG.setSeed(self.seed + 1)  # OMPL refuses seed 0
            _SEEDED.append(self.seed)
        space = ob.RealVectorStateSpace(2)
        bounds = ob.RealVectorBounds(2)
        x0, y0, x1, y1 = self.space.bounds
        bounds.setLow(0, x0)
        bounds.setHigh(0, x1)
        bounds.setLow(1, y0)
        bounds.setHigh(1, y1)
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        free = self.space
        ss.setStateValidityChecker(lambda s: free.valid(s[0], s[1]))
        si = ss.getSpaceInformation()
        si.setStateValidityCheckingResolution(0.004)  # fraction of the space's extent (~7 mm);
        # the clearance absorbs what falls between checks, and the result is checked densely
        s, g = space.allocState(), space.allocState()
        s[0], s[1] = float(start[0]), float(start[1])
        g[0], g[1] = float(goal[0]), float(goal[1])
        ss.setStartAndGoalStates(s, g, 1e-3)
        ss.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
        ss.setPlanner(og.RRTstar(si))
        count = [0]

        def done() -> bool:
            count[0] += 1
            return count[0] > self.iterations

        status = ss.solve(ob.PlannerTerminationCondition(done))
        if not ss.haveExactSolutionPath():
            raise PlanningError(f"RRT* found no exact path for {what} in {self.iterations} "
                                f"iterations ({status})")
        ss.simplifySolution(0.0)
        pts = np.array([[st[0], st[1]] for st in ss.getSolutionPath().getStates()], dtype=float)
        for u, v in zip(pts[:-1], pts[1:], strict=True):
            if not segment_clear(u, v, self.env.geometry.walls, self.radius):
                raise PlanningError(f"planned path for {what} grazes a wall between {u} and {v}")
        return pts


def path_length(points: np.ndarray) -> float:
    """Length of a polyline ``(K, 2)``."""
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
