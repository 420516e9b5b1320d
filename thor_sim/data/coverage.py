"""How completely recordings follow their people: people at once and the tracked share.

The *tracked share* of a recording is the share of person-time tracked between each
person's first and last tracked sample: 1 for people tracked without a break; lower where
they leave and come back, or where only windows of their track were kept (format A holds
8 s tracklets, with untracked stretches between them and unused tails left out).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from thor_sim.data.model import Recording


@dataclass(frozen=True)
class Coverage:
    """Tracking coverage of one or more recordings.

    Attributes:
        n_samples: grid samples (sum over recordings).
        people_at_once_mean: mean number of people tracked per sample.
        people_at_once_max: most people tracked at one sample.
        tracked: person-samples tracked.
        spanned: person-samples between each person's first and last tracked sample.
    """

    n_samples: int
    people_at_once_mean: float
    people_at_once_max: int
    tracked: int
    spanned: int

    @property
    def tracked_share(self) -> float | None:
        """``tracked / spanned`` (None with nobody tracked)."""
        return self.tracked / self.spanned if self.spanned else None

    @property
    def missing_share(self) -> float | None:
        """The share of spanned person-time not tracked (None with nobody tracked)."""
        share = self.tracked_share
        return None if share is None else 1.0 - share


def coverage(recordings: Sequence[Recording]) -> Coverage:
    """People at once and tracked person-time of ``recordings`` (valid samples (P, T))."""
    n_samples = tracked = spanned = 0
    total, most = 0, 0
    for rec in recordings:
        valid = np.asarray(rec.valid, dtype=bool)
        at_once = valid.sum(axis=0)
        n_samples += rec.n_steps
        total += int(at_once.sum())
        most = max(most, int(at_once.max()) if len(at_once) else 0)
        seen = valid.any(axis=1)
        if seen.any():
            first = np.argmax(valid[seen], axis=1)
            last = rec.n_steps - 1 - np.argmax(valid[seen][:, ::-1], axis=1)
            spanned += int((last - first + 1).sum())
            tracked += int(valid.sum())
    mean = total / n_samples if n_samples else 0.0
    return Coverage(n_samples, mean, most, tracked, spanned)
