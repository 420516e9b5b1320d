"""Step-scale motion of walkers: lateral gait sway of the tracked head and stride jitter.

Real walkers' tracked (helmet) positions turn from one 0.4 s step to the next even on a
straight path: the head sways sideways at the stride frequency, and every stride is aimed a
little off and corrected by the next ones. Both are small, zero-mean and lateral, so they
leave the walking speed and the progress along the path as calibrated. Pure functions of
arrays (A agents); the crowd model (:mod:`thor_sim.synthetic.crowd`) holds their state.
"""

from __future__ import annotations

import numpy as np


def ou_step(value: np.ndarray, std: float, tau: float, dt: float, z: np.ndarray) -> np.ndarray:
    """One Euler step of an Ornstein–Uhlenbeck process of stationary ``std`` and
    correlation time ``tau`` [s] over ``dt`` [s]; ``z`` standard normal draws (same shape)."""
    a = dt / tau
    return value - a * value + std * np.sqrt(2.0 * a) * z


def _normal(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left unit normals (A, 2) of v (A, 2) and the norms (A,); zero for a zero v."""
    norm = np.sqrt(v[:, 0] ** 2 + v[:, 1] ** 2)
    unit = v / np.maximum(norm, 1e-9)[:, None]
    return np.stack([-unit[:, 1], unit[:, 0]], axis=1), norm


def gait_offset(
    phase: np.ndarray, vel: np.ndarray, amplitude: float, full_speed: float
) -> np.ndarray:
    """Lateral sway (A, 2) [m] of the head about the body at stride ``phase`` (A,) [rad].

    ``amplitude · min(1, |vel| / full_speed) · sin(phase)`` along the left normal of the
    walking velocity ``vel`` (A, 2) [m/s]: full sway from ``full_speed`` [m/s] on, none
    when standing.
    """
    normal, speed = _normal(vel)
    scale = amplitude * np.minimum(1.0, speed / full_speed) * np.sin(phase)
    return scale[:, None] * normal


def stride_jitter(
    v_des: np.ndarray, lateral: np.ndarray, standing: np.ndarray, min_speed: float = 0.05
) -> np.ndarray:
    """Desired velocities (A, 2) [m/s] plus ``lateral`` (A,) [m/s] along their left normal.

    Standing people (``standing`` (A,) bool) and desired speeds below ``min_speed`` [m/s]
    keep theirs. The component along ``v_des`` (the progress) is unchanged.
    """
    normal, norm = _normal(v_des)
    side = np.where(standing | (norm < min_speed), 0.0, lateral)
    return v_des + side[:, None] * normal
