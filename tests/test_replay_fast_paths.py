"""The replay world's fast paths give exactly what their plain references give: the direct
space step, the vector views the body setters read, the substep measurements done once
per ``advance`` and the observation's fresh buffers."""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pytest

from envs.config import EnvConfig
from envs.warehouse_nav import WarehouseNavEnv
from thor_sim.world.replay import ReplayWorld
from thor_sim.world.space import step_space, vector_view


def _twin_space(on_begin: bool) -> tuple[pymunk.Space, pymunk.Body, list[str]]:
    """A wall, a ball driven into it and, with ``on_begin``, a begin handler that asks
    for work the step must do after Chipmunk's step: a removal, an add and a post-step
    callback."""
    space = pymunk.Space()
    space.gravity = (0.0, 0.0)
    wall = pymunk.Poly(space.static_body, [(1.0, -1.0), (2.0, -1.0), (2.0, 1.0), (1.0, 1.0)])
    wall.collision_type = 1
    space.add(wall)
    ball = pymunk.Body(1.0, math.inf)
    ball.position = (0.5, 0.0)
    ball.velocity = (3.0, 0.25)
    shape = pymunk.Circle(ball, 0.3)
    shape.collision_type = 2
    space.add(ball, shape)
    log: list[str] = []
    if on_begin:

        def begin(arbiter: pymunk.Arbiter, sp: pymunk.Space, data: object) -> None:
            if not log:
                extra = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
                sp.add(extra, pymunk.Circle(extra, 0.1))
                sp.remove(wall)
                sp.add_post_step_callback(lambda s, key: log.append(f"post {len(s.shapes)}"), "k")
            log.append("begin")

        space.on_collision(2, 1, begin=begin)
    return space, ball, log


@pytest.mark.parametrize("on_begin", [False, True])
def test_step_space_equals_space_step(on_begin: bool) -> None:
    plain, plain_ball, plain_log = _twin_space(on_begin)
    fast, fast_ball, fast_log = _twin_space(on_begin)
    for _ in range(30):
        plain.step(0.05)
        step_space(fast, 0.05)
        assert tuple(fast_ball.position) == tuple(plain_ball.position)
        assert tuple(fast_ball.velocity) == tuple(plain_ball.velocity)
        assert len(fast.shapes) == len(plain.shapes) and len(fast.bodies) == len(plain.bodies)
        assert not fast._locked and not fast._add_later and not fast._remove_later
    assert fast_log == plain_log
    if on_begin:  # the deferred work happened: the wall is gone, the extra body is in
        assert plain_log[:2] == ["begin", "post 2"]
        assert len(fast.shapes) == 2 and len(fast.bodies) == 2


def test_vector_views_hold_the_tuples_the_setters_took(box_room) -> None:
    from tests.test_replay import two_people

    world = ReplayWorld(box_room(), two_people())
    assert world._vectors is not None
    pos, vel = world._vectors
    index = world.index
    n_agents, n_steps = index.valid.shape
    for row in range(n_agents):
        for k in range(n_steps):
            got = (pos[row * n_steps + k].x, pos[row * n_steps + k].y)
            want = index.positions_py[k][row]
            assert np.array(got).tobytes() == np.array(want).tobytes()  # NaN included
            got = (vel[row * n_steps + k].x, vel[row * n_steps + k].y)
            assert got == index.segment_velocities_py[k][row]
    assert vector_view(np.zeros((3, 2), np.float32)) is None
    assert vector_view(np.zeros((2, 3))[:, :2]) is None  # not contiguous
    assert vector_view(np.zeros((3, 2))) is not None


def _episodes(
    immediate: bool,
    seeds: range,
    n_steps: int = 120,
    human_model: str = "replay",
    inline: bool = True,
) -> tuple[list, list]:
    """Every step's observation bytes, reward and contact count, and every episode's
    collisions and per-person minimum distances, with random mostly-forward actions
    (into people and walls); ``immediate``: each substep measured at its end (the
    reference) instead of once per ``advance`` (and before any change of the people);
    ``inline``: log people's substeps played inline (False: each through ``_substep``)."""
    config = EnvConfig(predictor="cvm", terminate_on_collision=False, human_model=human_model)
    env = WarehouseNavEnv(config=config)
    steps, episodes = [], []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        env.reset(seed=seed)
        for world in env._worlds.values():
            world._measure_now = immediate
            world._inline = inline
        for _ in range(n_steps):
            action = rng.uniform(-1.0, 1.0, 2).astype(np.float32)
            action[0] = abs(action[0])
            obs, reward, terminated, truncated, info = env.step(action)
            steps.append(
                (b"".join(v.tobytes() for v in obs.values()), reward, info["n_collisions"])
            )
            if terminated or truncated:
                break
        recorder = env.state.recorder
        episodes.append((tuple(recorder.collisions), np.array(recorder.min_distances).tobytes()))
    return steps, episodes


def test_measurements_once_per_advance_equal_per_substep_ones() -> None:
    seeds = range(2)  # seed 1 has a step with a person and a static contact
    deferred, immediate = _episodes(False, seeds), _episodes(True, seeds)
    assert deferred == immediate
    collisions = [c for episode in deferred[1] for c in episode[0]]
    assert {c.kind for c in collisions} == {"human", "static"}
    # Some step holds both kinds, so the order the log keeps them in is compared too.
    kinds: dict[tuple[int, int], set[str]] = {}
    for e, episode in enumerate(deferred[1]):
        for c in episode[0]:
            kinds.setdefault((e, c.step), set()).add(c.kind)
    assert any(len(v) == 2 for v in kinds.values())


