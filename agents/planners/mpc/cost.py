"""The rollout and cost of ``predictive-mpc``'s command sequences, fused for speed.

A decision evaluates a batch of command sequences three times (two MPPI rounds and the
final average), so everything that is fixed within a decision is computed once in
:meth:`SequenceCost.decision` (the people's positions and per-step displacements as
complex numbers, the frame change as one complex factor) and a batch's cost is a few
dozen numpy calls on small arrays in one time-major layout:

- commands (T, 2, N): T steps, (speed [m/s], turn rate [rad/s]) or the holonomic
  robot-frame velocity (vx, vy) [m/s], N sequences;
- robot-frame positions (T, N) complex (x + iy) [m]; people's (M, T, 1), so every
  array's last (contiguous) axis is the N sequences and sums over people add rows.

The rollout is the env's (:func:`envs.robot.unicycle_sequence_rollout` /
:func:`~envs.robot.holonomic_sequence_rollout` with ``reachable=True``: the sampler only
produces sequences within the acceleration limits): its per-step displacements
(:func:`envs.dynamics.unicycle_displacements`) are reused for the closest approach to
every person within each step.
The cost terms are the ones of the :mod:`agents.planners.mpc.planner` docstring.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from agents.planners.mpc.records import step_record
from agents.protocol import RobotLimits
from envs.dynamics import unicycle_displacements
from thor_sim.data.model import PREDICTION_LENGTH
from thor_sim.world.fields import PlanningFields

T_STEPS = PREDICTION_LENGTH
_EPS = 1e-12  # [m]


@dataclass(frozen=True, eq=False)
class Decision:
    """What every cost evaluation of one decision shares.

    Attributes:
        fields: the layout's fields for the current goal.
        origin: the robot's world position x + iy [m].
        rot: e^{i·heading}: robot frame → world frame is ``origin + rot · p``.
        u0: (2,) the current command (speed, turn rate; holonomic: robot-frame velocity).
        people: (M, T, 1) complex robot-frame positions [m] of the relevant people at the
            end of each step (forecast, or held at the current position).
        people_step: (M, T, 1) complex displacement [m] of each person over each step,
            less 1e-12 m (so a robot step minus it is never exactly 0).
        grid_rot, grid_origin: robot frame → the fields' cell coordinates:
            ``grid_origin + grid_rot · p``.
    """

    fields: PlanningFields
    origin: complex
    rot: complex
    u0: np.ndarray
    people: np.ndarray
    people_step: np.ndarray
    grid_rot: complex
    grid_origin: complex


@dataclass(frozen=True, eq=False)
class _Buffers:
    """Arrays one batch size reuses from call to call (views of two allocations)."""

    features: np.ndarray  # (rows, N) the feature matrix
    points: np.ndarray  # (2T, N) complex: step ends, then midpoints
    paths: np.ndarray
    midpoints: np.ndarray
    cost_to_go: np.ndarray
    static_short: np.ndarray
    static_contact: np.ndarray
    change: np.ndarray  # (T, 2, N)
    turn: np.ndarray
    reverse: np.ndarray
    weights: np.ndarray  # (rows,)


@dataclass(frozen=True, eq=False)
class SequenceCost:
    """Cost of command sequences; the weights and margins of :class:`agents.planners.mpc.planner.PredictiveMPC`.

    Per-step weight vectors (T,) and radii are precomputed once, in ``__post_init__``.
    """

    limits: RobotLimits
    w_goal: float
    w_static: float
    w_people: float
    w_collision: float
    w_turn: float
    w_reverse: float
    w_smooth: float
    static_margin: float
    static_contact: float
    people_margin: float
    people_inflation: float
    people_growth: float
    discount: float
    collision_discount: float
    du: np.ndarray = field(repr=False)  # (2,) largest command change per step
    _pre: dict = field(init=False, repr=False)
    _buffers: dict = field(init=False, repr=False)  # (rows, N) -> _Buffers

    def __post_init__(self) -> None:
        lim = self.limits
        dt, t = lim.dt, T_STEPS
        k = np.arange(t)
        reach = lim.robot_radius + lim.person_radius + self.people_inflation
        radius = reach + self.people_growth * dt * (k + 1.0)  # subtracted in d_jt [m]
        inv_du = 1.0 / np.asarray(self.du, dtype=np.float64).reshape(2)
        unicycle = lim.robot_model == "unicycle"
        smooth = inv_du**2 * (self.w_smooth / t)  # (Δu_tk / du_k)² · w_smooth / T
        terms = {
            "goal": np.full(t, self.w_goal / max(lim.max_speed * dt, 1e-9) / t),
            "static_short": np.full(t, self.w_static / self.static_margin**2 / t),
            "static_contact": np.full(t, self.w_collision),
            "smooth_0": np.full(t, smooth[0]),
            "smooth_1": np.full(t, smooth[1]),
            "turn": np.full(t, self.w_turn / max(lim.max_turn_rate, 1e-9) ** 2 / t),
            "reverse": np.full(t, self.w_reverse / max(lim.max_reverse_speed, 1e-9) / t),
            "people_near": self.w_people / self.people_margin**2 * self.discount**k,
            "people_contact": self.w_collision * self.collision_discount**k,
        }
        if not unicycle:  # no turn and reverse terms
            terms["turn"] = terms["reverse"] = np.zeros(t)
        # one weight per row of the feature matrix, see __call__ (rows of T steps each)
        smooth_rows = np.stack([terms["smooth_0"], terms["smooth_1"]], axis=1).ravel()
        rows = [terms["goal"], terms["static_short"], terms["static_contact"], smooth_rows]
        if unicycle:
            rows += [terms["turn"], terms["reverse"]]
        w = np.concatenate(rows + [terms["people_near"], terms["people_contact"]])
        far = (
            radius + self.people_margin + lim.max_speed * dt * (k + 1.0) + 0.5 * lim.max_speed * dt
        )
        steps = step_record(
            t, radius=radius, people_reach=radius + self.people_margin, people_far=far, **terms
        )
        pre = {
            "weights": w,
            "rows": len(w) - 2 * t,  # rows without the people's
            "radius": radius.reshape(-1, 1),  # (T, 1)
            "people_reach": (radius + self.people_margin).reshape(-1, 1),
            # farthest a person at step t can be and still matter [m], (T,)
            "reach": far,
            "steps": steps,
            "static_short": self.static_margin + lim.robot_radius,
            "static_contact": self.static_contact + lim.robot_radius,
        }
        object.__setattr__(self, "_pre", pre)
        object.__setattr__(self, "_buffers", {})

    @property
    def weights(self) -> np.ndarray:
        """(rows,) the weight of every feature row (see :meth:`__call__`; with people)."""
        return self._pre["weights"]

    @property
    def steps(self) -> np.ndarray:
        """(T,) :data:`agents.planners.mpc.records.STEP`: every term's weight and the radii
        per step, as the compiled decision reads them."""
        return self._pre["steps"]

    @property
    def radius(self) -> np.ndarray:
        """(T,) [m] robot + person radius, inflated with the horizon (a contact below it)."""
        return self._pre["radius"][:, 0]

    @property
    def people_reach(self) -> np.ndarray:
        """(T,) [m] the centre distance below which a person adds a shortfall."""
        return self._pre["people_reach"][:, 0]

    @property
    def static_short(self) -> float:
        """[m] static clearance (to the robot's centre) below which a step adds a shortfall."""
        return self._pre["static_short"]

    @property
    def static_contact_radius(self) -> float:
        """[m] static clearance (to the robot's centre) below which a step is a contact."""
        return self._pre["static_contact"]

    @property
    def reach(self) -> np.ndarray:
        """(T,) [m] the farthest a person at step t can be from the robot and still matter."""
        return self._pre["reach"]

    def decision(
        self,
        fields: PlanningFields,
        pose: np.ndarray,
        u0: np.ndarray,
        now: np.ndarray,
        future: np.ndarray,
    ) -> Decision:
        """Per-decision context from the world pose (3,) [m, m, rad], the current command
        u0 (2,), the people's robot-frame positions now (M,) and at each step (M, T)
        (complex [m])."""
        people = future.reshape(-1, T_STEPS, 1)
        # a person's step, less 1e-12 m: seg = robot step − this is never exactly 0
        people_step = np.empty_like(people)
        np.subtract(people[:, 0], now[:, None], out=people_step[:, 0])
        np.subtract(people[:, 1:], people[:, :-1], out=people_step[:, 1:])
        people_step -= _EPS
        grid = fields.field
        inv = 1.0 / grid.resolution
        rot = complex(math.cos(pose[2]), math.sin(pose[2]))
        return Decision(
            fields=fields,
            origin=complex(pose[0], pose[1]),
            rot=rot,
            u0=np.asarray(u0, dtype=np.float64).reshape(2),
            people=people,
            people_step=people_step,
            grid_rot=rot * inv,
            grid_origin=complex(pose[0] - grid.origin[0], pose[1] - grid.origin[1]) * inv,
        )

    def rollout(self, commands: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Robot-frame per-step displacements (T, N) complex [m] of feasible command
        sequences (T, 2, N); positions are their cumulative sum over the steps. ``out``
        (2T, N) complex: also writes the positions into its first T rows."""
        dt = self.limits.dt
        if self.limits.robot_model == "holonomic":
            step = commands[:, 1] * (1j * dt)
            step += commands[:, 0] * dt
        else:  # the env's step (envs.dynamics), (N, T, 2) → (T, N) complex
            moves = unicycle_displacements(commands[:, 0].T, commands[:, 1].T, dt)
            step = np.ascontiguousarray(moves.transpose(1, 0, 2)).view(np.complex128)[..., 0]
        if out is not None:
            np.add.accumulate(step, axis=0, out=out[:T_STEPS])  # = cumsum, less overhead
        return step

    def __call__(self, commands: np.ndarray, ctx: Decision) -> tuple[np.ndarray, np.ndarray]:
        """(N,) costs and (T, N) complex robot-frame positions of feasible command
        sequences (T, 2, N); see the :mod:`agents.planners.mpc.planner` docstring for the terms.

        Every term is written into one feature matrix (rows of T steps × N, reused by the
        next call of the same N), weighted by a single matrix-vector product."""
        lim, pre = self.limits, self._pre
        t, n, m = T_STEPS, commands.shape[2], len(ctx.people)
        rows = pre["rows"] + (2 * t if m else 0)
        b = self._buffers.get((rows, n)) or self._new_buffers(rows, n)
        f = b.features
        # positions at the step ends, then the midpoints between them (corners)
        step = self.rollout(commands, out=b.points)
        paths = b.paths
        np.multiply(step, -0.5, out=b.midpoints)
        np.add(b.midpoints, paths, out=b.midpoints)
        grid = b.points * ctx.grid_rot
        grid += ctx.grid_origin
        values = ctx.fields.field.lookup_cells(grid)  # (2, 2T, N)
        ctg = b.cost_to_go
        np.minimum.accumulate(values[1, :t], axis=0, out=ctg)
        ctg *= ctg >= lim.goal_radius
        static = np.minimum(values[0, :t], values[0, t:])
        short = np.subtract(pre["static_short"], static, out=b.static_short)
        np.maximum(short, 0.0, out=short)
        np.square(short, out=short)
        np.less(static, pre["static_contact"], out=b.static_contact)
        np.subtract(commands[0], ctx.u0[:, None], out=b.change[0])
        np.subtract(commands[1:], commands[:-1], out=b.change[1:])
        np.square(b.change, out=b.change)
        if lim.robot_model == "unicycle":
            np.square(commands[:, 1], out=b.turn)
            reverse = np.negative(commands[:, 0], out=b.reverse)
            np.maximum(reverse, 0.0, out=reverse)
        if m:
            # robot − person at the end of each step and its change over the step, (M, T, N)
            seg = step - ctx.people_step
            rel = paths - ctx.people
            # closest approach within each step (both move linearly over a step): at
            # rel − σ seg, σ = clip(Re(rel / seg), 0, 1) (σ = 1: the step's start)
            sigma = np.fmax((rel / seg).real, 0.0)
            np.fmin(sigma, 1.0, out=sigma)
            seg *= sigma
            rel -= seg
            dist = np.abs(rel)  # centre distance [m]
            near = pre["people_reach"] - dist
            np.maximum(near, 0.0, out=near)
            np.square(near, out=near)
            np.add.reduce(near, axis=0, out=f[rows - 2 * t : rows - t])
            np.less(np.minimum.reduce(dist, axis=0), pre["radius"], out=f[rows - t :])
        return b.weights @ f, paths.copy()

    def _new_buffers(self, rows: int, n: int) -> _Buffers:
        """The reusable feature matrix (rows, N) and points (2T, N) of batches of N
        sequences, with their views (every term's rows), kept for the next call."""
        t = T_STEPS
        f, pts = np.empty((rows, n)), np.empty((2 * t, n), dtype=np.complex128)
        b = _Buffers(
            features=f,
            points=pts,
            paths=pts[:t],
            midpoints=pts[t:],
            cost_to_go=f[:t],
            static_short=f[t : 2 * t],
            static_contact=f[2 * t : 3 * t],
            change=f[3 * t : 5 * t].reshape(t, 2, n),
            turn=f[5 * t : 6 * t],
            reverse=f[6 * t : 7 * t],
            weights=self._pre["weights"][:rows],
        )
        self._buffers[(rows, n)] = b
        return b
