"""Plugins are the user's own code: standard-library targets are refused, so a sweep file
cannot call arbitrary library functions (``os:system``) with its params."""

from __future__ import annotations

import pytest

from thor_sim.plugins import PluginError, load_plugin


@pytest.mark.parametrize(
    "spec", ["os:system", "subprocess:run", "shutil:rmtree", "builtins:eval", "os.path:join"]
)
def test_standard_library_targets_are_refused(spec: str) -> None:
    with pytest.raises(PluginError, match="standard library"):
        load_plugin(spec, "policy")


def test_a_stdlib_function_re_exported_by_a_user_module_is_refused(tmp_path, monkeypatch):
    (tmp_path / "sneaky_plugin.py").write_text("from os import system\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(PluginError, match="'posix' is part of Python's standard library"):
        load_plugin("sneaky_plugin:system", "policy")


def test_the_users_own_class_loads(tmp_path, monkeypatch):
    (tmp_path / "own_plugin.py").write_text(
        "class Mine:\n    def predict(self, batch):\n        raise AssertionError\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    plugin = load_plugin("own_plugin:Mine", "predictor")
    assert plugin.source == "own_plugin:Mine" and plugin.target.__name__ == "Mine"
