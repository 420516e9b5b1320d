"""Progress for every phase: the phase API, the rich renderer on a captured stream, a
sweep's phases (preflight, episodes, statistics, plots, gif) and the training ETA."""

from __future__ import annotations

import io
import json
import re

import pytest
import yaml
from rich.console import Console
from typer.testing import CliRunner

import agents.experiments.report as report_mod
import agents.experiments.sweep.backends as backends_mod
from agents.training.progress import TrainingEta, TrainingProgress, rolling_means, training_plan
from thor_sim.progress import (
    Phase,
    RichProgress,
    current_sink,
    format_fields,
    format_seconds,
    phase,
    reporting,
)

SWEEP_PHASES = ("preflight", "episodes", "statistics", "plots", "gif")
"""A sweep's phases in order; the report's HTML phases (agents.experiments.report_html) follow."""


class RecordingSink:
    """Every event, in order: (kind, name, total or completed, fields)."""

    def __init__(self) -> None:
        self.events: list[tuple[str, str, float | None, dict]] = []

    def start(self, name, total, fields):
        self.events.append(("start", name, total, dict(fields)))

    def update(self, name, completed, fields):
        self.events.append(("update", name, completed, dict(fields)))

    def finish(self, name):
        self.events.append(("finish", name, None, {}))

    def started(self) -> list[str]:
        return [name for kind, name, _, _ in self.events if kind == "start"]

    def last(self, name: str) -> tuple[float | None, dict]:
        """The last completed count of ``name`` and its fields merged over all events."""
        completed, fields = None, {}
        for kind, n, value, f in self.events:
            if n == name:
                fields.update(f)
                if kind == "update":
                    completed = value
        return completed, fields


def bar_names(text: str) -> list[str]:
    """The phase names of the bar lines of ``text`` (a name, then the bar)."""
    return re.findall(r"^([a-z][a-z ]*?) +[━╺╸]", text, flags=re.MULTILINE)


def captured_rich(width: int = 160) -> tuple[RichProgress, io.StringIO]:
    stream = io.StringIO()
    return RichProgress(Console(file=stream, width=width)), stream


# --- the phase API --------------------------------------------------------------------


def test_phases_go_to_the_installed_sink_and_nowhere_without_one():
    sink = RecordingSink()
    assert current_sink() is None
    phase("nobody listens").advance()  # no sink: nothing happens, nothing fails
    with reporting(sink):
        assert current_sink() is sink
        with phase("plots", total=3) as plots:
            plots.advance()
            plots.advance(2, note="x")
        step = phase("gif")
        step.done()
        step.done()  # a second done() reports nothing
        with reporting(None):  # silenced inside
            phase("hidden").advance()
    assert current_sink() is None
    assert sink.events == [
        ("start", "plots", 3, {}),
        ("update", "plots", 1, {}),
        ("update", "plots", 3, {"note": "x"}),
        ("finish", "plots", None, {}),
        ("start", "gif", None, {}),
        ("finish", "gif", None, {}),
    ]
    assert isinstance(plots, Phase) and plots.completed == 3


def test_field_and_time_formatting():
    assert format_seconds(0) == "0:00:00"
    assert format_seconds(61.2) == "0:01:02"  # rounded up
    assert format_seconds(3725) == "1:02:05"
    assert format_seconds(-3) == "0:00:00"
    assert format_seconds(61.9, up=False) == "0:01:01"  # elapsed: rounded down
    fields = {"return": 1.234, "success": 0.5, "last_return": None, "errors": 2, "eta": 9.0}
    assert format_fields(fields) == "return 1.23  success 0.50  errors 2"
    assert format_fields({"last_return": -7.0, "eta_floor": True}) == "last return -7.00"


