"""The exit-code contract's edges (issue 27, finding 4): a ValueError a bug raises inside
thor-sim is exit 70 with the traceback in a file, never a user error (exit 2); an --out
that cannot be written (sysfs, under a file, a full disk) is a one-line user error naming
the path, refused before any work where that can be known.

How the unwritable --out cases are made as root (where chmod does not stop writes):
``/sys`` refuses ``mkdir`` even for root (EPERM); a path under a regular file gives
ENOTDIR; ``/dev/full`` fails every write with ENOSPC, so ``episodes.jsonl`` or
``report.md`` linked to it is a disk that fills up during the run. A read-only mount
(EROFS) cannot be made here; its errno is checked by the classifier test.
"""

from __future__ import annotations

import dataclasses
import errno
import json
import os
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import agents.experiments.sweep.backends as backends_mod
import agents.experiments.sweep.run as run_mod
import envs.sampling as sampling_mod
import thor_sim.cli.common as common_mod
from thor_sim.cli.main import app
from thor_sim.errors import UserError, is_path_error, is_user_error, raised_by_statement

SWEEP = {
    "predictors": ["none"],
    "policies": ["goal-seeker"],
    "n_episodes": 3,
    "env": {"time_limit": 8.0},
    "gif": False,
}


def fake_episode(env_config, policy_spec, seed, episode_options=None, *, policy_params=None):
    return {"collision": seed % 2 == 0, "min_distance_to_human": seed / 10}


@pytest.fixture
def faked(monkeypatch):
    monkeypatch.setattr(backends_mod, "run_episode", fake_episode)


def write(tmp_path: Path, **changes) -> Path:
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump({**SWEEP, **changes}))
    return path


def evaluate(*args: object):
    result = CliRunner().invoke(app, ["evaluate", *map(str, args)])
    assert "Traceback" not in result.output, result.output
    return result


def error_lines(result) -> list[str]:
    return [line for line in result.output.splitlines() if line.startswith("error: ")]


# --------------------------------------------------------------------------- bugs → 70
def test_a_numpy_value_error_in_the_preflight_is_internal_not_a_user_error(
    tmp_path, faked, monkeypatch
):
    """A bug inside the env's reset (a goal of the wrong shape meets numpy) used to come
    out as ``error: ... env with predictors[0] 'none' ...: operands could not be
    broadcast`` with exit 2."""
    original = sampling_mod.EpisodeSampler.sample

    def sample(self, *args, **kwargs):
        return dataclasses.replace(original(self, *args, **kwargs), goal=np.zeros(3))

    monkeypatch.setattr(sampling_mod.EpisodeSampler, "sample", sample)
    monkeypatch.setattr(common_mod, "error_dir", lambda: tmp_path / "errors")
    result = evaluate(write(tmp_path), "--out", tmp_path / "out")
    assert result.exit_code == 70, result.output
    assert "internal error: ValueError: operands could not be broadcast" in result.output
    assert not error_lines(result)
    (trace,) = (tmp_path / "errors").iterdir()
    text = trace.read_text()
    assert "Traceback" in text and "warehouse_nav.py" in text and "broadcast" in text


def test_a_bug_building_the_probe_batch_is_internal_not_skipped(tmp_path, faked, monkeypatch):
    """The preflight's predictor probe skipped itself on any ValueError, so a bug building
    the probe batch (numpy raising) went unnoticed; it is exit 70 with a traceback file."""
    import envs.forecast_probe as probe_mod

    def probe_batch(config, needs_future):
        return np.zeros(3) + np.zeros(4)  # a bug: numpy raises, no raise statement

    monkeypatch.setattr(probe_mod, "probe_batch", probe_batch)
    monkeypatch.setattr(common_mod, "error_dir", lambda: tmp_path / "errors")
    result = evaluate(write(tmp_path, predictors=["cvm"]), "--out", tmp_path / "out")
    assert result.exit_code == 70, result.output
    assert "internal error: ValueError: operands could not be broadcast" in result.output
    assert len(list((tmp_path / "errors").iterdir())) == 1


def test_a_numpy_value_error_after_the_episodes_is_internal(tmp_path, faked, monkeypatch):
    def summarise(sweep, records):
        return np.zeros(3) + np.zeros(4)  # a bug: numpy raises, no raise statement

    monkeypatch.setattr(run_mod, "summarise_records", summarise)
    monkeypatch.setattr(common_mod, "error_dir", lambda: tmp_path / "errors")
    result = evaluate(write(tmp_path), "--out", tmp_path / "out")
    assert result.exit_code == 70, result.output
    assert "internal error: ValueError" in result.output
    assert len(list((tmp_path / "errors").iterdir())) == 1


