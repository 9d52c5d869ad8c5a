"""Parameters of the low-level simulator (``params.yaml`` section ``lowlevel``; no torch here).

The anomaly profiles scale one robot's physical parameters (paper §III-C, docs/design.md §8).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

__all__ = ["PROFILES", "SimulationParams", "profile"]


@dataclass(frozen=True)
class SimulationParams:
    """Physics, controller and measurement parameters (``params.yaml`` section ``lowlevel``).

    Speeds are in m/s, distances in metres, times in simulated seconds. ``max_speed`` puts the
    mall's moves (0.3–0.9 m) in the range of the authors' hand-set durations (4–9 s).
    """

    robot_radius: float = 0.035
    max_speed: float = 0.1          # VMAS default is unbounded; this is the robots' top speed
    u_multiplier: float = 1.0       # actuator gain (VMAS default 1)
    dt: float = 0.1                 # VMAS default time step
    k_att: float = 3.0              # attraction to the waypoint (force per metre)
    k_damp: float = 2.0             # velocity damping of the attraction (force per m/s)
    k_robot: float = 1.5            # robot-robot repulsion at contact
    k_swirl: float = 0.6            # tangential share of the robot-robot repulsion
    robot_range: float = 0.12       # centre distance below which robots repel
    k_wall: float = 1.0             # wall repulsion at contact
    wall_range: float = 0.05        # surface distance below which walls repel
    waypoint_reach: float = 0.03    # an intermediate waypoint is passed within this distance,
    waypoint_tol: float = 0.07      # ... or within this one if the run to the next is clear
    lane: float = 0.04              # interior waypoints keep right by this much
    goal_tol: float = 0.02          # the final point (a parking slot) is reached within this
    slot_spacing: float = 0.125     # parking slots: the goal point and a ring (> robot_range)
    time_limit: float = 60.0        # a move not finished by then is a reported failure
    clearance: float = 0.01         # added to the radius when walls are inflated for planning
    planner_iterations: int = 1500  # RRT* iterations per path
    repeats: int = 32               # duration-table samples per directed move
    traffic: int = 3                # other robots moving at the same time in each sample
    jitter: float = 0.01            # start-position noise around the parking slot


PROFILES: dict[str, dict[str, float]] = {
    "nominal": {},
    "slow": {"max_speed": 0.6, "u_multiplier": 0.6},   # degraded speed and actuator gain
    "fast": {"max_speed": 1.6, "u_multiplier": 1.6},   # raised speed and gain
}


def profile(name: str, params: SimulationParams) -> SimulationParams:
    """The parameters of one robot under anomaly profile ``name`` (factors on the nominal ones).

    >>> profile("slow", SimulationParams()).max_speed
    0.06
    """
    if name not in PROFILES:
        raise ValueError(f"unknown profile {name!r} (profiles: {', '.join(PROFILES)})")
    return replace(params, **{k: round(getattr(params, k) * f, 6) for k, f in PROFILES[name].items()})
