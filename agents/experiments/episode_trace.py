"""The trace of one sweep episode, re-simulated: what the robot, the people, the
predictor and the policy did at every step.

:func:`trace_task` runs an :class:`~agents.experiments.sweep.cells.EpisodeTask` through the sweep's
own episode runner (:func:`agents.episodes.run_episode`, the call
:func:`agents.experiments.sweep.backends.run_task` makes) with a per-step hook, so the re-run's
metrics are the record's (each episode is a pure function of its task). The trace holds,
for the T recorded states (state 0 = reset, state k after policy step k, ``dt`` apart):
the robot pose, the command chosen on each state, each person's position, action and
forecast, the policy's planned path (when it exposes ``planned_path``) and the contacts.

:func:`trace_json` is its plain JSON view (metres, radians; ``null`` where a person is not
visible); :func:`encode_trace` the compact one the HTML report embeds (centimetre- and
milliradian-quantised integers, little-endian, base64).
"""

from __future__ import annotations

import base64
import math
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from agents.experiments.sweep.cells import EpisodeTask
from thor_sim.data.vocab import ACTIONS, AGENT_CLASSES

MISSING: Final[int] = -32768
"""Quantised value of a missing sample (a person not visible) in :func:`encode_trace`."""
CM: Final[float] = 100.0
"""Positions are stored in centimetres."""
MILLI: Final[float] = 1000.0
"""Headings [rad] and commands ([-1, 1]) are stored in thousandths."""


@dataclass(frozen=True, eq=False)
class EpisodeTrace:
    """One re-simulated episode (T states, P people seen, F forecasts of horizon H).

    Attributes:
        dt: policy step [s].
        robot: (T, 3) x [m], y [m], heading [rad] of every state.
        commands: (T-1, 2) the action chosen on states 0..T-2 (the env's [-1, 1] units).
        people: (P,) recording row of each person visible at some state.
        people_positions: (T, P, 2) [m], NaN where the person is not visible.
        people_actions: (T, P) index into ``ACTIONS`` or -1 (no action).
        people_class: (P,) index into ``AGENT_CLASSES``.
        forecast_step: (F,) state at which each forecast was made.
        forecast_person: (F,) index into ``people``.
        forecast_positions: (F, H, 2) [m] predicted positions at states step+1..step+H.
        plan_offsets: (T,) the plan chosen on state k is
            ``plan_points[plan_offsets[k]:plan_offsets[k + 1]]`` (empty: no plan).
        plan_points: (N, 2) [m].
        contacts: one dict per contact: ``step``, ``time`` [s], ``kind`` (human /
            static), ``person`` (index into ``people``, -1 static), ``x``, ``y`` [m]
            (midway between robot and person where it began; the robot for static).
        goal: (2,) [m]; ``goal_radius``, ``robot_radius``, ``person_radius`` [m].
        layout: ``name``, ``bounds`` (xmin, ymin, xmax, ymax) [m], ``obstacles`` (list of
            polygons, lists of [x, y] [m]).
        metrics: the episode metrics the run gave (what episodes.jsonl records).
        recording, start_time: the recording replayed and its start time [s].
    """

    dt: float
    robot: np.ndarray
    commands: np.ndarray
    people: np.ndarray
    people_positions: np.ndarray
    people_actions: np.ndarray
    people_class: np.ndarray
    forecast_step: np.ndarray
    forecast_person: np.ndarray
    forecast_positions: np.ndarray
    plan_offsets: np.ndarray
    plan_points: np.ndarray
    contacts: tuple[dict[str, Any], ...]
    goal: np.ndarray
    goal_radius: float
    robot_radius: float
    person_radius: float
    layout: dict[str, Any]
    metrics: dict[str, Any]
    recording: str
    start_time: float

    @property
    def n_states(self) -> int:
        """T."""
        return len(self.robot)