def test_rich_progress_prints_each_phase_with_its_fields_and_eta():
    rich, stream = captured_rich()
    with reporting(rich):
        with phase("preflight"):
            pass
        with phase("episodes", total=4, errors=0) as episodes:
            for i in range(4):
                episodes.advance(errors=i // 2)
        training = phase("training", total=100, eta=None, eta_floor=True)
        training.update(completed=40, eta=83.0, eta_floor=True, success=0.25)
        # not finished: the (non-terminal) console shows it at the end of the phase
        training.done()
        with phase("frames", total=76) as frames:
            frames.advance(32)
            frames.update(total=32)  # the work turned out smaller
    text = stream.getvalue()
    lines = [line for line in text.splitlines() if line.strip()]
    assert lines[0] == "preflight ..."
    assert lines[1].startswith("preflight ")
    assert lines[2] == "episodes (4 to do) ..."
    assert re.match(r"episodes .* 4/4 0:00:00 +errors 1$", lines[3])
    assert lines[4] == "training (100 to do) ..."
    assert re.match(r"training .* 40/100 0:00:00 +success 0.25$", lines[5]), lines[5]
    assert re.match(r"frames .* 32/32 0:00:00 *$", lines[7]), lines[7]


def test_a_phase_ended_by_an_error_is_not_drawn_as_finished():
    """A preflight that raises used to end with a full bar; it prints only its start line
    (off a terminal) and its bar is gone, so the error line that follows is the last."""
    rich, stream = captured_rich()
    with reporting(rich), pytest.raises(ValueError), phase("preflight"):
        raise ValueError("bad sweep")
    assert [line for line in stream.getvalue().splitlines() if line.strip()] == ["preflight ..."]
    assert rich._progress.tasks == []


def test_rich_progress_on_a_terminal_shows_the_eta_field_and_its_floor():
    stream = io.StringIO()
    rich = RichProgress(Console(file=stream, width=160, force_terminal=True))
    with reporting(rich):
        training = phase("training", total=100, eta=None, eta_floor=True)
        rich._progress.refresh()
        unknown = stream.getvalue()
        training.update(completed=40, eta=83.0, eta_floor=True)
        rich._progress.refresh()
        floor = stream.getvalue()[len(unknown) :]
        training.update(eta=3725.0, eta_floor=False)
        rich._progress.refresh()
        exact = stream.getvalue()[len(unknown) + len(floor) :]
    assert "ETA ?" in unknown
    assert "ETA >0:01:23" in floor
    assert "ETA 1:02:05" in exact and ">1:02:05" not in exact


# --- a sweep --------------------------------------------------------------------------

SWEEP = {
    "predictors": ["none", "cvm"],
    "policies": ["goal-seeker"],
    "n_episodes": 3,
    "seed": 10,
    "env": {"time_limit": 8.0},
    "gif": {"predictor": "cvm", "policy": "goal-seeker", "episode": 0},
}


def fake_episode(env_config, policy_spec, seed, episode_options=None, *, policy_params=None):
    return {
        "collision": seed % 2 == 0,
        "success": seed % 2 == 1,
        "min_distance_to_human": seed / 10,
        "ade": None if env_config.predictor == "none" else 0.5,
        "episode_return": 1.0,
    }


@pytest.fixture
def fake_sweep(tmp_path, monkeypatch):
    """A sweep file whose episodes are fake and whose GIF is a stand-in (the phases run
    as in a real sweep; preflight and plots are real)."""
    monkeypatch.setattr(backends_mod, "run_episode", fake_episode)
    monkeypatch.setattr(report_mod, "_write_gif", lambda result: "gif stand-in")
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(SWEEP))
    return path


