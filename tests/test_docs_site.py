"""The documentation site builds strictly (a broken link, a missing page or a docstring
the reference cannot read fails), offline, with no process history in the pages."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def test_mkdocs_build_strict(tmp_path: Path) -> None:
    site = tmp_path / "site"
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    result = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert (site / "index.html").is_file()
    assert (site / "results" / "compare_forecasts_300k_mpc.html").is_file()
    reference = (site / "reference.html").read_text(encoding="utf-8")
    assert "ObservedBatch" in reference and "WarehouseNavEnv" in reference
    assert ":class:" not in reference and ":func:" not in reference  # roles rendered


def test_sphinx_roles_become_code_spans() -> None:
    sys.path.insert(0, str(ROOT / "tools"))
    from griffe_sphinx_roles import plain_roles

    text = ":class:`ObservedBatch` in, :func:`~thor_sim.world.render_style.person_color`"
    assert plain_roles(text) == "`ObservedBatch` in, `person_color`"
    assert plain_roles(":mod:`agents.training.vec` and ``x``") == "`agents.training.vec` and ``x``"


def test_site_config_uses_no_network() -> None:
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))
    assert config["theme"]["font"] is False  # no Google Fonts
    names = [p if isinstance(p, str) else next(iter(p)) for p in config["plugins"]]
    assert names == ["search", "mkdocstrings"]  # no social / privacy / other fetching plugin


def test_docs_carry_no_process_history() -> None:
    pattern = re.compile(r"\b(this|last|previous) round\b", re.IGNORECASE)
    hits = [
        f"{p.relative_to(ROOT)}:{i}"
        for p in sorted((ROOT / "docs").rglob("*.md"))
        for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
        if pattern.search(line)
    ]
    assert hits == []
