"""The replay's clock against its samples: time reached by accumulated 0.4 s steps.

The replay world advances its clock by adding the step duration, so after k steps it sits
at the floating-point sum of k additions of 0.4 s, which is one ulp or so below (or above)
the recording's sample time ``round(0.4 k, 6)`` at many k. The sample lookup must still
treat those clock values as *on* the sample: a person whose track starts on that sample
is present then (at the logged position), and one whose track ends on it is still present.
"""

from __future__ import annotations

import numpy as np
import pytest

from envs.warehouse_nav import WarehouseNavEnv
from thor_sim.data.model import Recording
from thor_sim.data.vocab import ACTION_INDEX, AGENT_CLASS_INDEX, NO_ACTION
from thor_sim.world.index import recording_index
from thor_sim.world.replay import ReplayWorld

DT = 0.4
N = 16  # samples, 0 … 6 s
TIMES = np.round(DT * np.arange(N), 6)  # how the loaders build a recording's clock


def accumulated(k: int) -> float:
    """The clock after ``k`` additions of 0.4 s to 0.0."""
    t = 0.0
    for _ in range(k):
        t += DT
    return t


def first_k(below: bool) -> int:
    """The first step count whose accumulated clock is below (or above) its sample time."""
    for k in range(1, N):
        t = accumulated(k)
        if (t < TIMES[k]) if below else (t > TIMES[k]):
            return k
    raise AssertionError("no such step count")


K_START = first_k(below=True)  # the late walker's first sample
K_END = first_k(below=False)  # the early walker's last sample


def test_the_accumulated_clock_misses_the_samples() -> None:
    # The premise of this file: the sums really do land off the sample times.
    assert (K_START, K_END) == (8, 3)
    assert accumulated(K_START) == np.nextafter(TIMES[K_START], 0.0)  # one ulp below 3.2
    assert accumulated(K_START) < TIMES[K_START]
    assert accumulated(K_END) == np.nextafter(TIMES[K_END], 10.0)  # one ulp above 1.2
    assert accumulated(K_END) > TIMES[K_END]


def walkers(robot_side: bool = False) -> Recording:
    """Row 0 ("late") walks +x at 1 m/s along y = 6, tracked from sample ``K_START`` on;
    row 1 ("early") walks -x at 1 m/s along y = 2, tracked up to sample ``K_END``.

    With ``robot_side`` the walkers are placed for the env test around a robot standing at
    (5, 4): the late one starts 1 m above it and walks away (+y), the early one ends 1 m
    below it, walking towards it (+y)."""
    pos = np.full((2, N, 2), np.nan)
    valid = np.zeros((2, N), dtype=bool)
    valid[0, K_START:] = True
    valid[1, : K_END + 1] = True
    late = TIMES[K_START:] - TIMES[K_START]
    early = TIMES[: K_END + 1] - TIMES[K_END]  # <= 0, 0 on the last sample
    if robot_side:
        pos[0, K_START:] = np.stack([np.full_like(late, 5.0), 5.0 + late], axis=1)
        pos[1, : K_END + 1] = np.stack([np.full_like(early, 5.0), 3.0 + early], axis=1)
    else:
        pos[0, K_START:] = np.stack([1.0 + late, np.full_like(late, 6.0)], axis=1)
        pos[1, : K_END + 1] = np.stack([5.0 - (early - early[0]), np.full_like(early, 2.0)], 1)
    actions = np.where(valid, ACTION_INDEX["Walk"], NO_ACTION)
    return Recording(
        name="clock",
        scenario="Scenario_test",
        source="<test>",
        times=TIMES.copy(),
        ag_ids=("late", "early"),
        agent_class=np.array([AGENT_CLASS_INDEX["Visitors-Alone"]] * 2),
        positions=pos,
        valid=valid,
        actions=actions,
    )


