"""The compiled observation builder gives exactly what the plain-Python one gave."""

from __future__ import annotations

import math

import numpy as np
import pytest

from envs.observation import N_ACTIONS, N_CLASSES, ObservationSchema, RobotObservation
from predictors import Forecast

K, R, H = 4, 8, 12


def _reference(schema, low, high, robot, goal, people, forecast, forecast_rows, ranges):
    """The observation as the plain-Python builder (this round's predecessor) made it."""
    entries = schema.entries()
    slices, offset = {}, 0
    for name, (_, _, shape) in entries.items():
        slices[name] = (offset, offset + math.prod(shape))
        offset += math.prod(shape)
    buf = np.zeros(offset, np.float32)
    view = {n: buf[a:b].reshape(entries[n][2]) for n, (a, b) in slices.items()}
    pos, heading, velocity, turn_rate = robot
    c, s = math.cos(heading), math.sin(heading)
    px, py = pos.tolist()
    gx, gy = goal[0] - px, goal[1] - py
    vx, vy = velocity.tolist()
    view["robot"][:] = [
        gx * c + gy * s,
        gx * -s + gy * c,
        vx * c + vy * s,
        vx * -s + vy * c,
        turn_rate,
    ]
    d2 = [(x - px) * (x - px) + (y - py) * (y - py) for _, x, y, _, _, _, _ in people]
    order = sorted(range(len(people)), key=d2.__getitem__)[:K]
    rows = []
    for i, j in enumerate(order):
        row, x, y, pvx, pvy, cls, act = people[j]
        rows.append(row)
        dx, dy = x - px, y - py
        view["people_position"][i] = (dx * c + dy * s, dx * -s + dy * c)
        view["people_velocity"][i] = (pvx * c + pvy * s, pvx * -s + pvy * c)
        view["people_class"][i, cls] = 1.0
        if act >= 0:
            view["people_action"][i, act] = 1.0
        view["people_mask"][i] = 1.0
    finite = None
    if forecast is not None and len(forecast_rows):
        finite = np.isfinite(forecast.positions).all(axis=(1, 2))
        slot_of = {row: i for i, row in enumerate(rows)}
        for j, row in enumerate(forecast_rows.tolist()):
            slot = slot_of.get(row)
            if slot is None:
                continue
            if not finite[j]:  # no trajectory: the row's action probabilities only
                if forecast.action_probs is not None:
                    view["forecast_action_probs"][slot] = forecast.action_probs[j]
                continue
            for t in range(H):
                dx, dy = forecast.positions[j, t] - pos
                view["forecast"][slot, t] = (dx * c + dy * s, dx * -s + dy * c)
            view["forecast_mask"][slot] = 1.0
            if forecast.action_probs is not None:
                view["forecast_action_probs"][slot] = forecast.action_probs[j]
    view["ranges"][:] = ranges
    view["pose"][:] = (px, py, (heading + math.pi) % (2 * math.pi) - math.pi)
    return np.minimum(np.maximum(buf, low), high), np.array(d2), finite


def _scene(rng, n_people, n_forecasts, probs, nan_rows, far):
    people = [
        (
            int(r),
            *map(float, rng.uniform(-6, 6, 2) * (20 if far and r == 0 else 1)),
            *map(float, rng.uniform(-2, 2, 2)),
            int(rng.integers(N_CLASSES)),
            int(rng.integers(-1, N_ACTIONS)),
        )
        for r in rng.permutation(30)[:n_people]
    ]
    rows = np.array([p[0] for p in people[:n_forecasts]], dtype=np.int64)
    positions = rng.uniform(-8, 8, (len(rows), H, 2))
    positions[nan_rows[: len(rows)], 3] = np.nan
    action_probs = rng.dirichlet(np.ones(N_ACTIONS), (len(rows), H)) if probs else None
    robot = (rng.uniform(-3, 3, 2), float(rng.uniform(-7, 7)), rng.uniform(-1, 1, 2), 0.3)
    return people, robot, Forecast(positions, action_probs), rows


@pytest.mark.parametrize("seed", range(40))
def test_compiled_builder_equals_the_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    schema = ObservationSchema(K, R, 5.0)
    builder = RobotObservation(schema)
    n_people = int(rng.integers(0, 9))
    people, robot, forecast, rows = _scene(
        rng,
        n_people,
        int(rng.integers(0, n_people + 1)),
        bool(seed % 2),
        rng.random(9) < 0.3,
        far=seed % 3 == 0,
    )
    if seed % 7 == 0:  # two people at the same distance: the earlier one comes first
        people.append((40, *people[0][1:]) if people else (40, 1.0, 1.0, 0.0, 0.0, 0, -1))
    ranges = rng.uniform(0, 6, R)  # above the 5 m bound: clipped
    goal = rng.uniform(-60, 60, 2)  # far goals are clipped too
    use = forecast if len(rows) or seed % 5 else None
    obs, observed = builder.observe(None, None, 0, robot, goal, use, rows, ranges, people)
    flat = np.concatenate([obs[name] for name in schema.entries()])
    low = np.concatenate(
        [np.full(math.prod(sh), lo, np.float32) for lo, _, sh in schema.entries().values()]
    )
    high = np.concatenate(
        [np.full(math.prod(sh), hi, np.float32) for _, hi, sh in schema.entries().values()]
    )
    expected, d2, finite = _reference(schema, low, high, robot, goal, people, use, rows, ranges)
    assert flat.dtype == np.float32 and np.array_equal(flat, expected)
    assert np.array_equal(observed.people_d2, d2)
    if finite is None:
        assert observed.finite is None and observed.forecast_world is None
    else:
        assert np.array_equal(observed.finite, finite)
        if finite.any():
            assert np.array_equal(observed.forecast_world, forecast.positions[finite])
    # Fresh arrays every call: the next observation does not overwrite this one.
    again, _ = builder.observe(None, None, 0, robot, goal * 0, use, rows, ranges, people)
    assert np.array_equal(np.concatenate([obs[n] for n in schema.entries()]), expected)
