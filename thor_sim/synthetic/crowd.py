"""The agents of the synthetic crowd simulation: per-agent state of every run as (A,) /
(A, ...) arrays (A = R · P slots) with the motion model (desired velocity, social forces,
hard constraints, action labels, leg and pause events) described in
:mod:`thor_sim.synthetic.simulation`, plus the clearance-field lookup it uses.
"""

from __future__ import annotations

from typing import Final

import numpy as np

from thor_sim.data.vocab import ACTION_INDEX, AGENT_CLASS_INDEX, NO_ACTION
from thor_sim.synthetic.behaviours import (
    OBSERVE_APPROACH,
    OBSERVE_SWAY,
    SPEED_SPREAD,
    Behaviour,
    Leg,
    behaviour_for,
)
from thor_sim.synthetic.gait import gait_offset, ou_step, stride_jitter
from thor_sim.synthetic.scenarios import RunSpec
from thor_sim.synthetic.sim_config import SimulationConfig
from thor_sim.world.layout import Layout
from thor_sim.world.planner import Planner, PlannerConfig, path_length, sample_path

MOVE: Final[int] = 0
PAUSE: Final[int] = 1
FOLLOW: Final[int] = 2
OFF: Final[int] = 3

_MAX_WAYPOINTS: Final[int] = 160
_PATH_SPACING: Final[float] = 0.25
"""Spacing [m] of the resampled leg polylines the walkers pursue."""
_DRAW_CARD: Final[int] = ACTION_INDEX["DrawCard"]
_OBSERVE: Final[int] = ACTION_INDEX["ObserveCardDraw"]