@pytest.mark.parametrize("physics_dt", [0.1, 0.4 / 6, 0.4])
def test_people_at_every_step_end_are_the_logged_ones(box_room, physics_dt: float) -> None:
    rec = walkers()
    world = ReplayWorld(box_room(), rec, physics_dt=physics_dt)
    world.reset(0.0)
    for k in range(1, N):
        world.advance(DT)
        assert abs(world.time - TIMES[k]) < 1e-12
        if physics_dt != 0.4 / 6:  # 4 or 1 equal substeps: the clock is the plain sum
            assert world.time == accumulated(k)
        state = world.people_state()
        expected = np.flatnonzero(rec.valid[:, k])
        assert state.index.tolist() == expected.tolist(), f"step {k}"
        np.testing.assert_array_equal(state.positions, rec.positions[expected, k])
        in_space = [row for row in range(2) if world._bodies[row] in world.space.bodies]
        assert in_space == expected.tolist(), f"step {k}: person bodies in the space"
    # The two step ends this file is about, spelled out.
    world.reset(0.0)
    for _ in range(K_END):
        world.advance(DT)
    assert world.people_state().index.tolist() == [1]  # the early walker's last sample
    np.testing.assert_array_equal(world.people_state().positions, rec.positions[[1], K_END])
    assert world.people_state().positions[0] == pytest.approx([3.8, 2.0], abs=1e-12)
    for _ in range(K_START - K_END):
        world.advance(DT)
    state = world.people_state()
    assert state.index.tolist() == [0]  # the late walker's first sample
    np.testing.assert_array_equal(state.positions, [[1.0, 6.0]])
    assert tuple(world._bodies[0].position) == (1.0, 6.0)  # placed exactly on the log


def test_index_interpolation_at_accumulated_times() -> None:
    rec = walkers()
    clock = np.array([accumulated(k) for k in range(N)])
    positions, valid, floor = recording_index(rec).interpolate(np.array([0, 1]), clock)
    np.testing.assert_array_equal(floor, np.arange(N))
    np.testing.assert_array_equal(valid, rec.valid)
    np.testing.assert_array_equal(positions[valid], rec.positions[rec.valid])


def test_env_min_distance_sees_people_on_their_first_and_last_sample(box_room) -> None:
    """A standing robot at (5, 4); the late walker appears 1 m above it at 3.2 s and walks
    away, the early walker arrives 1 m below it at 1.2 s and vanishes. Both closest
    approaches happen exactly on a step end the accumulated clock reaches off-sample: the
    minimum surface distance is 1 m - 0.3 m - 0.27 m (it is 0.1 m larger when either
    sample is missed)."""
    env = WarehouseNavEnv(
        scene_layout=box_room(),
        scene_recordings=[walkers(robot_side=True)],
        predictor="none",
        time_limit=20.0,
    )
    env.reset(
        seed=0,
        options={
            "recording": "clock",
            "start_time": 0.0,
            "robot_start": (5.0, 4.0, 0.0),
            "goal": (1.0, 9.0),
        },
    )
    for _ in range(N - 2):
        env.step(np.zeros(2))
    mins = np.asarray(env.episode_log(success=False, timeout=True).people_min_distances)
    surface = 1.0 - 0.3 - 0.27
    late, early = mins[:, 0], mins[:, 1]
    # Seen exactly where the log has them: states K_START… and …K_END.
    np.testing.assert_array_equal(np.isfinite(late), np.arange(N - 1) >= K_START)
    np.testing.assert_array_equal(np.isfinite(early), np.arange(N - 1) <= K_END)
    assert late[K_START] == pytest.approx(surface, abs=1e-12)
    assert early[K_END] == pytest.approx(surface, abs=1e-12)
    assert np.nanmin(late) == late[K_START] and np.nanmin(early) == early[K_END]
    metrics = env.episode_metrics(success=False, timeout=True)
    assert metrics["min_distance_to_human"] == pytest.approx(surface, abs=1e-12)