def test_a_sweep_shows_every_phase_in_order_on_a_captured_stream(tmp_path, fake_sweep):
    from agents.experiments.report import write_report
    from agents.experiments.sweep import load_sweep, run_sweep

    rich, stream = captured_rich()
    sink = RecordingSink()

    class Both:  # what the user sees and what was reported
        def start(self, *a):
            sink.start(*a), rich.start(*a)

        def update(self, *a):
            sink.update(*a), rich.update(*a)

        def finish(self, *a):
            sink.finish(*a), rich.finish(*a)

    with reporting(Both()):
        result = run_sweep(load_sweep(fake_sweep), tmp_path / "out")
        write_report(result)
    started = sink.started()
    assert tuple(started[: len(SWEEP_PHASES)]) == SWEEP_PHASES
    assert [n for kind, n, _, _ in sink.events if kind == "finish"] == started  # all end
    assert sink.last("episodes") == (6, {"errors": 0})
    assert sink.last("statistics")[0] == 3 and sink.last("plots")[0] == 3
    assert bar_names(stream.getvalue()) == started
    assert re.search(r"episodes .* 6/6 .*errors 0", stream.getvalue())
    # progress=False reports nothing even with a sink installed
    quiet = RecordingSink()
    with reporting(quiet):
        run_sweep(load_sweep(fake_sweep), tmp_path / "quiet", progress=False)
    assert quiet.events == []


def test_evaluate_cli_phases_on_stderr_and_json_stays_one_object(tmp_path, fake_sweep):
    from thor_sim.cli.main import app

    out = tmp_path / "out"
    shown = CliRunner().invoke(app, ["evaluate", str(fake_sweep), "--out", str(out)])
    assert shown.exit_code == 0, shown.output
    assert tuple(bar_names(shown.stderr)[: len(SWEEP_PHASES)]) == SWEEP_PHASES
    assert bar_names(shown.stdout) == [] and "preflight" not in shown.stdout
    quiet = CliRunner().invoke(
        app, ["evaluate", str(fake_sweep), "--out", str(tmp_path / "j"), "--json"]
    )
    assert quiet.exit_code == 0, quiet.output
    assert json.loads(quiet.stdout)["n_run"] == 6  # the whole of stdout: one JSON object
    assert bar_names(quiet.stderr) == [] and "preflight" not in quiet.stderr


# --- training -------------------------------------------------------------------------


def test_training_plan_counts_whole_rollouts_and_evaluations():
    # 40 steps of 2 envs x 5: 4 rollouts of 10; eval every 20 // 2 = 10 vector steps
    # of 4 x 5 = 20: 2 evaluations
    plan = training_plan(40, n_envs=2, n_steps=5, eval_freq=20)
    assert (plan.steps_per_rollout, plan.n_rollouts, plan.n_evaluations) == (10, 4, 2)
    assert plan.total_steps == 40
    # 100k steps of 8 x 256: ceil(100000 / 2048) = 49 rollouts = 100 352 steps;
    # 49 x 256 = 12 544 vector steps, eval every 20000 // 8 = 2500: 5 evaluations
    plan = training_plan(100_000, n_envs=8, n_steps=256, eval_freq=20_000)
    assert (plan.n_rollouts, plan.total_steps, plan.n_evaluations) == (49, 100_352, 5)
    assert training_plan(512, 4, 64, 0).n_evaluations == 0


def test_training_eta_counts_updates_and_evaluations_from_the_first_measurement():
    """Fake clock, 4 rollouts of 10 steps at 1 s/step, updates of 4 s, evaluations of
    6 s (the second rollout's last step evaluates): the hand-computed ETAs."""
    eta = TrainingEta(training_plan(40, n_envs=2, n_steps=5, eval_freq=20))
    assert eta.eta(0.0) == (None, True)  # nothing timed yet
    eta.rollout_start(0.0)
    eta.set_steps(4)
    assert eta.eta(4.0) == (36.0, True)  # 36 steps x 1 s; updates, evaluations untimed
    eta.set_steps(10)
    eta.rollout_end(10.0)
    assert eta.eta(10.0) == (30.0, True)  # a lower bound: no update timed yet
    assert eta.rollout_start(14.0)  # the first update took 4 s
    # 30 steps x 1 s + 3 updates x 4 s; evaluations still untimed
    assert eta.eta(14.0) == (42.0, True)
    eta.set_steps(20)
    eta.evaluation_start(24.0)
    assert eta.eta(27.0) == (20.0 + 3 * 4.0, True)  # the evaluation under way is untimed
    eta.evaluation_end(30.0)
    eta.rollout_end(30.0)
    # 20 steps x (20 s / 20 steps) + the update just begun (4 s) + 2 x 4 s + 1 evaluation
    # x 6 s: every kind timed, no longer a lower bound
    assert eta.eta(30.0) == (38.0, False)
    assert eta.eta(32.0) == (36.0, False)  # 2 s into the update: 2 s of it left
    assert eta.eta(40.0) == (34.0, False)  # over its mean: 0 s of it left, never negative
    eta.rollout_start(40.0)  # that update took 10 s: mean (4 + 10) / 2 = 7 s
    assert eta.eta(40.0) == (20.0 + 2 * 7.0 + 6.0, False)
    eta.set_steps(30)
    eta.rollout_end(50.0)  # rollout 3: 10 steps in 10 s
    eta.rollout_start(57.0)  # update 3: 7 s, mean (4 + 10 + 7) / 3 = 7 s
    eta.set_steps(40)
    eta.evaluation_start(67.0)  # the last rollout's last step evaluates
    eta.evaluation_end(73.0)
    eta.rollout_end(73.0)
    assert eta.eta(73.0) == (7.0, False)  # only the last update (mean 7 s) is left
    assert eta.training_end(80.0)
    assert eta.n_updates == 4 and eta.n_evaluations == 2
    assert eta.eta(80.0) == (0.0, False)