def test_inline_substeps_equal_the_substep_loop() -> None:
    """Log people's substeps played inline give the episodes of ``_substep`` one by one:
    observations, rewards, contacts (both kinds, in order) and minimum distances."""
    seeds = range(3)
    inline = _episodes(False, seeds)
    assert inline == _episodes(False, seeds, inline=False)
    assert {c.kind for episode in inline[1] for c in episode[0]} == {"human", "static"}


def test_inline_substeps_equal_the_substep_loop_with_reactive_people() -> None:
    """Reactive people decide each sample inside the inline loop (and rewrite the tables
    the bodies read): the episodes equal those of ``_substep`` one by one, people who
    made room included."""
    seeds = range(3)
    inline = _episodes(False, seeds, human_model="reactive")
    assert inline == _episodes(False, seeds, human_model="reactive", inline=False)
    assert any(episode[0] for episode in inline[1])  # some contact is compared


def _reactive_world_inlines(monkeypatch: pytest.MonkeyPatch) -> tuple[int, int, int]:
    """(env steps, inline advances, ``_substep`` calls) of one reactive episode of up to
    30 steps."""
    calls = {"inline": 0, "substep": 0}
    advance_log, substep = ReplayWorld._advance_log, ReplayWorld._substep

    def counted_log(self, *args):
        calls["inline"] += 1
        return advance_log(self, *args)

    def counted_substep(self, *args):
        calls["substep"] += 1
        return substep(self, *args)

    monkeypatch.setattr(ReplayWorld, "_advance_log", counted_log)
    monkeypatch.setattr(ReplayWorld, "_substep", counted_substep)
    config = EnvConfig(predictor="cvm", human_model="reactive", terminate_on_collision=False)
    env = WarehouseNavEnv(config=config)
    env.reset(seed=0)
    calls["inline"] = calls["substep"] = 0  # the steps only
    n = 0
    while n < 30:
        n += 1
        *_, terminated, truncated, _ = env.step(np.array([0.5, 0.0], dtype=np.float32))
        if terminated or truncated:
            break
    return n, calls["inline"], calls["substep"]


def test_reactive_people_take_the_inline_loop(monkeypatch: pytest.MonkeyPatch) -> None:
    """With reactive people every advance runs the inline loop; its substeps stay inside
    one log segment, so none goes through ``_substep``."""
    n, inline, substeps = _reactive_world_inlines(monkeypatch)
    assert n > 10
    assert (inline, substeps) == (n, 0)


def _world_run(box_room, inline: bool, step: float) -> list:
    """A robot driven through ``two_people`` (person A walks along y = 1, B appears at
    0.8 s) with advances of ``step`` s at 0.1 s physics steps, past the log's end: every
    advance's robot state, contacts and minimum distances."""
    from tests.test_replay import two_people

    world = ReplayWorld(box_room(), two_people(), physics_dt=0.1)
    world._inline = inline
    world.add_robot(0.3, (2.2, 1.0), heading=math.pi)
    out = []
    for i in range(int(5.0 / step)):
        world.set_robot_velocity((-0.4 if i < 4 else 0.3, 0.35), 0.2)
        world.advance(step)
        out.append(
            (
                world.time,
                world.robot_kinematics(),
                world._present,
                world.pop_contacts(),
                world.pop_min_distances().tobytes(),
            )
        )
    return out


@pytest.mark.parametrize("step", [0.4, 0.25, 0.3])
def test_inline_substeps_equal_the_substep_loop_across_samples(box_room, step: float) -> None:
    """Advances whose substeps cross the log's samples (0.25 s, 0.3 s against a 0.4 s
    grid) and run past its end: the inline loop hands those substeps to ``_substep`` and
    gives the same robot, people, contacts and distances."""
    inline = _world_run(box_room, True, step)
    assert inline == _world_run(box_room, False, step)
    assert any(contacts for *_, contacts, _ in inline)  # a contact is compared
    assert inline[-1][2] == ()  # past the end: nobody


def test_deferred_measurements_equal_per_substep_ones_with_reactive_people() -> None:
    """Reactive people rewrite the tables as the robot comes near: the deferred
    measurements are flushed before each change, so they equal the per-substep ones."""
    seeds = range(3)
    deferred = _episodes(False, seeds, human_model="reactive")
    immediate = _episodes(True, seeds, human_model="reactive")
    assert deferred == immediate
    assert any(episode[0] for episode in deferred[1])  # some contact is compared


def test_a_returned_observation_does_not_change_after_later_steps() -> None:
    env = WarehouseNavEnv(config=EnvConfig(predictor="cvm", terminate_on_collision=False))
    obs, _ = env.reset(seed=3)
    kept = [(obs, {k: v.copy() for k, v in obs.items()})]
    for _ in range(5):
        obs, *_ = env.step(np.array([0.8, 0.2], dtype=np.float32))
        kept.append((obs, {k: v.copy() for k, v in obs.items()}))
    for returned, copy in kept:
        for name, value in returned.items():
            assert value.tobytes() == copy[name].tobytes(), name
    assert not np.shares_memory(kept[0][0]["forecast"], kept[1][0]["forecast"])


def test_array_actions_take_the_values_of_the_general_path() -> None:
    from envs.robot import check_action

    rng = np.random.default_rng(0)
    for dtype in (np.float32, np.float64):
        for a in rng.uniform(-2.0, 2.0, (200, 2)).astype(dtype):
            fast = check_action(a)
            general = check_action(a.tolist())  # a list: through np.asarray
            assert fast == general and all(type(v) is float for v in fast)
        with pytest.raises(ValueError, match=r"action must be finite, got \[nan, 0.5\]"):
            check_action(np.array([np.nan, 0.5], dtype=dtype))
    with pytest.raises(ValueError, match=r"shape \(2,\), got \(3,\)"):
        check_action(np.zeros(3, dtype=np.float32))
