"""What each transformer model is, without torch: specs, sizes, paper figures, data checks.

Architecture (see :mod:`predictors.transformer`): per input step the state (x, y, ẋ, ẏ),
standard-scaled, [+ an 8-d action embedding for ``*-action``] → input MLP → + sinusoidal
positions → TransformerEncoder → mean-pool over time [+ a 16-d agent-class embedding for
``*-agent``] → a trajectory and/or an action decoder.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Final

import numpy as np

from thor_sim.data.errors import DataError
from thor_sim.data.model import OBSERVATION_LENGTH, PREDICTION_LENGTH, TrackletSet
from thor_sim.data.vocab import (
    ACTIONS,
    AGENT_CLASSES,
    NO_ACTION,
    PAPER_ACTIONS,
    PAPER_AGENT_CLASSES,
    Vocabulary,
)


@dataclass(frozen=True)
class ModelSpec:
    """Which inputs and heads a model has."""

    uses_agent_class: bool
    uses_actions: bool
    predicts_trajectory: bool
    predicts_actions: bool


MODEL_SPECS: Final[dict[str, ModelSpec]] = {
    "tf": ModelSpec(False, False, True, False),
    "tf-agent": ModelSpec(True, False, True, False),
    "tf-action": ModelSpec(False, True, True, False),
    "tf-agent-action": ModelSpec(True, True, True, False),
    "act": ModelSpec(True, True, False, True),
    "mtl-agent": ModelSpec(True, False, True, True),
    "mtl-action": ModelSpec(False, True, True, True),
    "mtl-agent-action": ModelSpec(True, True, True, True),
}
"""The paper's eight models (Tables I and II), by registry name."""

PAPER_PARAMS: Final[dict[str, int]] = {
    "tf": 36_700,
    "tf-agent": 38_100,
    "tf-action": 37_300,
    "tf-agent-action": 38_700,
    "act": 42_600,
    "mtl-agent": 46_300,
    "mtl-action": 43_300,
    "mtl-agent-action": 46_800,
}
"""Parameter counts reported in the paper (5 classes, 10 actions)."""

STATE_DIM: Final[int] = 4  # (x, y, ẋ, ẏ)


@dataclass(frozen=True)
class ModelConfig:
    """Sizes of one transformer model; ``name`` is a key of :data:`MODEL_SPECS`."""

    name: str
    n_actions: int = 10
    n_agent_classes: int = 5
    obs_len: int = OBSERVATION_LENGTH
    pred_len: int = PREDICTION_LENGTH
    d_model: int = 64
    n_heads: int = 4
    ff_dim: int = 128
    n_layers: int = 1
    dropout: float = 0.1
    input_hidden: int = 16
    decoder_hidden: int = 34
    action_embed_dim: int = 8
    agent_embed_dim: int = 16

    def __post_init__(self) -> None:
        if self.name not in MODEL_SPECS:
            raise ValueError(f"unknown model {self.name!r}; expected one of {list(MODEL_SPECS)}")
        for f in (
            "n_actions",
            "n_agent_classes",
            "obs_len",
            "pred_len",
            "d_model",
            "n_heads",
            "ff_dim",
            "n_layers",
            "input_hidden",
            "decoder_hidden",
            "action_embed_dim",
            "agent_embed_dim",
        ):
            if getattr(self, f) < 1:
                raise ValueError(f"ModelConfig.{f} must be >= 1, got {getattr(self, f)}")
        if self.obs_len < 2:
            raise ValueError(f"ModelConfig.obs_len must be >= 2, got {self.obs_len}")
        if self.d_model % self.n_heads:
            raise ValueError(f"d_model {self.d_model} is not divisible by n_heads {self.n_heads}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")

    @property
    def spec(self) -> ModelSpec:
        return MODEL_SPECS[self.name]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict[str, Any]) -> ModelConfig:
        return ModelConfig(**d)


def infer_vocabulary(ts: TrackletSet) -> Vocabulary:
    """The paper's vocabulary when it covers the data's labels, else the paper's extended
    by the classes/actions present (in global order)."""
    classes = {AGENT_CLASSES[c] for c in np.unique(ts.agent_class)}
    actions = {ACTIONS[a] for a in np.unique(ts.actions) if a != NO_ACTION}
    keep_classes = classes | set(PAPER_AGENT_CLASSES)
    keep_actions = actions | set(PAPER_ACTIONS)
    return Vocabulary(
        actions=tuple(a for a in ACTIONS if a in keep_actions),
        agent_classes=tuple(c for c in AGENT_CLASSES if c in keep_classes),
    )


def check_model_data(
    name: str, ts: TrackletSet, vocabulary: Vocabulary, obs_len: int, pred_len: int
) -> None:
    """Raise :class:`DataError` when model ``name`` cannot use ``ts``: missing action labels,
    labels outside ``vocabulary``, or a tracklet length other than ``obs_len + pred_len``."""
    spec = MODEL_SPECS[name]
    if ts.length != obs_len + pred_len:
        raise DataError(
            f"{name} expects tracklets of {obs_len} observed + {pred_len} predicted steps, "
            f"the data has {ts.length} steps"
        )
    if (spec.uses_actions or spec.predicts_actions) and not ts.has_actions:
        missing = int(np.sum(ts.actions == NO_ACTION))
        raise DataError(
            f"{name} needs action labels on every step; the data has {missing} unlabelled "
            f"steps of {ts.actions.size}"
        )
    if spec.uses_agent_class:
        bad = set(np.unique(ts.agent_class).tolist()) - {
            AGENT_CLASSES.index(c) for c in vocabulary.agent_classes
        }
        if bad:
            raise DataError(
                f"{name}: agent classes {sorted(AGENT_CLASSES[c] for c in bad)} are outside the "
                f"model vocabulary {list(vocabulary.agent_classes)}"
            )
    if spec.uses_actions or spec.predicts_actions:
        labelled = np.unique(ts.actions[ts.actions != NO_ACTION]).tolist()
        bad = set(labelled) - set(vocabulary.global_actions())
        if bad:
            raise DataError(
                f"{name}: actions {sorted(ACTIONS[a] for a in bad)} are outside the model "
                f"vocabulary {list(vocabulary.actions)}"
            )