class _StepRecorder:
    """The :data:`agents.episodes.PolicyStepHook` that keeps what :class:`EpisodeTrace`
    needs of each state (the rest comes from the env's episode log at the end)."""

    def __init__(self) -> None:
        self.env: Any = None
        self.poses: list[tuple[float, float, float]] = []
        self.commands: list[np.ndarray] = []
        self.plans: list[np.ndarray] = []

    def __call__(self, env: Any, policy: Any, step: int, action: np.ndarray) -> None:
        if step != len(self.poses):
            raise RuntimeError(f"trace hook: step {step} after {len(self.poses)} states")
        self.env = env
        x, y = env.robot.position.tolist()
        self.poses.append((x, y, float(env.robot.heading)))
        self.commands.append(np.array(action, dtype=np.float64))
        plan = getattr(policy, "planned_path", None)
        self.plans.append(np.zeros((0, 2)) if plan is None else np.array(plan, dtype=float))

    def trace(self, metrics: dict[str, Any]) -> EpisodeTrace:
        env = self.env
        if env is None:
            raise RuntimeError("trace hook: the episode took no step")
        log = env.episode_log(success=bool(metrics["success"]), timeout=bool(metrics["timeout"]))
        x, y = env.robot.position.tolist()
        robot = np.array([*self.poses, (x, y, float(env.robot.heading))])
        if len(robot) != log.n_steps:
            raise RuntimeError(f"trace: {len(robot)} poses for {log.n_steps} logged states")
        seen = np.flatnonzero(np.isfinite(log.people_positions[..., 0]).any(axis=0))
        column = np.full(log.n_people, -1, dtype=np.int64)
        column[seen] = np.arange(len(seen))
        fc = log.forecasts
        if fc is None:
            f_step = f_person = np.zeros(0, dtype=np.int64)
            f_pos = np.zeros((0, 12, 2))
        else:
            f_step, f_person, f_pos = fc.step, column[fc.person], fc.positions
        contacts = []
        for ev in log.collisions:
            at = ev.robot_position or tuple(robot[ev.step, :2])
            if ev.person_position is not None:
                at = tuple((np.add(at, ev.person_position) / 2.0).tolist())
            contacts.append(
                {
                    "step": ev.step,
                    "time": ev.time,
                    "kind": ev.kind,
                    "person": int(column[ev.person]) if ev.person >= 0 else -1,
                    "x": float(at[0]),
                    "y": float(at[1]),
                }
            )
        sizes = [len(p) for p in self.plans]
        layout = env.layout
        return EpisodeTrace(
            dt=log.dt,
            robot=robot,
            commands=np.array(self.commands).reshape(-1, 2),
            people=seen,
            people_positions=log.people_positions[:, seen],
            people_actions=log.people_actions[:, seen],
            people_class=log.people_agent_class[seen],
            forecast_step=np.asarray(f_step),
            forecast_person=np.asarray(f_person),
            forecast_positions=np.asarray(f_pos),
            plan_offsets=np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
            plan_points=np.concatenate(self.plans) if sum(sizes) else np.zeros((0, 2)),
            contacts=tuple(contacts),
            goal=np.asarray(log.goal, dtype=float),
            goal_radius=env.config.goal_radius,
            robot_radius=log.robot_radius,
            person_radius=log.people_radius,
            layout={
                "name": layout.name,
                "bounds": [float(v) for v in layout.bounds],
                "obstacles": [np.round(o.polygon, 3).tolist() for o in layout.obstacles],
            },
            metrics=metrics,
            recording=str(env.recording.name),
            start_time=float(env._t0),  # noqa: SLF001 - the start the env drew
        )


def trace_task(task: EpisodeTask) -> EpisodeTrace:
    """Re-run ``task`` exactly as a sweep runs it (:func:`agents.experiments.sweep.backends.run_task`'s
    call of :func:`agents.episodes.run_episode`) and trace it."""
    from agents.episodes import run_episode

    recorder = _StepRecorder()
    metrics = run_episode(
        task.env,
        task.policy_spec,
        task.seed,
        policy_params=dict(task.policy_params),
        on_step=recorder,
    )
    return recorder.trace(metrics)


def outcome_of(metrics: dict[str, Any] | None) -> str:
    """``collision`` (any contact), else ``success``, else ``timeout`` (time limit or end
    of the recording); ``error`` without metrics."""
    if not metrics:
        return "error"
    if metrics.get("collision"):
        return "collision"
    return "success" if metrics.get("success") else "timeout"


