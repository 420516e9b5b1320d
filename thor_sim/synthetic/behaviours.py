"""Scripted behaviours of the synthetic warehouse: what each agent class does next.

A behaviour hands the simulation one :class:`Leg` at a time: walk to a target with a walking
label, then (optionally) pause there with a pause label (``PickBox``, ``DrawCard``, …).
Like the real annotation, a pause label starts before the person stops (``approach`` metres
before the target, while decelerating) and lasts a little into the next leg (``depart``
seconds, while accelerating); the calibrated timings live in :data:`PAUSE_TIMING` and the
walking speeds in :data:`WALK_SPEED`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Final

import numpy as np

from thor_sim.data.vocab import ACTION_INDEX
from thor_sim.world.layout import Layout


@dataclass(frozen=True)
class PauseTiming:
    """How a pause action unfolds.

    Attributes:
        approach: label starts this far [m] (path length) before the target.
        dwell: (min, max) standing time [s], drawn uniformly.
        depart: label lasts this long [s] into the next leg.
        sway: amplitude [m] of the slow shuffling around the standing point.
        decel: deceleration [m/s²] of the arrival (lower = earlier, longer slow-down).
    """

    approach: float
    dwell: tuple[float, float]
    depart: float
    sway: float
    decel: float

    def __post_init__(self) -> None:
        if self.approach < 0 or self.depart < 0 or self.sway < 0 or not self.decel > 0:
            raise ValueError(f"invalid PauseTiming {self}")
        if not 0 <= self.dwell[0] <= self.dwell[1]:
            raise ValueError(f"PauseTiming.dwell must be 0 <= min <= max, got {self.dwell}")


WALK_SPEED: Final[dict[str, float]] = {
    "Walk": 1.36,
    "WalkBox": 1.42,
    "WalkBucket": 1.55,
    "WalkLO": 1.18,
    "WalkStorageBin": 0.95,
}
"""Preferred walking speed [m/s] of the average person per walking label (calibrated)."""

PAUSE_TIMING: Final[dict[str, PauseTiming]] = {
    "PickBox": PauseTiming(approach=4.6, dwell=(3.0, 6.5), depart=3.2, sway=0.08, decel=0.5),
    "DeliverBox": PauseTiming(approach=6.2, dwell=(3.0, 6.5), depart=4.4, sway=0.08, decel=0.5),
    "PickBucket": PauseTiming(approach=5.6, dwell=(2.0, 5.0), depart=4.6, sway=0.08, decel=0.5),
    "DeliverBucket": PauseTiming(approach=5.6, dwell=(2.0, 5.0), depart=4.6, sway=0.08, decel=0.5),
    "PickStorageBin": PauseTiming(approach=1.8, dwell=(2.5, 5.0), depart=1.6, sway=0.08, decel=0.5),
    "DeliverStorageBin": PauseTiming(
        approach=1.8, dwell=(2.5, 5.5), depart=1.8, sway=0.10, decel=0.5
    ),
    "DrawCard": PauseTiming(approach=2.9, dwell=(4.5, 10.0), depart=2.5, sway=0.08, decel=0.45),
    "HRI": PauseTiming(approach=1.8, dwell=(8.0, 16.0), depart=1.6, sway=0.30, decel=0.45),
    # Large-object carriers lift / put down the object: short stops inside Walk / WalkLO.
    "Walk": PauseTiming(approach=0.0, dwell=(1.0, 2.0), depart=0.0, sway=0.04, decel=0.6),
    "WalkLO": PauseTiming(approach=0.0, dwell=(1.0, 2.0), depart=0.0, sway=0.04, decel=0.6),
}
"""Calibrated pause timings, keyed by the label carried while paused."""

OBSERVE_APPROACH: Final[float] = 1.4
"""Group members start observing a card draw when the leader is this far [m] from its stop."""

OBSERVE_SWAY: Final[float] = 0.10
"""Sway amplitude [m] of group members observing a card draw."""

SPEED_SPREAD: Final[float] = 0.08
"""Relative std of the per-person walking-speed factor."""


@dataclass(frozen=True)
class Leg:
    """One step of a behaviour: walk to ``target``, then pause.

    Attributes:
        target: (2,) walking goal [m].
        walk_action: label while walking (index into ACTIONS).
        speed: preferred walking speed [m/s].
        pause_action: label while paused (index), or -1 for no pause.
        dwell: standing time [s].
        timing: the pause's timing (ignored without a pause).
    """

    target: np.ndarray
    walk_action: int
    speed: float
    pause_action: int
    dwell: float
    timing: PauseTiming | None


class Behaviour(ABC):
    """Base class: a cyclic task script for one agent (or the leader of a group).

    Args:
        layout: the warehouse.
        speed_factor: the person's walking-speed factor (≈1).
    """

    def __init__(self, layout: Layout, speed_factor: float) -> None:
        self.layout = layout
        self.speed_factor = speed_factor
        self.last: str | None = None
        self._positions = {
            s.name: np.asarray(s.position, dtype=np.float64) for s in layout.stations
        }

    def _pick(self, kind: str, rng: np.random.Generator) -> str:
        """A random station name of ``kind``, not the one last visited when there is a choice.

        Far stations are preferred: the probability grows with the distance to the fourth
        power from the last station (uniform for the first pick), so walks are long and straight rather
        than short hops with many turns.
        """
        names = [s.name for s in self.layout.stations_of(kind)]
        if not names:
            raise ValueError(f"layout {self.layout.name!r} has no station of kind {kind!r}")
        choices = [n for n in names if n != self.last] or names
        weights = np.ones(len(choices))
        if self.last is not None and self.last in self._positions:
            here = self._positions[self.last]
            weights = np.array(
                [float(np.sum((self._positions[n] - here) ** 2)) ** 2 + 1.0 for n in choices]
            )
        name = choices[int(rng.choice(len(choices), p=weights / weights.sum()))]
        self.last = name
        return name

    def _leg(self, station: str, walk: str, pause: str | None, rng: np.random.Generator) -> Leg:
        timing = PAUSE_TIMING[pause] if pause is not None else None
        dwell = float(rng.uniform(*timing.dwell)) if timing is not None else 0.0
        return Leg(
            target=np.array(self.layout.station(station).position),
            walk_action=ACTION_INDEX[walk],
            speed=WALK_SPEED[walk] * self.speed_factor,
            pause_action=ACTION_INDEX[pause] if pause is not None else -1,
            dwell=dwell,
            timing=timing,
        )

    @abstractmethod
    def next_leg(self, rng: np.random.Generator) -> Leg:
        """The next leg of the script."""


class CarrierBehaviour(Behaviour):
    """Walk to a source, pick, walk loaded to a target, deliver; repeat.

    Args:
        item: ``box`` | ``bucket`` | ``bin``.
    """

    _LABELS: Final = {
        "box": ("PickBox", "WalkBox", "DeliverBox"),
        "bucket": ("PickBucket", "WalkBucket", "DeliverBucket"),
        "bin": ("PickStorageBin", "WalkStorageBin", "DeliverStorageBin"),
    }

    def __init__(self, layout: Layout, speed_factor: float, item: str) -> None:
        super().__init__(layout, speed_factor)
        self.item = item
        self.loaded = False

    def next_leg(self, rng: np.random.Generator) -> Leg:
        pick, walk_loaded, deliver = self._LABELS[self.item]
        self.loaded = not self.loaded
        if self.loaded:
            return self._leg(self._pick(f"{self.item}_source", rng), "Walk", pick, rng)
        return self._leg(self._pick(f"{self.item}_target", rng), walk_loaded, deliver, rng)


class BinHRIBehaviour(CarrierBehaviour):
    """Storage-bin carrier working with the robot: pick, carry to the robot, deliver, HRI,
    and now and then draw a card."""

    def __init__(self, layout: Layout, speed_factor: float) -> None:
        super().__init__(layout, speed_factor, "bin")
        self.stage = 0

    def next_leg(self, rng: np.random.Generator) -> Leg:
        self.stage = (self.stage + 1) % 4
        if self.stage == 1:
            return self._leg(self._pick("bin_source", rng), "Walk", "PickStorageBin", rng)
        if self.stage == 2:
            return self._leg(
                self._pick("bin_target", rng), "WalkStorageBin", "DeliverStorageBin", rng
            )
        if self.stage == 3:
            return self._leg(self._pick("hri", rng), "Walk", "HRI", rng)
        return self._leg(self._pick("card", rng), "Walk", "DrawCard", rng)


class VisitorBehaviour(Behaviour):
    """Walk between the goals and draw a card at each; ``hri_probability`` of visiting the
    robot for an HRI action instead (the HRI visitor class)."""

    def __init__(self, layout: Layout, speed_factor: float, hri_probability: float = 0.0) -> None:
        super().__init__(layout, speed_factor)
        self.hri_probability = hri_probability

    def next_leg(self, rng: np.random.Generator) -> Leg:
        if (
            self.hri_probability
            and self.last != "hri_visit"
            and rng.random() < self.hri_probability
        ):
            leg = self._leg(self._pick("hri", rng), "Walk", "HRI", rng)
            self.last = "hri_visit"
            return leg
        return self._leg(self._pick("card", rng), "Walk", "DrawCard", rng)


class LargeObjectBehaviour(Behaviour):
    """Leader of a large-object pair: fetch the object (lift stop), carry it to a target
    (WalkLO, put-down stop), then draw a card while the partner observes; repeat."""

    def __init__(self, layout: Layout, speed_factor: float) -> None:
        super().__init__(layout, speed_factor)
        self.stage = 0

    def next_leg(self, rng: np.random.Generator) -> Leg:
        self.stage = (self.stage + 1) % 3
        if self.stage == 1:
            return self._leg(self._pick("lo_source", rng), "Walk", "Walk", rng)
        if self.stage == 2:
            return self._leg(self._pick("lo_target", rng), "WalkLO", "WalkLO", rng)
        return self._leg(self._pick("card", rng), "Walk", "DrawCard", rng)


def behaviour_for(agent_class: str, layout: Layout, speed_factor: float) -> Behaviour:
    """The script of an independent agent (or a group leader) of ``agent_class``."""
    if agent_class == "Carrier-Box":
        return CarrierBehaviour(layout, speed_factor, "box")
    if agent_class == "Carrier-Bucket":
        return CarrierBehaviour(layout, speed_factor, "bucket")
    if agent_class == "Carrier-Storage Bin HRI":
        return BinHRIBehaviour(layout, speed_factor)
    if agent_class == "Carrier-Large Object":
        return LargeObjectBehaviour(layout, speed_factor)
    if agent_class in ("Visitors-Alone", "Visitors-Group"):
        return VisitorBehaviour(layout, speed_factor)
    if agent_class == "Visitors-Alone HRI":
        return VisitorBehaviour(layout, speed_factor, hri_probability=0.4)
    raise ValueError(f"no behaviour for agent class {agent_class!r}")