class _Field:
    """Bilinear lookup of the planner's clearance grid and its gradient."""

    def __init__(self, planner: Planner) -> None:
        res = planner.config.resolution
        self.res = res
        self.origin = planner.origin + 0.5 * res  # first cell centre
        value = planner.clearance_grid
        gx, gy = np.gradient(value, res)
        self.table = np.stack([value, gx, gy], axis=-1)  # (nx, ny, 3)
        self.upper = np.array(value.shape) - 2

    def __call__(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Clearance (N,) [m] and its unit gradient (N, 2) at points (N, 2)."""
        u = (points - self.origin) / self.res
        i0 = np.minimum(np.maximum(u.astype(np.int64), 0), self.upper)
        f = np.minimum(np.maximum(u - i0, 0.0), 1.0)
        ix, iy = i0[:, 0], i0[:, 1]
        fx, fy = f[:, 0:1], f[:, 1:2]
        tab = self.table
        lower = tab[ix, iy] * (1 - fx) + tab[ix + 1, iy] * fx
        upper = tab[ix, iy + 1] * (1 - fx) + tab[ix + 1, iy + 1] * fx
        out = lower * (1 - fy) + upper * fy
        grad = out[:, 1:]
        norm = np.sqrt(grad[:, 0] ** 2 + grad[:, 1] ** 2)
        return out[:, 0], grad / np.maximum(norm, 1e-9)[:, None]


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors (..., 2) and norms (...) of v; zero vectors stay zero."""
    n = np.sqrt(v[..., 0] ** 2 + v[..., 1] ** 2)
    return v / np.maximum(n, 1e-9)[..., None], n


class _Crowd:
    """State of every agent of every run, as (A,) / (A, ...) arrays with A = R · P."""

    def __init__(
        self,
        runs: list[RunSpec],
        layout: Layout,
        config: SimulationConfig,
        rng: np.random.Generator,
    ) -> None:
        self.runs, self.layout, self.config, self.rng = runs, layout, config, rng
        self.planner = Planner(layout, PlannerConfig(clearance=config.clearance))
        self.field = _Field(self.planner)
        self.n_runs = len(runs)
        self.slots = max(len(r.agents) for r in runs)
        n = self.n_runs * self.slots
        self.n = n
        self.dt = 1.0 / config.rate
        self.active = np.zeros(n, dtype=bool)
        self.agent_class = np.zeros(n, dtype=np.int64)
        self.group_key = np.full(n, -1, dtype=np.int64)  # unique per run and group
        self.lead = np.full(n, -1, dtype=np.int64)
        self.gap = np.zeros(n)
        self.lateral = np.zeros(n)
        self.lead_dir = np.zeros((n, 2))  # members: low-passed walking direction of the leader
        self.ptr = np.zeros(n, dtype=np.int64)
        self.mode = np.full(n, OFF, dtype=np.int64)
        self.pos = np.zeros((n, 2))
        self.vel = np.zeros((n, 2))
        self.path = np.zeros((n, _MAX_WAYPOINTS, 2))
        self.remain_after = np.zeros((n, _MAX_WAYPOINTS))
        self.wp = np.zeros(n, dtype=np.int64)
        self.n_wp = np.ones(n, dtype=np.int64)
        self.leg_speed = np.zeros(n)
        self.leg_start = np.zeros(n)
        self.deadline = np.zeros(n)
        self.walk_label = np.full(n, NO_ACTION, dtype=np.int64)
        self.pause_label = np.full(n, NO_ACTION, dtype=np.int64)
        self.approach = np.zeros(n)
        self.decel = np.ones(n)
        self.dwell_left = np.zeros(n)
        self.depart = np.zeros(n)
        self.sway_amp = np.zeros(n)
        self.anchor = np.zeros((n, 2))
        self.prev_label = np.full(n, NO_ACTION, dtype=np.int64)
        self.prev_until = np.full(n, -np.inf)
        self.paused_until = np.full(n, -np.inf)
        self.heading = np.zeros(n)
        self.jitter = np.zeros(n)
        self.speed_dev = np.zeros(n)
        self.sway = np.zeros((n, 2))
        self.behaviours: dict[int, Behaviour] = {}
        self.n_timeouts = 0
        self._setup()
        self.gait_freq = rng.uniform(*config.gait_frequency, size=n)
        self.gait_phase = rng.uniform(0.0, 2.0 * np.pi, size=n)
        self.gait_offset = np.zeros((n, 2))

    # ------------------------------------------------------------------ setup
    def _free_point(self, near: np.ndarray | None, taken: list[np.ndarray]) -> np.ndarray:
        """A random free cell centre (clearance ≥ 0.5 m), ≥ 0.9 m from ``taken``,
        within 1.6 m of ``near`` when given."""
        fx, fy = np.nonzero(self.planner.clearance_grid >= 0.5)
        cells = self.planner.cell_centre(fx, fy)
        if near is not None:
            cells = cells[np.linalg.norm(cells - near, axis=1) <= 1.6]
        if taken:
            d = np.linalg.norm(cells[:, None] - np.array(taken)[None], axis=2).min(axis=1)
            cells = cells[d >= 0.9]
        if not len(cells):
            raise ValueError(f"no room to place another person in layout {self.layout.name!r}")
        return cells[int(self.rng.integers(len(cells)))]

    def _setup(self) -> None:
        rng = self.rng
        for r, run in enumerate(self.runs):
            taken: list[np.ndarray] = []
            leaders: dict[int, int] = {}
            ranks: dict[int, int] = {}
            for k, spec in enumerate(run.agents):
                a = r * self.slots + k
                self.active[a] = True
                self.agent_class[a] = AGENT_CLASS_INDEX[spec.agent_class]
                factor = float(np.clip(1.0 + SPEED_SPREAD * rng.standard_normal(), 0.8, 1.2))
                if spec.group >= 0:
                    self.group_key[a] = r * 1000 + spec.group
                if spec.group >= 0 and spec.group in leaders:
                    leader = leaders[spec.group]
                    ranks[spec.group] += 1
                    self.lead[a] = leader
                    self.mode[a] = FOLLOW
                    if spec.agent_class == "Carrier-Large Object":
                        self.gap[a], self.lateral[a] = 1.4, 0.0
                    else:
                        side = 1.0 if ranks[spec.group] % 2 else -1.0
                        self.gap[a] = 0.25 + 0.6 * ((ranks[spec.group] - 1) // 2)
                        self.lateral[a] = 0.55 * side
                    self.pos[a] = self._free_point(self.pos[leader], taken)
                else:
                    if spec.group >= 0:
                        leaders[spec.group] = a
                        ranks[spec.group] = 0
                    self.behaviours[a] = behaviour_for(spec.agent_class, self.layout, factor)
                    self.pos[a] = self._free_point(None, taken)
                taken.append(self.pos[a])
        # inactive slots far outside the room, spread out so they never interact
        idle = np.nonzero(~self.active)[0]
        self.pos[idle] = np.stack([1e4 + 10.0 * idle, np.zeros(len(idle))], axis=1)
        for a in sorted(self.behaviours):
            self._start_leg(a, 0.0)

    # ------------------------------------------------------------------ events
    def _start_leg(self, a: int, now: float) -> None:
        leg: Leg = self.behaviours[a].next_leg(self.rng)
        plan = self.planner.plan(self.pos[a], leg.target)
        length = path_length(plan)
        spacing = max(_PATH_SPACING, length / (_MAX_WAYPOINTS - 2))
        path = sample_path(plan, spacing) if length > 0 else plan[:1]
        k = len(path)
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        self.path[a, :k] = path
        self.path[a, k:] = path[-1]
        self.remain_after[a] = 0.0
        self.remain_after[a, : k - 1] = np.cumsum(seg[::-1])[::-1]
        self.wp[a] = 1 if k > 1 else 0
        self.n_wp[a] = k
        self.mode[a] = MOVE
        self.leg_speed[a] = leg.speed
        self.leg_start[a] = now
        self.deadline[a] = now + 2.0 * path_length(path) / leg.speed + 10.0
        self.walk_label[a] = leg.walk_action
        self.pause_label[a] = leg.pause_action
        timing = leg.timing
        self.approach[a] = timing.approach if timing is not None else 0.0
        self.decel[a] = timing.decel if timing is not None else 1.0
        self.depart[a] = timing.depart if timing is not None else 0.0
        self.sway_amp[a] = timing.sway if timing is not None else 0.0
        self.dwell_left[a] = leg.dwell

    def _arrive(self, a: int, now: float) -> None:
        if self.pause_label[a] == NO_ACTION:
            self._start_leg(a, now)
            return
        self.mode[a] = PAUSE
        self.anchor[a] = self.pos[a] if now > self.deadline[a] else self.path[a, self.n_wp[a] - 1]

    def _end_pause(self, a: int, now: float) -> None:
        self.prev_label[a] = self.pause_label[a]
        self.prev_until[a] = now + self.depart[a]
        self.paused_until[a] = now
        self._start_leg(a, now)

    # ------------------------------------------------------------------ step
    def noise(self) -> None:
        """Advance the OU heading, speed, sway and stride-jitter processes by one step."""
        cfg, dt, rng, n = self.config, self.dt, self.rng, self.n
        a_h = dt / cfg.heading_tau
        self.heading += -a_h * self.heading + cfg.heading_noise * np.sqrt(
            2 * a_h
        ) * rng.standard_normal(n)
        a_s = dt / 3.0
        self.speed_dev += -a_s * self.speed_dev + cfg.speed_noise * np.sqrt(
            2 * a_s
        ) * rng.standard_normal(n)
        a_w = dt / cfg.sway_tau
        self.sway += -a_w * self.sway + np.sqrt(2 * a_w) * rng.standard_normal((n, 2))
        self.jitter = ou_step(self.jitter, cfg.jitter, cfg.jitter_tau, dt, rng.standard_normal(n))

    def desired_velocity(
        self, t: int, hist: np.ndarray, cum: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Desired velocities (A, 2) [m/s] and remaining path length (A,) [m] of walkers.

        Walkers pursue the point of their (densely resampled) path ``lookahead`` metres
        ahead, so corners are rounded and small detours are smoothed out.
        """
        ar = np.arange(self.n)
        moving = self.mode == MOVE
        for _ in range(4):
            dist = np.linalg.norm(self.path[ar, self.wp] - self.pos, axis=1)
            self.wp += moving & (dist < self.config.lookahead) & (self.wp < self.n_wp - 1)
        target = self.path[ar, self.wp]
        direction, dist = _unit(target - self.pos)
        remaining = dist + self.remain_after[ar, self.wp]
        c, s = np.cos(self.heading), np.sin(self.heading)
        direction = np.stack(
            [c * direction[:, 0] - s * direction[:, 1], s * direction[:, 0] + c * direction[:, 1]],
            axis=1,
        )
        speed = self.leg_speed * (1.0 + self.speed_dev)
        stopping = self.pause_label != NO_ACTION
        braking = np.sqrt(2.0 * self.decel * np.maximum(remaining - 0.1, 0.0)) + 0.05
        speed = np.where(stopping, np.minimum(speed, braking), speed)
        now = t * self.dt
        ramp = self.config.depart_speed + self.config.depart_accel * (now - self.paused_until)
        speed = np.minimum(speed, ramp)
        v_des = direction * speed[:, None]

        paused = self.mode == PAUSE
        pull = (self.anchor + self.sway_amp[:, None] * self.sway - self.pos) * 1.5
        v_des = np.where(paused[:, None], _clip_norm(pull, 0.6), v_des)

        followers = np.nonzero(self.mode == FOLLOW)[0]
        if len(followers):
            leader = self.lead[followers]
            now_cum = cum[leader, t - 1]
            ptr = self.ptr[followers]
            gap = self.gap[followers]
            for _ in range(6):
                nxt = np.minimum(ptr + 1, t - 1)
                ptr = np.where(cum[leader, nxt] <= now_cum - gap, nxt, ptr)
            self.ptr[followers] = ptr
            trail = hist[leader, ptr]
            ahead, _ = _unit(self.pos[leader] - trail)
            normal = np.stack([-ahead[:, 1], ahead[:, 0]], axis=1)
            # members keep the side of the leader they are on (no swing across when the
            # leader turns round at a card spot)
            rel = self.pos[followers] - trail
            cross = ahead[:, 0] * rel[:, 1] - ahead[:, 1] * rel[:, 0]
            lateral = self.lateral[followers]
            lateral = np.where(np.abs(cross) > 0.15, np.abs(lateral) * np.sign(cross), lateral)
            self.lateral[followers] = lateral
            goal = trail + lateral[:, None] * normal
            leader_paused = self.mode[leader] == PAUSE
            goal = goal + np.where(leader_paused, OBSERVE_SWAY, 0.0)[:, None] * self.sway[followers]
            trail_dir, _ = _unit(hist[leader, np.minimum(ptr + 1, t - 1)] - trail)
            lead_speed = np.linalg.norm(self.vel[leader], axis=1)
            follow = trail_dir * lead_speed[:, None] + 0.6 * (goal - self.pos[followers])
            # group members walk abreast: a formation point beside the leader, turning
            # with its low-passed heading (the large-object partner keeps to the trail)
            unit_v, _ = _unit(self.vel[leader])
            walking = (lead_speed > 0.3)[:, None]
            lead_dir = self.lead_dir[followers]
            lead_dir = np.where(walking, lead_dir + (self.dt / 1.0) * (unit_v - lead_dir), lead_dir)
            self.lead_dir[followers] = lead_dir
            h, h_norm = _unit(lead_dir)
            n_side = np.stack([-h[:, 1], h[:, 0]], axis=1)
            rel = self.pos[followers] - self.pos[leader]
            side = np.sign(n_side[:, 0] * rel[:, 0] + n_side[:, 1] * rel[:, 1])
            side = np.where(side == 0, 1.0, side)
            spot = (
                self.pos[leader]
                - self.gap[followers, None] * h
                + (np.abs(self.lateral[followers]) * side)[:, None] * n_side
            )
            spot = spot + np.where(leader_paused, OBSERVE_SWAY, 0.0)[:, None] * self.sway[followers]
            abreast = (self.lateral[followers] != 0) & (h_norm > 0.2)
            formation = self.vel[leader] + 0.8 * (spot - self.pos[followers])
            follow = np.where(abreast[:, None], formation, follow)
            v_des[followers] = _clip_norm(follow, 1.35 * self.leg_speed[leader] + 0.2)
        standing = paused | ((self.mode == FOLLOW) & (self.mode[self.lead] == PAUSE))
        v_des = stride_jitter(v_des, self.jitter, standing)
        v_des[~self.active] = 0.0
        return v_des, np.where(moving, remaining, np.inf)

    def gait_sway(self, vel: np.ndarray) -> np.ndarray:
        """Change (A, 2) [m] of the heads' lateral gait sway this step (``vel`` (A, 2) [m/s]:
        the step's velocity without the sway); see :func:`~thor_sim.synthetic.gait.gait_offset`."""
        self.gait_phase = self.gait_phase + 2.0 * np.pi * self.gait_freq * self.dt
        cfg = self.config
        offset = gait_offset(self.gait_phase, vel, cfg.gait_sway, cfg.gait_speed)
        offset[~self.active] = 0.0
        delta = offset - self.gait_offset
        self.gait_offset = offset
        return delta

    def forces(self, robot: np.ndarray) -> np.ndarray:
        """Social, robot and obstacle accelerations (A, 2) [m/s²]; robot (R, 2) positions."""
        cfg = self.config
        pos = self.pos.reshape(self.n_runs, self.slots, 2)
        vel = self.vel.reshape(self.n_runs, self.slots, 2)
        heading, speed = _unit(vel)
        diff = pos[:, :, None, :] - pos[:, None, :, :]  # i minus j
        n_ij, d = _unit(diff)
        mag = cfg.social_strength * np.exp((2 * cfg.radius - d) / cfg.social_range)
        eye = np.eye(self.slots, dtype=bool)[None]
        active = self.active.reshape(self.n_runs, self.slots)
        pair = active[:, :, None] & active[:, None, :] & ~eye & (d < 3.0)
        key = self.group_key.reshape(self.n_runs, self.slots)
        same_group = (key[:, :, None] == key[:, None, :]) & (key[:, :, None] >= 0)
        mag = np.where(pair, mag * np.where(same_group, 0.3, 1.0), 0.0)
        ahead = np.clip(
            -np.sum(n_ij * heading[:, :, None, :], axis=-1), -1.0, 1.0
        )  # j in front of i
        weight = 0.35 + 0.65 * 0.5 * (1.0 + ahead)
        right = np.stack([heading[..., 1], -heading[..., 0]], axis=-1)
        side = 0.4 * np.clip(ahead, 0.0, 1.0) * (speed > 0.2)[:, :, None]
        social = np.sum(
            (mag * weight)[..., None] * (n_ij + side[..., None] * right[:, :, None, :]), axis=2
        )
        to_robot, d_robot = _unit(pos - robot[:, None, :])
        robot_mag = (
            2.0
            * cfg.social_strength
            * np.exp((cfg.radius + cfg.robot_radius - d_robot) / cfg.social_range)
        )
        social = social + robot_mag[..., None] * to_robot
        social = social.reshape(self.n, 2)
        clearance, grad = self.field(self.pos)
        wall = cfg.obstacle_strength * np.exp((cfg.radius - clearance) / 0.2)
        return social + np.where(clearance < 1.2, wall, 0.0)[:, None] * grad

    def constrain(self, robot: np.ndarray) -> None:
        """Resolve overlaps: people apart (≥ 2 radii + 2 cm), out of the robot and obstacles."""
        cfg = self.config
        active = self.active.reshape(self.n_runs, self.slots)
        pair = active[:, :, None] & active[:, None, :] & ~np.eye(self.slots, dtype=bool)[None]
        min_d = 2 * cfg.radius + 0.02
        for _ in range(3):
            pos = self.pos.reshape(self.n_runs, self.slots, 2)
            n_ij, d = _unit(pos[:, :, None, :] - pos[:, None, :, :])
            overlap = np.where(pair, np.maximum(min_d - d, 0.0), 0.0)
            pos = pos + 0.5 * np.sum(overlap[..., None] * n_ij, axis=2)
            to_robot, d_robot = _unit(pos - robot[:, None, :])
            push = np.maximum(cfg.radius + cfg.robot_radius + 0.02 - d_robot, 0.0)
            pos = pos + push[..., None] * to_robot
            self.pos = np.where(self.active[:, None], pos.reshape(self.n, 2), self.pos)
            clearance, grad = self.field(self.pos)
            deficit = np.where(self.active, np.maximum(cfg.radius + 0.01 - clearance, 0.0), 0.0)
            self.pos = self.pos + deficit[:, None] * grad

    def labels(self, now: float, remaining: np.ndarray) -> np.ndarray:
        """Action index (A,) of every agent at time ``now`` [s]."""
        label = self.walk_label.copy()
        label = np.where(now < self.prev_until, self.prev_label, label)
        approaching = (remaining < self.approach) & (self.pause_label != NO_ACTION)
        label = np.where(approaching, self.pause_label, label)
        label = np.where(self.mode == PAUSE, self.pause_label, label)
        followers = self.mode == FOLLOW
        # members observe while the leader draws a card: from OBSERVE_APPROACH metres before
        # its stop, while it stands and while its departure label lasts
        lead = self.lead
        from_leader = label[lead]
        close = (
            (remaining[lead] < OBSERVE_APPROACH)
            | (self.mode[lead] == PAUSE)
            | (now < self.prev_until[lead])
        )
        from_leader = np.where(
            from_leader == _DRAW_CARD,
            np.where(close, _OBSERVE, self.walk_label[lead]),
            from_leader,
        )
        label = np.where(followers, from_leader, label)
        return np.where(self.active, label, NO_ACTION)

    def events(self, now: float, remaining: np.ndarray) -> None:
        """End legs (arrived, blocked near the target, or timed out) and pauses."""
        speed = np.linalg.norm(self.vel, axis=1)
        moving = self.mode == MOVE
        blocked = (remaining < 1.0) & (speed < 0.2) & (now - self.leg_start > 1.5)
        timeout = moving & (now > self.deadline)
        arrived = moving & ((remaining < 0.3) | blocked | timeout)
        self.n_timeouts += int(timeout.sum())
        for a in np.nonzero(arrived)[0]:
            self._arrive(int(a), now)
        paused = self.mode == PAUSE
        self.dwell_left = np.where(paused, self.dwell_left - self.dt, self.dwell_left)
        for a in np.nonzero(paused & (self.dwell_left <= 0))[0]:
            self._end_pause(int(a), now)


def _clip_norm(v: np.ndarray, limit: np.ndarray | float) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    lim = np.asarray(limit, dtype=np.float64)
    lim = lim[..., None] if lim.ndim else lim
    return v * np.minimum(1.0, lim / np.maximum(n, 1e-9))
