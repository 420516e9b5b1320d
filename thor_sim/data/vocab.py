"""Vocabularies of THÖR-MAGNI / THÖR-MAGNI Act: actions, agent classes, raw-label aliases.

Tracklets and recordings store actions and agent classes as integer indices into
:data:`ACTIONS` and :data:`AGENT_CLASSES`; :data:`NO_ACTION` marks a step without a label.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Final

from thor_sim.data.errors import DataError

ACTIONS: Final[tuple[str, ...]] = (
    "Walk",
    "PickBox",
    "WalkBox",
    "DeliverBox",
    "PickBucket",
    "WalkBucket",
    "DeliverBucket",
    "WalkLO",
    "DrawCard",
    "ObserveCardDraw",
    "PickStorageBin",
    "WalkStorageBin",
    "DeliverStorageBin",
    "HRI",
)
"""The 14 action labels of THÖR-MAGNI Act."""

AGENT_CLASSES: Final[tuple[str, ...]] = (
    "Carrier-Box",
    "Carrier-Bucket",
    "Carrier-Large Object",
    "Carrier-Storage Bin HRI",
    "Visitors-Alone",
    "Visitors-Group",
    "Visitors-Alone HRI",
)
"""The 7 canonical agent classes."""

AGENT_CLASS_ALIASES: Final[Mapping[str, str]] = {
    "Carrier-Large Object Leader": "Carrier-Large Object",
    "Carrier-Large Object Follower": "Carrier-Large Object",
    "Visitors-Group 2": "Visitors-Group",
    "Visitors-Group 3": "Visitors-Group",
}
"""Raw `data_label` / `agent_type` values that map onto a canonical class."""

CLASS_ACTIONS: Final[Mapping[str, tuple[str, ...]]] = {
    "Carrier-Box": ("Walk", "PickBox", "WalkBox", "DeliverBox"),
    "Carrier-Bucket": ("Walk", "PickBucket", "WalkBucket", "DeliverBucket"),
    "Carrier-Large Object": ("Walk", "WalkLO", "DrawCard", "ObserveCardDraw"),
    "Carrier-Storage Bin HRI": (
        "Walk",
        "PickStorageBin",
        "WalkStorageBin",
        "DeliverStorageBin",
        "DrawCard",
        "HRI",
    ),
    "Visitors-Alone": ("Walk", "DrawCard"),
    "Visitors-Group": ("Walk", "DrawCard", "ObserveCardDraw"),
    "Visitors-Alone HRI": ("Walk", "DrawCard", "HRI"),
}
"""Which actions each agent class performs."""

NO_ACTION: Final[int] = -1
"""Sentinel action index for a step without an action label."""

ACTION_INDEX: Final[Mapping[str, int]] = {name: i for i, name in enumerate(ACTIONS)}
AGENT_CLASS_INDEX: Final[Mapping[str, int]] = {name: i for i, name in enumerate(AGENT_CLASSES)}

PAPER_AGENT_CLASSES: Final[tuple[str, ...]] = (
    "Carrier-Box",
    "Carrier-Bucket",
    "Carrier-Large Object",
    "Visitors-Alone",
    "Visitors-Group",
)
"""The 5 classes of the paper's merged Scenario 2+3 experiments."""

PAPER_ACTIONS: Final[tuple[str, ...]] = tuple(
    a for a in ACTIONS if any(a in CLASS_ACTIONS[c] for c in PAPER_AGENT_CLASSES)
)
"""The 10 actions those 5 classes perform."""


def canonical_agent_class(
    label: str,
    *,
    source: str = "<input>",
    unknown_class: str | None = None,
) -> str:
    """Map a raw agent label onto a canonical class name.

    Raises :class:`DataError` naming the label, the source and the known set, unless
    ``unknown_class`` (itself a canonical class) is given to map unknown labels onto.
    """
    label = str(label).strip()
    if label in AGENT_CLASS_INDEX:
        return label
    if label in AGENT_CLASS_ALIASES:
        return AGENT_CLASS_ALIASES[label]
    if unknown_class is not None:
        if unknown_class not in AGENT_CLASS_INDEX:
            raise DataError(
                f"unknown_class {unknown_class!r} is not a canonical agent class; "
                f"expected one of {list(AGENT_CLASSES)}"
            )
        return unknown_class
    known = sorted([*AGENT_CLASSES, *AGENT_CLASS_ALIASES])
    raise DataError(f"unknown agent class {label!r}; expected one of {known}", file=source)


def action_index(label: str, *, source: str = "<input>") -> int:
    """Index of an action label in :data:`ACTIONS`; an empty/NaN label gives :data:`NO_ACTION`."""
    label = str(label).strip()
    if label in ("", "nan", "None"):
        return NO_ACTION
    try:
        return ACTION_INDEX[label]
    except KeyError:
        raise DataError(
            f"unknown action {label!r}; expected one of {list(ACTIONS)}", file=source
        ) from None


@dataclass(frozen=True)
class Vocabulary:
    """A subset of the global vocabularies that a model is trained on.

    Maps global indices (into :data:`ACTIONS` / :data:`AGENT_CLASSES`) to dense local
    indices 0..len-1 and back.
    """

    actions: tuple[str, ...] = PAPER_ACTIONS
    agent_classes: tuple[str, ...] = PAPER_AGENT_CLASSES

    def __post_init__(self) -> None:
        for a in self.actions:
            if a not in ACTION_INDEX:
                raise DataError(f"vocabulary action {a!r} is not one of {list(ACTIONS)}")
        for c in self.agent_classes:
            if c not in AGENT_CLASS_INDEX:
                raise DataError(f"vocabulary class {c!r} is not one of {list(AGENT_CLASSES)}")
        if len(set(self.actions)) != len(self.actions) or len(set(self.agent_classes)) != len(
            self.agent_classes
        ):
            raise DataError("vocabulary contains duplicate names")

    @property
    def n_actions(self) -> int:
        return len(self.actions)

    @property
    def n_agent_classes(self) -> int:
        return len(self.agent_classes)

    def action_lookup(self) -> list[int]:
        """Global action index → local index (-1 where absent), as a list of length 14."""
        local = {ACTION_INDEX[a]: i for i, a in enumerate(self.actions)}
        return [local.get(g, -1) for g in range(len(ACTIONS))]

    def class_lookup(self) -> list[int]:
        """Global class index → local index (-1 where absent), as a list of length 7."""
        local = {AGENT_CLASS_INDEX[c]: i for i, c in enumerate(self.agent_classes)}
        return [local.get(g, -1) for g in range(len(AGENT_CLASSES))]

    def global_actions(self) -> list[int]:
        """Local action index → global index."""
        return [ACTION_INDEX[a] for a in self.actions]