class FakeCurves:
    def __init__(self) -> None:
        self.rows: list[tuple[int, float, float, float]] = []


def test_training_progress_callback_reports_the_eta_and_rolling_fields():
    """The SB3 callback driven by hand with a fake clock: the training bar's fields."""
    now = [0.0]
    curves = FakeCurves()
    plan = training_plan(40, n_envs=2, n_steps=5, eval_freq=20)
    progress = TrainingProgress(plan, curves, window=2, clock=lambda: now[0], refresh=0.0)
    sink = RecordingSink()
    with reporting(sink):
        progress._on_training_start()
        progress._on_rollout_start()
        for step in range(1, 6):
            now[0] = 2.0 * step  # 1 s per env step (2 envs)
            progress.num_timesteps = 2 * step
            progress._on_step()
        curves.rows += [(6, 3.0, 1.0, 0.0), (8, -1.0, 0.0, 1.0), (10, 5.0, 1.0, 0.0)]
        progress._on_rollout_end()
        assert sink.last("training") == (
            10,
            {"eta": 30.0, "eta_floor": True, "return": 2.0, "success": 0.5, "collision": 0.5},
        )
        now[0] = 14.0
        progress._on_rollout_start()
        assert sink.last("updates")[0] == 1 and sink.last("rollouts")[0] == 1
        now[0] = 24.0
        progress.evaluation_start(20, 10)
        assert sink.last("evaluation")[1]["episode"] == "0/10"
        progress.evaluation_episode(3, 10)
        assert sink.last("evaluation")[1]["episode"] == "3/10"
        now[0] = 30.0
        progress.evaluation_end(7.5)
        assert sink.last("evaluation") == (1, {"episode": None, "last_return": 7.5})
        progress._on_rollout_end()
        completed, fields = sink.last("training")
        assert completed == 20 and (fields["eta"], fields["eta_floor"]) == (38.0, False)
        progress._on_training_end()
    assert [name for kind, name, _, _ in sink.events if kind == "finish"] == [
        "training",
        "rollouts",
        "updates",
        "evaluation",
    ]


def test_rolling_means_of_the_last_window_episodes():
    assert rolling_means([], 100) == {"return": None, "success": None, "collision": None}
    rows = [(1, 10.0, 0.0, 1.0), (2, 2.0, 1.0, 0.0), (3, 4.0, 1.0, 1.0)]
    assert rolling_means(rows, 2) == {"return": 3.0, "success": 1.0, "collision": 0.5}
    assert rolling_means(rows, 100) == pytest.approx(
        {"return": 16 / 3, "success": 2 / 3, "collision": 2 / 3}
    )


