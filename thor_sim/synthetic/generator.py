"""Generate a synthetic THÖR-MAGNI-Act data set and write it like the real one.

Pipeline: scenario preset → run specs → vectorised crowd simulation at 20 Hz →
:func:`~thor_sim.data.processing.resample_recording` (0.8 s moving average, 0.4 s) →
:func:`~thor_sim.data.tracklets.extract_tracklets` (20 steps, ≤ 2.5 m/s) → format A.

Every random draw comes from one ``numpy.random.Generator`` seeded by ``seed``, so a seed
gives bit-identical arrays and byte-identical files.

Output directory::

    merged_data.csv          format-A tracklets (thor_sim.data.formats.write_act)
    recordings/<run>.npz     processed recordings (0.4 s), see thor_sim.data.archive
    manifest.json            scenario, seed, runs, counts (no timings: byte-identical)
"""

from __future__ import annotations

import json
import logging
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np

from thor_sim.data.archive import save_recordings
from thor_sim.data.formats import write_act
from thor_sim.data.model import Recording, TrackletSet
from thor_sim.data.processing import resample_recording
from thor_sim.data.tracklets import ExtractionReport, extract_tracklets
from thor_sim.limits import MAX_GENERATED_DURATION, MAX_GENERATED_RUNS
from thor_sim.synthetic.scenarios import PRESETS, RunSpec, preset
from thor_sim.synthetic.simulation import SimulationConfig, simulate_runs
from thor_sim.world.layout import Layout, default_layout

logger = logging.getLogger(__name__)

TRACKLETS_FILE: Final[str] = "merged_data.csv"
RECORDINGS_DIR: Final[str] = "recordings"
MANIFEST_FILE: Final[str] = "manifest.json"
FORMAT_VERSION: Final[int] = 1
"""Bumped when the output layout changes."""


@dataclass(frozen=True)
class GeneratorConfig:
    """What to generate.

    Attributes:
        scenario: preset name (``sc23`` | ``hri``).
        runs: number of recording runs; None → the preset's default.
        seed: seed of the one random generator.
        duration: (min, max) run length [s], drawn uniformly per run.
        simulation: crowd-model parameters.
    """

    scenario: str = "sc23"
    runs: int | None = None
    seed: int = 0
    duration: tuple[float, float] = (230.0, 250.0)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)

    def __post_init__(self) -> None:
        preset(self.scenario)  # raises for an unknown name
        if self.runs is not None and self.runs < 1:
            raise ValueError(f"GeneratorConfig.runs must be >= 1, got {self.runs}")
        if self.runs is not None and self.runs > MAX_GENERATED_RUNS:
            raise ValueError(
                f"GeneratorConfig.runs must be at most {MAX_GENERATED_RUNS} "
                f"(thor_sim.limits.MAX_GENERATED_RUNS), got {self.runs}"
            )
        if not 0 < self.duration[0] <= self.duration[1]:
            raise ValueError(
                f"GeneratorConfig.duration must be 0 < min <= max, got {self.duration}"
            )
        if self.duration[1] > MAX_GENERATED_DURATION:
            raise ValueError(
                f"GeneratorConfig.duration must be at most {MAX_GENERATED_DURATION:g} s "
                f"(thor_sim.limits.MAX_GENERATED_DURATION), got {self.duration[1]:g}"
            )
        if self.seed < 0:
            raise ValueError(f"GeneratorConfig.seed must be >= 0, got {self.seed}")

    @property
    def n_runs(self) -> int:
        """Runs to generate (the preset default when ``runs`` is None)."""
        return self.runs if self.runs is not None else PRESETS[self.scenario].default_runs

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready parameters (``runs`` resolved)."""
        out = asdict(self)
        out["runs"] = self.n_runs
        return out


@dataclass(frozen=True, eq=False)
class SyntheticDataset:
    """A generated data set.

    Attributes:
        config: what was generated.
        runs: the simulated run specs.
        recordings: processed recordings (0.4 s grid), one per run.
        tracklets: the extracted tracklets.
        extraction: the extraction counts.
        timeouts: simulated legs ended by their deadline (people blocked for long).
    """

    config: GeneratorConfig
    runs: tuple[RunSpec, ...]
    recordings: tuple[Recording, ...]
    tracklets: TrackletSet
    extraction: ExtractionReport
    timeouts: int

    def manifest(self) -> dict[str, Any]:
        """Deterministic description of the set (written as ``manifest.json``)."""
        per_scenario: dict[str, int] = {}
        for s in self.tracklets.scenario:
            per_scenario[str(s)] = per_scenario.get(str(s), 0) + 1
        return {
            "format_version": FORMAT_VERSION,
            "generator": self.config.as_dict(),
            "recordings": [r.name for r in self.recordings],
            "scenarios": {r.name: r.scenario for r in self.recordings},
            "n_tracklets": len(self.tracklets),
            "tracklets_per_scenario": dict(sorted(per_scenario.items())),
            "extraction": self.extraction.as_dict(),
            "timeouts": self.timeouts,
        }


def generate_dataset(config: GeneratorConfig, layout: Layout | None = None) -> SyntheticDataset:
    """Simulate, process and cut a synthetic data set (in memory)."""
    layout = layout or default_layout()
    rng = np.random.default_rng(config.seed)
    runs = PRESETS[config.scenario].make_runs(config.n_runs, rng, duration=config.duration)
    raw, info = simulate_runs(runs, layout, rng, config.simulation)
    recordings = tuple(resample_recording(r) for r in raw)
    tracklets, report = extract_tracklets(recordings)
    logger.info("generated %s: %d runs, %d tracklets", config.scenario, len(runs), len(tracklets))
    return SyntheticDataset(config, tuple(runs), recordings, tracklets, report, info["timeouts"])


def write_dataset(dataset: SyntheticDataset, out_dir: str | Path) -> Path:
    """Write ``merged_data.csv``, ``recordings/*.npz`` and ``manifest.json`` into ``out_dir``.

    Returns the directory. Existing files of those names are overwritten.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_act(dataset.tracklets, out / TRACKLETS_FILE)
    save_recordings(dataset.recordings, out / RECORDINGS_DIR)
    text = json.dumps(dataset.manifest(), indent=2, sort_keys=True) + "\n"
    (out / MANIFEST_FILE).write_text(text, encoding="utf-8")
    return out