def _nan_to_none(value: Any) -> Any:
    if isinstance(value, list):
        return [_nan_to_none(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def trace_json(trace: EpisodeTrace) -> dict[str, Any]:
    """The trace as plain JSON (``thor-sim episode replay --out FILE.json``): per state
    ``t``, ``robot`` [x, y, heading], ``command`` (null on the last state), ``plan``
    (list of [x, y]), ``people`` (per person [x, y] or null, and the action name) and the
    forecasts made on that state; the contacts, the people's classes and the metrics."""
    from agents.episodes import _jsonable

    states = []
    by_step: dict[int, list[dict[str, Any]]] = {}
    for k, step in enumerate(trace.forecast_step.tolist()):
        by_step.setdefault(step, []).append(
            {
                "person": int(trace.forecast_person[k]),
                "positions": trace.forecast_positions[k].tolist(),
            }
        )
    for t in range(trace.n_states):
        lo, hi = trace.plan_offsets[t : t + 2] if t + 1 < len(trace.plan_offsets) else (0, 0)
        acts = trace.people_actions[t].tolist()
        states.append(
            {
                "t": round(t * trace.dt, 9),
                "robot": trace.robot[t].tolist(),
                "command": trace.commands[t].tolist() if t < len(trace.commands) else None,
                "plan": trace.plan_points[lo:hi].tolist(),
                "people": _nan_to_none(trace.people_positions[t].tolist()),
                "actions": [ACTIONS[a] if a >= 0 else None for a in acts],
                "forecasts": by_step.get(t, []),
            }
        )
    return _jsonable(
        {
            "dt": trace.dt,
            "recording": trace.recording,
            "start_time": trace.start_time,
            "goal": trace.goal.tolist(),
            "goal_radius": trace.goal_radius,
            "robot_radius": trace.robot_radius,
            "person_radius": trace.person_radius,
            "people": trace.people.tolist(),
            "people_class": [AGENT_CLASSES[c] for c in trace.people_class.tolist()],
            "layout": trace.layout,
            "states": states,
            "contacts": list(trace.contacts),
            "metrics": trace.metrics,
        }
    )


def pack(values: np.ndarray, scale: float) -> dict[str, Any]:
    """``values`` × ``scale`` rounded to int16 (int32 when out of range), NaN →
    :data:`MISSING`, as ``{"t": "i2"|"i4", "s": shape, "b": base64 little-endian}``."""
    arr = np.asarray(values, dtype=np.float64) * scale
    finite = np.isfinite(arr)
    q = np.where(finite, np.round(np.where(finite, arr, 0.0)), float(MISSING))
    big = bool(finite.any() and np.abs(q[finite]).max() >= 32767)
    dtype = np.dtype("<i4") if big else np.dtype("<i2")
    data = q.astype(dtype)
    return {
        "t": "i4" if big else "i2",
        "s": list(data.shape),
        "b": base64.b64encode(data.tobytes()).decode("ascii"),
    }


def unpack(packed: dict[str, Any], scale: float) -> np.ndarray:
    """The inverse of :func:`pack` (NaN where missing)."""
    dtype = np.dtype("<i4") if packed["t"] == "i4" else np.dtype("<i2")
    data = np.frombuffer(base64.b64decode(packed["b"]), dtype=dtype).reshape(packed["s"])
    out = data.astype(np.float64)
    out[data == MISSING] = np.nan
    return out / scale


def encode_trace(trace: EpisodeTrace, layout_id: str) -> dict[str, Any]:
    """The compact trace the HTML report embeds (positions in cm, headings and commands
    in thousandths; ``layout_id`` names the report's shared copy of the layout)."""
    return {
        "dt": trace.dt,
        "n": trace.n_states,
        "layout": layout_id,
        "robot_xy": pack(trace.robot[:, :2], CM),
        "robot_h": pack(trace.robot[:, 2], MILLI),
        "cmd": pack(trace.commands, MILLI),
        "people_xy": pack(trace.people_positions, CM),
        "people_act": pack(trace.people_actions, 1.0),
        "people_class": trace.people_class.tolist(),
        "fc_step": pack(trace.forecast_step, 1.0),
        "fc_person": pack(trace.forecast_person, 1.0),
        "fc_xy": pack(trace.forecast_positions, CM),
        "plan_off": trace.plan_offsets.tolist(),
        "plan_xy": pack(trace.plan_points, CM),
        "contacts": [
            {**c, "time": round(c["time"], 3), "x": round(c["x"], 2), "y": round(c["y"], 2)}
            for c in trace.contacts
        ],
        "goal": [round(float(v), 3) for v in trace.goal],
        "goal_r": trace.goal_radius,
        "robot_r": trace.robot_radius,
        "person_r": trace.person_radius,
    }


def metric_differences(metrics: dict[str, Any], record: dict[str, Any]) -> list[str]:
    """``name: recorded → re-run`` for every metric whose JSON value (what
    episodes.jsonl holds) differs from the record's; empty when they are identical. An
    episode label (``recording``) that a record written before labels existed lacks is
    not a difference."""
    import json

    from agents.episodes import json_line
    from thor_sim.metrics.registry import EPISODE_LABELS

    now = json.loads(json_line(metrics))
    was = record.get("metrics") or {}
    return [
        f"{k}: {was.get(k)!r} → {now.get(k)!r}"
        for k in sorted(set(now) | set(was))
        if now.get(k) != was.get(k) and (k in was or k not in EPISODE_LABELS)
    ]