def test_a_tiny_training_shows_its_phases_and_rolling_fields_and_keeps_its_weights(tmp_path):
    """512 steps of 4 envs x 64 (2 rollouts), evaluations every 256 steps (2): the
    phases on a captured stream, the final rolling fields are curves.csv's last episodes'
    means, and the weights equal those of a run that shows nothing."""
    import csv

    import numpy as np
    import torch
    from policy_files import tiny_train_config

    from agents.registry import get_policy
    from agents.training.train import train_policy

    rich, stream = captured_rich()
    sink = RecordingSink()

    class Both:
        def start(self, *a):
            sink.start(*a), rich.start(*a)

        def update(self, *a):
            sink.update(*a), rich.update(*a)

        def finish(self, *a):
            sink.finish(*a), rich.finish(*a)

    def config(name):
        return tiny_train_config(tmp_path / name, timesteps=512, eval_freq=256, eval_episodes=2)

    with reporting(Both()):
        train_policy(config("shown"))
    with reporting(None):
        train_policy(config("quiet"))
    started = sink.started()
    assert started == ["setup", "training", "rollouts", "updates", "evaluation", "saving"]
    assert sink.last("rollouts")[0] == 2 and sink.last("updates")[0] == 2
    completed, fields = sink.last("evaluation")
    evaluations = np.load(tmp_path / "shown" / "eval" / "evaluations.npz")
    assert completed == 2 == len(evaluations["timesteps"])
    assert fields["last_return"] == pytest.approx(float(evaluations["results"][-1].mean()))
    with (tmp_path / "shown" / "curves.csv").open() as f:
        rows = [tuple(map(float, r.values())) for r in csv.DictReader(f)]
    assert rows  # tiny episodes finish within 512 steps
    completed, fields = sink.last("training")
    assert completed == 512 and fields["eta"] == 0.0 and fields["eta_floor"] is False
    assert {k: fields[k] for k in ("return", "success", "collision")} == pytest.approx(
        rolling_means(rows, 100)
    )
    text = stream.getvalue()
    assert bar_names(text) == started
    line = next(line for line in text.splitlines() if re.match("training +━", line))
    assert re.search(r" 512/512 .*return -?\d+\.\d\d  success \d\.\d\d  collision \d\.\d\d$", line)
    weights = [
        [p.detach().clone() for p in get_policy(tmp_path / name).policy.parameters()]
        for name in ("shown", "quiet")
    ]
    assert all(torch.equal(a, b) for a, b in zip(*weights, strict=True))


def test_policy_eval_shows_its_episodes_on_stderr_and_json_stays_one_object():
    from thor_sim.cli.main import app

    args = ["policy", "eval", "--policy", "goal-seeker", "--episodes", "2"]
    args += ["--env", "time_limit=4.0", "--env", "n_people=1"]
    shown = CliRunner().invoke(app, args)
    assert shown.exit_code == 0, shown.output
    assert bar_names(shown.stderr) == ["episodes"]
    assert re.search(r"episodes .* 2/2 ", shown.stderr)
    assert bar_names(shown.stdout) == []
    quiet = CliRunner().invoke(app, [*args, "--json"])
    assert quiet.exit_code == 0, quiet.output
    assert json.loads(quiet.stdout)["n_episodes"] == 2 and bar_names(quiet.stderr) == []


def test_rendering_an_episode_reports_its_frames_then_the_encoding(tmp_path):
    """The GIF phase's work: one frame after the reset and one per step, then the file."""
    from agents.episodes import render_episode

    sink = RecordingSink()
    env = {"time_limit": 2.0, "n_people": 1, "n_rays": 8}
    with reporting(sink):
        metrics = render_episode(env, "goal-seeker", 3, tmp_path / "e.gif")
    assert sink.started() == ["frames", "encoding"]
    assert sink.events[0] == ("start", "frames", 6, {})  # 2 s / 0.4 s = 5 steps, + the reset
    n_frames = metrics["episode_steps"] + 1
    assert sink.last("frames") == (n_frames, {"total": n_frames})  # ended before 6
    assert sink.last("encoding")[1] == {"frames": n_frames}
    assert (tmp_path / "e.gif").is_file()
