"""The snippets of docs/python_api.md run, in order, in one namespace (a temporary cwd)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "python_api.md"


def snippets() -> list[str]:
    return re.findall(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), flags=re.S)


def test_the_page_has_snippets_for_each_part() -> None:
    code = "\n".join(snippets())
    assert len(snippets()) >= 5
    for name in ("gym.make", "get_predictor", "get_policy", "run_sweep", "write_animation"):
        assert name in code


def test_snippets_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": "python_api_doc"}
    for i, code in enumerate(snippets()):
        try:
            exec(compile(code, f"docs/python_api.md snippet {i + 1}", "exec"), namespace)
        except Exception as exc:  # pragma: no cover - the message names the snippet
            raise AssertionError(f"snippet {i + 1} failed: {type(exc).__name__}: {exc}") from exc
    out = capsys.readouterr().out
    assert "(1, 12, 2)" in out and "2.5" in out
    assert (tmp_path / "episode.gif").is_file()
    assert (tmp_path / "sweep_out" / "summary.csv").is_file()
    result = namespace["result"]
    assert result.n_run == 4 and result.n_errors == 0  # type: ignore[attr-defined]
    forecast = namespace["forecast"]
    # cvm: the last position (2.8, 0) plus 12 steps of 0.4 m.
    assert forecast.positions[0, -1].tolist() == pytest.approx([2.8 + 12 * 0.4, 0.0])  # type: ignore[attr-defined]
