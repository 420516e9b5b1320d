"""A vectorised social-force model for people making room for the robot.

The acceleration of a person ``i`` (mass-normalised, [m/s²]) is the sum of

* a driving term ``(v_des - v) / tau`` (Helbing & Molnár 1995, relaxation time
  ``tau = 0.5 s``), where ``v_des`` heads for a point on the person's logged path a few
  steps ahead (so they keep going where their log goes and rejoin it), capped at a
  desired speed derived from their logged speed;
* an interaction with the robot and with every other visible person ``j`` within
  ``interaction_range``, in the calibrated form of Moussaïd et al. 2009 (Proc. R. Soc. B
  276, 2755-2762): with ``D = lambda (v_i - v_j) + e_ij`` (``e_ij`` the unit vector from
  ``i`` to ``j``), ``t = D / |D|``, ``B = gamma |D|`` and ``theta`` the signed angle from
  ``t`` to ``e_ij``::

      f_ij = -A exp(-d / B) [exp(-(n' B theta)^2) t + sign(theta) exp(-(n B theta)^2) n_t]

  (``n_t`` the left normal of ``t``; ``d`` the centre distance, for the robot corrected
  by the radius difference; ``theta = 0``, exactly head-on, passes on the right), with
  ``A = 4.5 m/s²``, ``gamma = 0.35``, ``n = 2``, ``n' = 3``, ``lambda = 2`` (Moussaïd et
  al. 2009, Table 1). The velocity dependence makes the interaction anticipatory: a
  person walking towards the robot reacts metres ahead and turns aside;
* a repulsion from walls and obstacles, ``U0 / R exp(-d_B / R)`` away from the nearest
  boundary point at distance ``d_B`` (Helbing & Molnár 1995: ``U0 = 10 m²/s²``,
  ``R = 0.2 m``), counted only beyond the repulsion the logged position itself feels (the
  log already keeps clear of the shelves; otherwise a path along a shelf would not be an
  equilibrium and people would never rejoin their log).

Integration is semi-implicit Euler in ``n_substeps`` equal substeps per update, the speed
capped at ``max_speed``. A hard constraint keeps people out of shelves: a substep may not
bring a person's centre closer than ``person_radius`` to the static boundary (or closer
than it already was); the move is first slid along the boundary, and dropped if that
still violates it.

Units: positions [m], velocities [m/s], times [s], accelerations [m/s²].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np


@dataclass(frozen=True)
class SocialForceParams:
    """Parameters of the reactive-people model (defaults from the literature, see module).

    Literature values:
        tau: relaxation time [s] (Helbing & Molnár 1995).
        strength: interaction strength A [m/s²]; gamma, n, n_prime, lam: the shape
            parameters of the interaction (Moussaïd et al. 2009).
        wall_strength: U0 [m²/s²]; wall_range: R [m] (Helbing & Molnár 1995).
        anticipation_time: horizon of the collision-course test [s] (the 3 s
            anticipation horizon of Karamouzas, Skinner & Guy 2014, PRL 113, 238701).
    Modelling choices (this simulator's, not from the literature):
        robot_strength: A [m/s²] of the robot's interaction; the person does all the
            avoiding (a robot that ignores people does not yield as a pedestrian would),
            so it is a multiple of ``strength`` (4 A, chosen so that a goal-seeker's
            collisions on the built-in warehouse at least halve; 2 A left 53 %).
        interaction_range: people farther than this [m] exert no force.
        engage_distance: surface distance [m] to the robot at which a walking person
            starts reacting regardless of the collision course.
        course_margin: a walking person reacts when, at constant velocities, the robot's
            and their surfaces would come within this distance [m] in the next
            ``anticipation_time`` s.
        stopped_speed: logged speed [m/s] below which a person counts as stopped in the log.
        stopped_engage_distance, stopped_anticipation: a stopped person reacts only when
            the robot's surface is within this distance [m] or would touch them within
            this time [s] (the robot forces them to step aside).
        lookahead: grid steps ahead on the logged path a deviating person heads for.
        catch_up: a deviating person who no longer reacts to the robot walks back to
            their log at most ``catch_up`` times their logged speed plus
            ``catch_up_extra`` [m/s] (they hurry back a little); while reacting, at most
            at their logged speed.
        max_speed: speed cap [m/s].
        rejoin_distance, rejoin_speed: a deviating person whose position is within this
            distance [m] and velocity within this speed [m/s] of the log, and who no
            longer reacts to the robot, is back on the log.
        n_substeps: integration substeps per update.
    """

    tau: float = 0.5
    strength: float = 4.5
    robot_strength: float = 18.0
    gamma: float = 0.35
    n: float = 2.0
    n_prime: float = 3.0
    lam: float = 2.0
    wall_strength: float = 10.0
    wall_range: float = 0.2
    anticipation_time: float = 3.0
    interaction_range: float = 4.0
    engage_distance: float = 1.0
    course_margin: float = 0.5
    stopped_speed: float = 0.1
    stopped_engage_distance: float = 0.15
    stopped_anticipation: float = 2.0
    lookahead: int = 5
    catch_up: float = 1.3
    catch_up_extra: float = 0.3
    max_speed: float = 2.0
    rejoin_distance: float = 0.05
    rejoin_speed: float = 0.2
    n_substeps: int = 1

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"social force {f.name}: expected a number, got {value!r}")
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(
                    f"social force {f.name}: expected a finite number >= 0, got {value}"
                )
        for name in ("tau", "gamma", "wall_range", "max_speed"):
            if getattr(self, name) <= 0:
                raise ValueError(f"social force {name} must be > 0, got {getattr(self, name)}")
        for name in ("lookahead", "n_substeps"):
            if int(getattr(self, name)) != getattr(self, name) or getattr(self, name) < 1:
                raise ValueError(f"social force {name} must be an integer >= 1")


def interaction_forces(
    x: np.ndarray,
    v: np.ndarray,
    ox: np.ndarray,
    ov: np.ndarray,
    offset: np.ndarray,
    strength: np.ndarray,
    reach: np.ndarray,
    mask: np.ndarray,
    p: SocialForceParams,
) -> np.ndarray:
    """(M, 2) Moussaïd et al. 2009 forces [m/s²] on people at ``x``, ``v`` (M, 2) from N
    others at ``ox``, ``ov`` (N, 2) [m, m/s]. Per other: ``offset`` (N,) [m] subtracted
    from the centre distance, ``strength`` (N,) A [m/s²], ``reach`` (N,) [m] beyond which
    it exerts no force; ``mask`` (M, N) bool selects the pairs that may interact."""
    rx = ox[:, 0] - x[:, 0:1]  # (M, N) i → j
    ry = ox[:, 1] - x[:, 1:2]
    dist = np.hypot(rx, ry)
    inv = 1.0 / np.maximum(dist, 1e-9)
    ex, ey = rx * inv, ry * inv
    dx = p.lam * (v[:, 0:1] - ov[:, 0]) + ex
    dy = p.lam * (v[:, 1:2] - ov[:, 1]) + ey
    dlen = np.maximum(np.hypot(dx, dy), 1e-9)
    tx, ty = dx / dlen, dy / dlen
    b = p.gamma * dlen
    # Signed angle from t to e (positive: j lies to the left of the interaction direction).
    theta = np.arctan2(tx * ey - ty * ex, tx * ex + ty * ey)
    live = mask & (dist < reach)
    base = np.where(live, strength * np.exp(-np.maximum(dist - offset, 0.0) / b), 0.0)
    bt = b * theta
    along = base * np.exp(-((p.n_prime * bt) ** 2))
    side = base * np.exp(-((p.n * bt) ** 2))
    side = np.where(theta >= 0.0, side, -side)  # exactly head-on: pass on the right
    # f = -(along t + side n_t), n_t = (-ty, tx) the left normal of t.
    fx = (side * ty - along * tx).sum(axis=1)
    fy = -(along * ty + side * tx).sum(axis=1)
    return np.column_stack([fx, fy])


def nearest_boundary(
    points: np.ndarray, starts: np.ndarray, ends: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Distance (M,) [m] from points (M, 2) to the nearest of the segments (E, 2)-(E, 2) and
    the unit vector (M, 2) from that nearest point towards the point."""
    if len(starts) == 0:
        return np.full(len(points), np.inf), np.zeros_like(points)
    seg = ends - starts
    length2 = np.maximum(np.einsum("sk,sk->s", seg, seg), 1e-18)
    rel = points[:, None, :] - starts[None]
    u = np.clip(np.einsum("nsk,sk->ns", rel, seg) / length2, 0.0, 1.0)
    diff = rel - u[..., None] * seg
    d2 = np.einsum("nsk,nsk->ns", diff, diff)
    j = np.argmin(d2, axis=1)
    rows = np.arange(len(points))
    away = diff[rows, j]
    dist = np.sqrt(d2[rows, j])
    return dist, away / np.maximum(dist, 1e-12)[:, None]


@dataclass(frozen=True, eq=False)
class Surroundings:
    """What the M reacting people respond to during one update.

    Attributes:
        others_x, others_v: (N, 2) every visible person at the start of the update
            [m, m/s] (extrapolated at constant velocity); ``self_index`` (M,) the row of
            each reacting person among them.
        robot_x, robot_v: (2,) robot centre and velocity [m, m/s] (constant velocity);
            ``robot_offset`` robot radius − person radius [m]; ``robot_near`` (M,) bool,
            the robot counts for that person.
        edge_starts, edge_ends: (E, 2) static boundary segments [m].
        ref_wall_force: (M,) the wall repulsion magnitude at the logged position [m/s²].
        start_dist, start_away: (M,) distance [m] to the nearest boundary point at the
            start and (M, 2) the unit vector from it (see :func:`nearest_boundary`).
    """

    others_x: np.ndarray
    others_v: np.ndarray
    self_index: np.ndarray
    robot_x: np.ndarray
    robot_v: np.ndarray
    robot_offset: float
    robot_near: np.ndarray
    edge_starts: np.ndarray
    edge_ends: np.ndarray
    ref_wall_force: np.ndarray
    start_dist: np.ndarray
    start_away: np.ndarray


def wall_force_magnitude(distance: np.ndarray, p: SocialForceParams) -> np.ndarray:
    """Helbing & Molnár 1995 border repulsion ``U0 / R exp(-d / R)`` [m/s²] at distance d [m]."""
    return p.wall_strength / p.wall_range * np.exp(-distance / p.wall_range)


def social_force_update(
    x: np.ndarray,
    v: np.ndarray,
    targets: np.ndarray,
    target_time: float,
    desired_speed: np.ndarray,
    env: Surroundings,
    duration: float,
    person_radius: float,
    p: SocialForceParams,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Advance M reacting people by ``duration`` [s].

    Arguments:
        x, v: (M, 2) positions [m] and velocities [m/s] at the start.
        targets: (M, 2) points on the logged paths [m] due ``target_time`` s after the start.
        desired_speed: (M,) speed cap of the driving term [m/s].

    Returns the new positions and velocities (M, 2), and the boundary distances (M,) and
    away-vectors (M, 2) there.
    """
    m = len(x)
    n_sub = int(p.n_substeps)
    h = duration / n_sub
    # The robot is the last of the others.
    ox = np.vstack([env.others_x, env.robot_x[None]])
    ov = np.vstack([env.others_v, env.robot_v[None]])
    n = len(ox)
    offset = np.zeros(n)
    offset[-1] = env.robot_offset
    strength = np.full(n, p.strength)
    strength[-1] = p.robot_strength
    reach = np.full(n, p.interaction_range)
    reach[-1] = np.inf
    mask = np.ones((m, n), dtype=bool)
    mask[np.arange(m), env.self_index] = False
    mask[:, -1] = env.robot_near
    dist, away = env.start_dist, env.start_away
    for s in range(n_sub):
        t0 = s * h
        # Driving term towards the lookahead point on the log.
        want = (targets - x) / max(target_time - t0, h)
        speed = np.hypot(want[:, 0], want[:, 1])
        scale = np.minimum(1.0, desired_speed / np.maximum(speed, 1e-12))
        acc = (want * scale[:, None] - v) / p.tau
        # Other people and the robot, extrapolated at constant velocity.
        acc += interaction_forces(
            x, v, ox if s == 0 else ox + t0 * ov, ov, offset, strength, reach, mask, p
        )
        # Walls and obstacles, beyond what the logged position feels.
        extra = np.maximum(wall_force_magnitude(dist, p) - env.ref_wall_force, 0.0)
        acc += extra[:, None] * away
        v = v + h * acc
        speed = np.hypot(v[:, 0], v[:, 1])
        v *= np.minimum(1.0, p.max_speed / np.maximum(speed, 1e-12))[:, None]
        x, v, dist, away = _constrained_move(x, v, h, dist, away, env, person_radius)
    return x, v, dist, away


def _constrained_move(
    x: np.ndarray,
    v: np.ndarray,
    h: float,
    dist: np.ndarray,
    away: np.ndarray,
    env: Surroundings,
    radius: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Move ``x`` by ``v h`` unless that brings a centre closer than ``radius`` to the static
    boundary (or closer than it already was): slide along the boundary, else stay.
    Returns the new positions, velocities, boundary distances and away-vectors."""
    floor = np.minimum(dist, radius) - 1e-9
    new = x + h * v
    new_dist, new_away = nearest_boundary(new, env.edge_starts, env.edge_ends)
    bad = new_dist < floor
    if bad.any():
        into = np.minimum(np.sum(v * away, axis=1), 0.0)
        slid_v = v - into[:, None] * away  # drop the component towards the boundary
        slid = x + h * slid_v
        slid_dist, slid_away = nearest_boundary(slid, env.edge_starts, env.edge_ends)
        ok = (bad & (slid_dist >= floor))[:, None]
        stuck = (bad[:, None]) & ~ok
        new = np.where(ok, slid, np.where(stuck, x, new))
        v = np.where(ok, slid_v, np.where(stuck, 0.0, v))
        new_dist = np.where(ok[:, 0], slid_dist, np.where(stuck[:, 0], dist, new_dist))
        new_away = np.where(ok, slid_away, np.where(stuck, away, new_away))
    return new, v, new_dist, new_away
