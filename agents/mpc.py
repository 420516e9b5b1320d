"""``predictive-mpc``: sampling-based model-predictive control (MPPI) over the forecasts.

Every step the policy optimises a 12-step sequence of commands (forward speed [m/s] and
turn rate [rad/s]; holonomic: robot-frame velocity [m/s]) over the forecast horizon
(12 × ``dt``), executes its first command and keeps the rest, shifted by one step, as the
next step's starting guess (warm start). One step is ``iterations`` rounds of MPPI
(Williams et al.): ``n_samples`` sequences are drawn around the current guess with
temporally smoothed Gaussian noise, clipped to the robot's command box, rolled out with
the env's own dynamics (:func:`envs.robot.unicycle_sequence_rollout` /
:func:`~envs.robot.holonomic_sequence_rollout`: acceleration limits included) and the
guess becomes their average weighted by ``exp(-(J - min J) / temperature)``. Three
deterministic sequences join the samples every round: the current guess, braking to a
stop, and a constant command along the cost-to-go descent. The executed sequence is the
weighted average unless the best single sample costs less (averages of "pass left" and
"pass right" can pass through a person).

Cost of a rolled-out sequence with positions p_t (t = 1..12)::

    J =  w_goal      · mean_t g_t / (v_max · dt)           g_t: cost-to-go [m] (running minimum,
                                                            0 once within the goal radius)
       + w_static    · mean_t max(0, m_s − s_t)² / m_s²     s_t: static clearance − robot radius
       + w_collision · Σ_t [s_t < static_contact]
       + w_people    · Σ_t γ^t Σ_j max(0, m_p − d_jt)² / m_p²
       + w_collision · Σ_t κ^t [min_j d_jt < 0]
       + w_turn · mean_t (ω_t / ω_max)²  + w_reverse · mean_t max(0, −v_t) / v_rev
       + w_smooth · mean_t ‖Δu_t / Δu_max‖²

with d_jt = |p_t − q_jt| − (r_robot + r_person + ε_0 + ε_v · t · dt): the surface
clearance to person j's forecast position q_jt at the matching step, inflated with the
horizon (forecast uncertainty). People without a forecast are held at their current
position (predictor ``none``: the no-prediction baseline). g and s come from the layout's
fields (:mod:`thor_sim.world.fields`): the robot knows its map and its world pose
(observation entry ``pose``).

Why MPPI rather than CEM: with a warm start one weighted update per step is already close
to converged, and the soft-min average gives smooth commands without sorting elites; two
rounds of 32 samples (71 rolled-out sequences) fit the 2 ms decision budget (``benchmarks/bench_mpc.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.policy_base import RobotLimits, check_non_negative, check_positive
from envs.robot import holonomic_sequence_rollout, unicycle_sequence_rollout
from thor_sim.data.model import PREDICTION_LENGTH
from thor_sim.world.fields import PlanningFields, planning_fields
from thor_sim.world.layout import Layout

T_STEPS = PREDICTION_LENGTH


@dataclass
class _State:
    """What the policy carries from one step to the next (one episode)."""

    rng: np.random.Generator
    guess: np.ndarray | None = None  # (T, 2) command sequence
    fields: PlanningFields | None = None
    goal: np.ndarray | None = None  # (2,) world goal the fields were built for
    planned_path: np.ndarray | None = None  # (T, 2) world frame
    plan: np.ndarray | None = None  # (T, 2) the last executed command sequence
    warm_started: bool = False  # the last decision started from the previous solution
    steps: int = 0


@dataclass(frozen=True, eq=False)
class PredictiveMPC:
    """``predictive-mpc``; see the module docstring for the algorithm and cost.

    Attributes:
        limits: the robot.
        layout: the map the robot knows (its distance and cost-to-go fields).
        n_samples: sampled sequences per round (besides the three deterministic ones).
        iterations: MPPI rounds per decision.
        temperature: λ of the MPPI weights (cost units).
        noise_speed [m/s], noise_turn [rad/s]: noise standard deviations (holonomic: both
            axes use ``noise_speed``); ``noise_smoothing`` (0..1) the noise's per-step
            correlation.
        w_goal, w_static, w_people, w_collision, w_turn, w_reverse, w_smooth: cost weights.
        static_margin, people_margin: desired clearances [m] (robot edge to shelf, and
            robot edge to inflated person).
        static_contact: static clearance [m] below which a step counts as a contact (the
            interpolated field may overestimate the clearance near corners by ~3 cm).
        people_inflation [m], people_growth [m/s]: ε_0 and ε_v of the person radius.
        discount, collision_discount: γ and κ.
        seed: the sampling seed; the generator restarts at every episode start.
    """

    limits: RobotLimits = field(default_factory=RobotLimits)
    layout: Layout | None = None
    n_samples: int = 32
    iterations: int = 2
    temperature: float = 0.3
    noise_speed: float = 0.25
    noise_turn: float = 0.5
    noise_smoothing: float = 0.6
    w_goal: float = 1.0
    w_static: float = 4.0
    w_people: float = 2.0
    w_collision: float = 30.0
    w_turn: float = 0.05
    w_reverse: float = 0.3
    w_smooth: float = 0.1
    static_margin: float = 0.3
    static_contact: float = 0.05
    people_margin: float = 0.5
    people_inflation: float = 0.05
    people_growth: float = 0.08
    discount: float = 0.95
    collision_discount: float = 0.85
    seed: int = 0
    _state: _State = field(init=False, repr=False)
    _smoother: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.layout, Layout):
            raise ValueError(
                "predictive-mpc needs the layout the robot drives in (get_policy(..., "
                f"env_config=...) or layout=Layout), got {type(self.layout).__name__}"
            )
        for name in ("n_samples", "iterations"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"PredictiveMPC.{name} must be an integer >= 1, got {v!r}")
        check_positive(
            self,
            ("temperature", "static_margin", "people_margin", "discount", "collision_discount"),
        )
        check_non_negative(self, ("static_contact",))
        check_non_negative(
            self,
            (
                "noise_speed", "noise_turn", "noise_smoothing", "w_goal", "w_static",
                "w_people", "w_collision", "w_turn", "w_reverse", "w_smooth",
                "people_inflation", "people_growth",
            ),
        )  # fmt: skip
        for name in ("noise_smoothing", "discount", "collision_discount"):
            if getattr(self, name) > 1:
                raise ValueError(f"PredictiveMPC.{name} must be <= 1, got {getattr(self, name)}")
        if not isinstance(self.seed, int):
            raise ValueError(f"PredictiveMPC.seed must be an integer, got {self.seed!r}")
        # AR(1) smoothing of white noise as one (T, T) matrix, rows scaled to unit variance
        a = self.noise_smoothing
        k = np.arange(T_STEPS)
        lag = k[:, None] - k[None, :]
        m = np.where(lag >= 0, (1 - a) * a ** np.maximum(lag, 0), 0.0)
        m /= np.sqrt((m**2).sum(axis=1, keepdims=True))
        object.__setattr__(self, "_smoother", m)
        object.__setattr__(self, "_state", _State(np.random.default_rng(self.seed)))
        lim = self.limits
        dt = lim.dt
        if lim.robot_model == "holonomic":
            hi = np.array([lim.max_speed, lim.max_speed])
            lo = -hi
            du = np.full(2, lim.max_acceleration * dt)
            sigma = np.array([self.noise_speed, self.noise_speed])
        else:
            lo = np.array([-lim.max_reverse_speed, -lim.max_turn_rate])
            hi = np.array([lim.max_speed, lim.max_turn_rate])
            du = np.array([lim.max_acceleration, lim.max_angular_acceleration]) * dt
            sigma = np.array([self.noise_speed, self.noise_turn])
        reach = lim.robot_radius + lim.person_radius + self.people_inflation
        ones = np.ones(T_STEPS) / T_STEPS
        pre = {
            "_lo": lo,
            "_hi": hi,
            "_du": np.maximum(du, 1e-9),
            "_sigma": sigma,
            "_radius": reach + self.people_growth * dt * np.arange(1, T_STEPS + 1),  # (T,) [m]
            # farthest a person at step t can be and still matter [m]
            "_reach": reach
            + self.people_margin
            + (lim.max_speed * dt + self.people_growth * dt) * np.arange(1, T_STEPS + 1)
            + 0.5 * lim.max_speed * dt,
            "_w_goal": ones * self.w_goal / max(lim.max_speed * dt, 1e-9),
            "_w_static": ones * self.w_static / self.static_margin**2,
            "_w_people": self.w_people
            / self.people_margin**2
            * self.discount ** np.arange(T_STEPS),
            "_w_hit": self.w_collision * self.collision_discount ** np.arange(T_STEPS),
            "_w_turn": ones * self.w_turn / max(lim.max_turn_rate, 1e-9) ** 2,
            "_w_reverse": ones * self.w_reverse / max(lim.max_reverse_speed, 1e-9),
        }
        for name, value in pre.items():
            object.__setattr__(self, name, value)

    # ------------------------------------------------------------------ public state
    @property
    def planned_path(self) -> np.ndarray | None:
        """(T, 2) world-frame [m] positions of the executed plan (after each predict)."""
        return self._state.planned_path

    @property
    def warm_started(self) -> bool:
        """True when the last decision started from the previous step's shifted solution."""
        return self._state.warm_started

    @property
    def commands(self) -> np.ndarray | None:
        """(T, 2) the executed plan's commands (speed [m/s], turn rate [rad/s]; holonomic:
        robot-frame velocity [m/s]) of the last decision."""
        return self._state.plan

    @property
    def warm_start(self) -> np.ndarray | None:
        """(T, 2) the commands the next decision starts from (the plan shifted by a step)."""
        return self._state.guess

    def reset(self) -> None:
        """Forget the episode: no warm start, the sampling generator restarts at ``seed``."""
        object.__setattr__(self, "_state", _State(np.random.default_rng(self.seed)))

    # ------------------------------------------------------------------ predict
    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:
        """Action (2,) for one observation ((1, ...)-batched: (1, 2)); ``state`` passes
        through. ``episode_start`` true (or the first call) resets the episode state."""
        robot = np.asarray(observation["robot"], dtype=np.float64)
        batched = robot.ndim == 2
        if batched and len(robot) != 1:
            raise ValueError(
                f"predictive-mpc plans for one env at a time (it keeps a warm start); got a "
                f"batch of {len(robot)} observations: use one policy per env"
            )
        if "pose" not in observation:
            raise ValueError(
                "predictive-mpc needs the observation entry 'pose' (world-frame x, y, heading)"
            )
        if episode_start is not None and bool(np.asarray(episode_start).ravel()[0]):
            self.reset()
        action = self.act(observation).astype(np.float32)
        return (action[None] if batched else action), state

    def act(self, observation: Any) -> np.ndarray:
        """Normalised action (2,) for one observation (flat or structured entries)."""
        st, lim = self._state, self.limits
        robot = np.asarray(observation["robot"], dtype=np.float64).reshape(5)
        pose = np.asarray(observation["pose"], dtype=np.float64).reshape(3)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        rot = np.array([[c, s], [-s, c]])  # robot frame → world (row vectors)
        goal_world = pose[:2] + robot[:2] @ rot
        if st.fields is None or st.goal is None or np.any(np.abs(goal_world - st.goal) > 0.02):
            st.fields = planning_fields(self.layout, goal_world)
            st.goal = goal_world
        if lim.robot_model == "holonomic":
            u0 = robot[2:4].copy()
        else:
            # signed forward speed (the observed velocity is at the mid-step heading)
            u0 = np.array([math.copysign(math.hypot(robot[2], robot[3]), robot[2]), robot[4]])
        ctx = (pose[:2], rot, self._people(observation), u0)
        st.warm_started = st.guess is not None
        steps = np.diff(st.guess, axis=0, prepend=u0[None]) if st.guess is not None else None
        fixed = np.stack(
            [
                self._project(steps if steps is not None else np.zeros((T_STEPS, 2)), u0)[1],
                self._approach(np.zeros(2), u0),  # brake
                self._approach(self._guide(pose, rot), u0),  # along the cost-to-go
            ]
        )
        guess = fixed[0]
        best_u, best_j = guess, math.inf
        for _ in range(self.iterations):
            base = np.diff(guess, axis=0, prepend=u0[None])
            white = st.rng.standard_normal((self.n_samples, T_STEPS, 2))
            noise = np.einsum("ts,nsk->ntk", self._smoother, white) * self._sigma
            cmd = self._project(base + noise, u0)[1]
            samples = np.concatenate([fixed, cmd])
            cost = self._cost(samples, ctx)
            k = int(np.argmin(cost))
            if cost[k] < best_j:
                best_u, best_j = samples[k], float(cost[k])
            w = np.exp(-(cost - cost[k]) / self.temperature)
            guess = np.einsum("n,ntk->tk", w / w.sum(), samples)
        plan = guess if self._cost(guess[None], ctx)[0] <= best_j else best_u
        path = self._rollout(plan[None], u0)[0]
        st.planned_path = pose[:2] + path @ rot
        st.plan = plan
        st.guess = np.concatenate([plan[1:], plan[-1:]])
        st.steps += 1
        return self._normalised(plan[0])

    # ------------------------------------------------------------------ pieces
    def _people(self, observation: Any) -> tuple[np.ndarray, np.ndarray]:
        """Robot-frame positions of the present people now (M, 2) and at each step
        (M, T, 2): the forecast where one exists, else held at the current position."""
        mask = np.asarray(observation["people_mask"], dtype=np.float64).ravel() > 0.5
        if not mask.any():
            return np.zeros((0, 2)), np.zeros((0, T_STEPS, 2))
        k = len(mask)
        pos = np.asarray(observation["people_position"], dtype=np.float64).reshape(k, 2)[mask]
        fc = np.asarray(observation["forecast"], dtype=np.float64).reshape(k, -1, 2)[mask]
        has = np.asarray(observation["forecast_mask"], dtype=np.float64).ravel()[mask] > 0.5
        future = np.where(has[:, None, None], fc[:, :T_STEPS], pos[:, None, :])
        # only people the robot could reach within the horizon matter
        dist = np.sqrt(np.einsum("mtk,mtk->mt", future, future))
        near = (dist < self._reach).any(axis=1) | (np.hypot(pos[:, 0], pos[:, 1]) < self._reach[0])
        return pos[near], future[near]

    def _project(self, increments: np.ndarray, u0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Feasible (increments, commands) (..., T, 2) from raw per-step increments: each
        step's change within the acceleration limits, commands inside the command box
        (projections onto convex sets: the clipped commands keep the increment bound)."""
        lo, hi, du = self._lo, self._hi, self._du
        if self.limits.robot_model == "holonomic":
            norm = np.sqrt(np.einsum("...k,...k->...", increments, increments))[..., None]
            inc = increments * np.minimum(1.0, du[0] / np.maximum(norm, 1e-12))
            cmd = u0 + np.cumsum(inc, axis=-2)
            speed = np.sqrt(np.einsum("...k,...k->...", cmd, cmd))[..., None]
            cmd = cmd * np.minimum(1.0, hi[0] / np.maximum(speed, 1e-12))
        else:
            inc = np.clip(increments, -du, du)
            cmd = np.clip(u0 + np.cumsum(inc, axis=-2), lo, hi)
        return inc, cmd

    def _approach(self, target: np.ndarray, u0: np.ndarray) -> np.ndarray:
        """(T, 2) commands approaching a constant ``target`` (2,) as fast as allowed."""
        delta = np.clip(target, self._lo, self._hi) - u0
        reach = self._du[None, :] * np.arange(1, T_STEPS + 1)[:, None]  # (T, 2)
        if self.limits.robot_model == "holonomic":
            norm = max(float(np.hypot(*delta)), 1e-12)
            return u0 + np.minimum(1.0, reach[:, :1] / norm) * delta
        return u0 + np.clip(delta, -reach, reach)

    def _rollout(self, samples: np.ndarray, u0: np.ndarray) -> np.ndarray:
        """(N, T, 2) robot-frame positions of feasible command sequences (N, T, 2)."""
        lim = self.limits
        if lim.robot_model == "holonomic":
            return holonomic_sequence_rollout(samples, u0, lim, reachable=True)
        return unicycle_sequence_rollout(
            samples[..., 0], samples[..., 1], u0[0], u0[1], lim, reachable=True
        )[0]

    def _cost(self, samples: np.ndarray, ctx: tuple) -> np.ndarray:
        """(N,) costs of feasible command sequences (N, T, 2); see the module docstring."""
        origin, rot, (now, people), u0 = ctx
        lim, fields = self.limits, self._state.fields
        assert fields is not None
        n = len(samples)
        paths = self._rollout(samples, u0)
        # static fields at the step ends and the midpoints between them (corners)
        mids = 0.5 * (paths + np.concatenate([np.zeros((n, 1, 2)), paths[:, :-1]], axis=1))
        pts = np.concatenate([paths, mids], axis=1).reshape(-1, 2)
        values = fields.field(origin + pts @ rot).reshape(n, 2 * T_STEPS, 2)
        ctg = np.minimum.accumulate(values[:, :T_STEPS, 1], axis=1)
        ctg[ctg < lim.goal_radius] = 0.0
        static = values[..., 0].reshape(n, 2, T_STEPS).min(axis=1) - lim.robot_radius
        short = np.maximum(0.0, self.static_margin - static)
        j = ctg @ self._w_goal + (short * short) @ self._w_static
        j += self.w_collision * (static < self.static_contact).sum(axis=1)
        if len(people):
            # robot − person at the end of each step, and at its start (t = 0: now)
            rel_end = paths[:, :, None, :] - people.transpose(1, 0, 2)[None]  # (N, T, M, 2)
            rel_start = np.concatenate(
                [np.broadcast_to(-now, (n, 1, *now.shape)), rel_end[:, :-1]], axis=1
            )  # fmt: skip
            # closest approach within each step (both move linearly over a step)
            seg = rel_end - rel_start
            along = np.einsum("ntmk,ntmk->ntm", seg, seg)
            tau = np.clip(-np.einsum("ntmk,ntmk->ntm", rel_start, seg) / (along + 1e-12), 0, 1)
            closest = rel_start + tau[..., None] * seg
            dist = np.sqrt(np.einsum("ntmk,ntmk->ntm", closest, closest)) - self._radius[:, None]
            near = np.maximum(0.0, self.people_margin - dist)
            j += (near * near).sum(axis=2) @ self._w_people
            j += (dist.min(axis=2) < 0) @ self._w_hit
        steps = np.diff(samples, axis=1, prepend=np.broadcast_to(u0, (n, 1, 2))) / self._du
        j += (steps * steps).sum(axis=(1, 2)) * (self.w_smooth / T_STEPS)
        if lim.robot_model == "unicycle":
            j += samples[..., 1] ** 2 @ self._w_turn
            j += np.maximum(0.0, -samples[..., 0]) @ self._w_reverse
        return j

    def _guide(self, pose: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """(2,) command along the cost-to-go descent at the robot."""
        fields, lim = self._state.fields, self.limits
        assert fields is not None
        h = 0.15
        probe = pose[:2] + np.array([[h, 0.0], [-h, 0.0], [0.0, h], [0.0, -h]])
        g = fields.cost_to_go(probe)
        grad = np.array([g[0] - g[1], g[2] - g[3]])
        direction = -grad @ rot.T  # world → robot frame
        norm = float(np.hypot(*direction))
        if norm < 1e-9:
            return np.zeros(2)
        if lim.robot_model == "holonomic":
            return direction / norm * lim.max_speed
        bearing = math.atan2(direction[1], direction[0])
        turn = float(np.clip(2.0 * bearing, -lim.max_turn_rate, lim.max_turn_rate))
        return np.array([lim.max_speed * max(0.0, math.cos(bearing)), turn])

    def _normalised(self, command: np.ndarray) -> np.ndarray:
        """Command (2,) [m/s, rad/s] → the env's normalised action in [-1, 1]²."""
        lim = self.limits
        if lim.robot_model == "holonomic":
            return np.clip(command / max(lim.max_speed, 1e-9), -1.0, 1.0)
        v, w = float(command[0]), float(command[1])
        a0 = v / lim.max_speed if v >= 0 else v / max(lim.max_reverse_speed, 1e-9)
        return np.clip(np.array([a0, w / max(lim.max_turn_rate, 1e-9)]), -1.0, 1.0)