def test_the_classifier():
    def own_validator():
        from envs.robot import check_action

        check_action(np.zeros(3))  # raise ValueError("action must have shape (2,) ...")

    def numpy_bug():
        return np.zeros(3) + np.zeros(4)

    def unpack_bug():
        a, b = [1, 2, 3]  # noqa: F841

    def caught(f):
        try:
            f()
        except Exception as exc:  # noqa: BLE001
            return exc
        raise AssertionError("no exception")

    assert is_user_error(caught(own_validator)) and raised_by_statement(caught(own_validator))
    assert not is_user_error(caught(numpy_bug))
    assert not is_user_error(caught(unpack_bug), lookup_and_type=True)
    assert is_user_error(UserError("x"))  # a declared user error, even without traceback
    assert not is_user_error(ValueError("x"))  # never raised: no raise statement seen
    assert is_user_error(caught(numpy_bug), plugin=True)  # raised in this (non-thor-sim) file
    for code in (errno.EROFS, errno.ENOSPC, errno.EDQUOT, errno.EACCES, errno.ENOENT):
        assert is_path_error(OSError(code, os.strerror(code), "/x"))
    assert not is_path_error(OSError(errno.ECONNRESET, "reset"))
    assert is_user_error(caught(lambda: b"\xff".decode("utf-8")))  # a file's bytes
    assert is_user_error(caught(lambda: json.loads("{")))
    assert not is_user_error(RuntimeError("x")) and not is_user_error(SystemExit(0))


# --------------------------------------------------------------------------- --out
@pytest.mark.skipif(not Path("/sys/kernel").is_dir(), reason="needs a Linux sysfs at /sys")
def test_an_out_dir_that_cannot_be_created_is_refused_before_the_preflight(tmp_path, faked):
    out = Path("/sys/thor-sim-test-out")
    try:
        out.mkdir()
    except OSError:
        pass
    else:  # a writable /sys: nothing to test
        out.rmdir()
        pytest.skip("/sys accepts directories here")
    # An unknown predictor: the preflight would fail first if it ran first.
    result = evaluate(write(tmp_path, predictors=["cvmm"]), "--out", out)
    assert result.exit_code == 2, result.output
    assert error_lines(result) == [
        f"error: --out {out}: cannot create {out} ({os.strerror(errno.EPERM)})"
    ], result.output
    assert "cvmm" not in result.output


def test_an_out_dir_under_a_file_is_refused(tmp_path, faked):
    (tmp_path / "file").write_text("x")
    out = tmp_path / "file" / "out"
    result = evaluate(write(tmp_path, predictors=["cvmm"]), "--out", out)
    assert result.exit_code == 2, result.output
    assert error_lines(result) == [f"error: --out {out}: {tmp_path / 'file'} is not a directory"]


def test_a_disk_full_during_the_episodes_is_a_user_error_naming_the_file(tmp_path, faked):
    out = tmp_path / "out"
    out.mkdir()
    (out / "episodes.jsonl").symlink_to("/dev/full")  # every write: ENOSPC
    result = evaluate(write(tmp_path), "--out", out, "--no-report")
    assert result.exit_code == 2, result.output
    assert error_lines(result) == [
        f"error: --out {out}: cannot write {out / 'episodes.jsonl'} ({os.strerror(errno.ENOSPC)})"
    ], result.output


def test_a_disk_full_while_writing_the_report_is_a_user_error(tmp_path, faked):
    out = tmp_path / "out"
    out.mkdir()
    (out / "report.md").symlink_to("/dev/full")
    result = evaluate(write(tmp_path), "--out", out, "--json")
    assert result.exit_code == 2, result.output
    (line,) = error_lines(result)
    assert line.startswith(f"error: --out {out}: cannot write the report"), line
    assert line.endswith(f"({os.strerror(errno.ENOSPC)})"), line
    records = (out / "episodes.jsonl").read_text().splitlines()
    assert [json.loads(r)["status"] for r in records] == ["ok"] * 3  # the episodes are kept


def test_ctrl_c_outside_a_sweep_exits_130(capsys):
    import typer

    with pytest.raises(typer.Exit) as stopped, common_mod.user_errors():
        raise KeyboardInterrupt
    assert stopped.value.exit_code == 130
    assert capsys.readouterr().err == "interrupted by SIGINT\n"
