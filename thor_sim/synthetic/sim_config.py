"""Parameters of the synthetic crowd model (:mod:`thor_sim.synthetic.simulation`).

Its own module so that the agents' motion model (:mod:`thor_sim.synthetic.crowd`) and the
simulation loop both import it without importing each other.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SimulationConfig:
    """Parameters of the crowd model.

    Attributes:
        rate: simulation rate [Hz].
        radius: person radius [m]; people never come closer than two radii.
        robot_radius: robot disc radius [m].
        robot_speed: moving-robot speed [m/s].
        robot_pause: moving-robot stop at each robot area [s].
        clearance: planner clearance [m] of people's paths.
        tau: velocity relaxation time [s].
        max_accel: acceleration bound [m/s²].
        max_speed: speed bound [m/s].
        social_strength: person–person repulsion at contact [m/s²].
        social_range: repulsion decay length [m].
        obstacle_strength: wall/obstacle repulsion at contact [m/s²].
        heading_noise: std of the slow OU heading perturbation [rad] (off by default: pure
            pursuit turns a slow heading offset into a sideways drift, not into per-step turns).
        heading_tau: its correlation time [s].
        jitter: std [m/s] of the lateral stride jitter, an OU velocity across the desired
            direction of walkers and group members: each stride is aimed a little off and
            corrected by the next ones (the Euler-discretised process has a stationary std
            ``jitter / sqrt(1 - dt / (2 jitter_tau))``).
        jitter_tau: its correlation time [s], about a step (steps take ≈ 0.5 s).
        gait_sway: amplitude [m] of the tracked head's lateral sway at the stride frequency
            (heads move a few cm to the side of the supporting foot at every step; a
            position offset outside the dynamics, so it never steers the person).
        gait_frequency: (min, max) stride frequency [Hz] of a person, drawn uniformly
            (≈ 0.9 Hz at walking speed; the 0.8 s moving average keeps 17–40 % of the sway).
        gait_speed: speed [m/s] from which the sway has its full amplitude (proportionally
            less below it, none standing).
        speed_noise: relative std of the OU speed perturbation (correlation time 3 s).
        sway_tau: correlation time of the pause sway [s].
        gap_rate: tracking dropouts per helmet per second [1/s].
        gap_duration: (min, max) dropout length [s].
        lookahead: walkers steer to the path point this far [m] ahead (pure pursuit), which
            rounds the planner's corners (about 1.2 s of walking).
        depart_accel: after a pause the speed limit grows from ``depart_speed`` at this
            rate [m/s²] (people turn on the spot and then speed up gradually).
        depart_speed: speed limit [m/s] at the end of a pause.
    """

    rate: float = 20.0
    radius: float = 0.25
    robot_radius: float = 0.45
    robot_speed: float = 0.5
    robot_pause: float = 8.0
    clearance: float = 0.4
    tau: float = 0.45
    max_accel: float = 2.5
    max_speed: float = 2.2
    social_strength: float = 2.5
    social_range: float = 0.3
    obstacle_strength: float = 1.5
    heading_noise: float = 0.0
    heading_tau: float = 1.0
    jitter: float = 0.2
    jitter_tau: float = 0.2
    gait_sway: float = 0.06
    gait_frequency: tuple[float, float] = (0.8, 1.0)
    gait_speed: float = 1.0
    speed_noise: float = 0.03
    sway_tau: float = 1.5
    gap_rate: float = 1.0 / 9.0
    gap_duration: tuple[float, float] = (0.2, 1.2)
    lookahead: float = 1.6
    depart_accel: float = 0.3
    depart_speed: float = 0.25

    def __post_init__(self) -> None:
        positive = [
            "rate",
            "radius",
            "robot_radius",
            "robot_speed",
            "clearance",
            "tau",
            "max_accel",
            "max_speed",
            "social_range",
            "heading_tau",
            "jitter_tau",
            "gait_speed",
            "sway_tau",
            "lookahead",
            "depart_accel",
            "depart_speed",
        ]
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"SimulationConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.robot_pause < 0:
            raise ValueError(f"SimulationConfig.robot_pause must be >= 0, got {self.robot_pause}")
        if self.clearance < self.radius:
            raise ValueError("SimulationConfig.clearance must be >= radius")
        if self.jitter < 0 or self.gait_sway < 0:
            raise ValueError("SimulationConfig: jitter and gait_sway must be >= 0")
        if not 0 < self.gait_frequency[0] <= self.gait_frequency[1]:
            raise ValueError(
                f"SimulationConfig.gait_frequency must be 0 < min <= max, got {self.gait_frequency}"
            )
        if self.gap_rate < 0 or not 0 < self.gap_duration[0] <= self.gap_duration[1]:
            raise ValueError("SimulationConfig: gap_rate >= 0 and 0 < gap_duration min <= max")
