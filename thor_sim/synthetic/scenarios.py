"""Scenario presets of the synthetic warehouse: who is in each run and what the robot does.

- ``sc23``: the paper's merged Scenario 2 + 3 (5 agent classes, 10 actions); a static
  robot in ``Scenario_2`` runs, a moving robot in ``Scenario_3`` runs.
- ``hri``: runs with the HRI classes (Carrier-Storage Bin HRI, Visitors-Alone HRI) next to a
  parked robot, plus box/bucket carriers and visitors (``Scenario_4`` / ``Scenario_5``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Final

import numpy as np

from thor_sim.data.vocab import AGENT_CLASS_INDEX

ROBOT_MODES: Final[tuple[str, ...]] = ("static", "moving", "parked")
"""``static``: stands in the robot_start area; ``moving``: drives between the robot areas;
``parked``: stands in the robot_park area (HRI runs)."""


@dataclass(frozen=True)
class AgentSpec:
    """One tracked helmet of a run.

    Attributes:
        ag_id: helmet id, e.g. ``Helmet_3``.
        agent_class: canonical agent class.
        group: group number within the run (members walk together, the first listed
            leads), or -1 for an agent on its own.
    """

    ag_id: str
    agent_class: str
    group: int = -1

    def __post_init__(self) -> None:
        if self.agent_class not in AGENT_CLASS_INDEX:
            raise ValueError(f"AgentSpec {self.ag_id!r}: unknown agent class {self.agent_class!r}")


@dataclass(frozen=True)
class RunSpec:
    """One recording run to simulate.

    Attributes:
        name: run name (format A ``file_name``), e.g. ``THOR-Magni_SYN_SC3A_R1.csv``.
        scenario: ``dataset_name``, e.g. ``Scenario_3``.
        robot: one of :data:`ROBOT_MODES`.
        duration: run length [s].
        agents: the tracked helmets.
    """

    name: str
    scenario: str
    robot: str
    duration: float
    agents: tuple[AgentSpec, ...]

    def __post_init__(self) -> None:
        if self.robot not in ROBOT_MODES:
            raise ValueError(
                f"RunSpec {self.name!r}: robot must be one of {ROBOT_MODES}, got {self.robot!r}"
            )
        if not self.duration > 0:
            raise ValueError(f"RunSpec {self.name!r}: duration must be > 0 s, got {self.duration}")
        if not self.agents:
            raise ValueError(f"RunSpec {self.name!r}: needs at least one agent")
        ids = [a.ag_id for a in self.agents]
        if len(set(ids)) != len(ids):
            raise ValueError(f"RunSpec {self.name!r}: duplicate agent ids")


@dataclass(frozen=True)
class ScenarioPreset:
    """A named way of composing runs.

    Attributes:
        name: preset name (``--scenario``).
        description: one line for the CLI help.
        default_runs: runs of the default set.
        classes: the agent classes that occur.
        compose: (run index, rng) → list of (agent class, group) for one run.
        label: (run index, n_runs) → (run tag such as ``SC3A``, dataset name, robot mode).
    """

    name: str
    description: str
    default_runs: int
    classes: tuple[str, ...]
    compose: Callable[[int, np.random.Generator], list[tuple[str, int]]]
    label: Callable[[int, int], tuple[str, str, str]]

    def make_runs(
        self,
        n_runs: int,
        rng: np.random.Generator,
        *,
        duration: tuple[float, float] = (230.0, 250.0),
    ) -> list[RunSpec]:
        """``n_runs`` run specs; durations uniform in ``duration`` [s], helmets shuffled."""
        if n_runs < 1:
            raise ValueError(f"need at least 1 run, got {n_runs}")
        runs = []
        counters: dict[str, int] = {}
        for i in range(n_runs):
            tag, scenario, robot = self.label(i, n_runs)
            counters[tag] = counters.get(tag, 0) + 1
            members = self.compose(i, rng)
            helmets = rng.permutation(len(members)) + 1
            agents = tuple(
                AgentSpec(f"Helmet_{int(h)}", cls, group)
                for h, (cls, group) in zip(helmets, members, strict=True)
            )
            runs.append(
                RunSpec(
                    name=f"THOR-Magni_SYN_{tag}_R{counters[tag]}.csv",
                    scenario=scenario,
                    robot=robot,
                    duration=round(float(rng.uniform(*duration)), 1),
                    agents=agents,
                )
            )
        return runs


def _fill_visitors(members: list[tuple[str, int]], rng: np.random.Generator, cls: str) -> None:
    """Top the run up to 8–10 helmets with lone visitors of ``cls`` (at least one)."""
    total = int(rng.integers(8, 11))
    members.extend([(cls, -1)] * max(1, total - len(members)))


def _compose_sc23(_: int, rng: np.random.Generator) -> list[tuple[str, int]]:
    members = [("Carrier-Box", -1)] * (1 + int(rng.random() < 0.3))
    members += [("Carrier-Bucket", -1)] * (1 + int(rng.random() < 0.3))
    members += [("Carrier-Large Object", 0)] * 2
    members += [("Visitors-Group", 1)] * int(rng.integers(2, 4))
    _fill_visitors(members, rng, "Visitors-Alone")
    return members


def _label_sc23(i: int, n_runs: int) -> tuple[str, str, str]:
    n_static = n_runs // 3
    if i < n_static:
        return "SC2", "Scenario_2", "static"
    return ("SC3A" if (i - n_static) % 2 == 0 else "SC3B"), "Scenario_3", "moving"


def _compose_hri(_: int, rng: np.random.Generator) -> list[tuple[str, int]]:
    members = [("Carrier-Storage Bin HRI", -1)] * (1 + int(rng.random() < 0.5))
    members += [("Visitors-Alone HRI", -1)] * 2
    members += [("Carrier-Box", -1), ("Carrier-Bucket", -1)]
    members += [("Visitors-Group", 0)] * int(rng.integers(2, 4))
    _fill_visitors(members, rng, "Visitors-Alone")
    return members


def _label_hri(i: int, _: int) -> tuple[str, str, str]:
    return ("SC4", "Scenario_4", "parked") if i % 2 == 0 else ("SC5", "Scenario_5", "parked")


PRESETS: Final[dict[str, ScenarioPreset]] = {
    "sc23": ScenarioPreset(
        name="sc23",
        description="the paper's merged Scenario 2 (static robot) + 3 (moving robot)",
        default_runs=9,
        classes=(
            "Carrier-Box",
            "Carrier-Bucket",
            "Carrier-Large Object",
            "Visitors-Alone",
            "Visitors-Group",
        ),
        compose=_compose_sc23,
        label=_label_sc23,
    ),
    "hri": ScenarioPreset(
        name="hri",
        description="HRI classes around a parked robot (Scenario 4/5-like)",
        default_runs=4,
        classes=(
            "Carrier-Box",
            "Carrier-Bucket",
            "Carrier-Storage Bin HRI",
            "Visitors-Alone",
            "Visitors-Group",
            "Visitors-Alone HRI",
        ),
        compose=_compose_hri,
        label=_label_hri,
    ),
}
"""The scenario presets by name."""


def preset(name: str) -> ScenarioPreset:
    """The preset called ``name``; ValueError listing the known ones otherwise."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown scenario {name!r}; expected one of {sorted(PRESETS)}") from None
