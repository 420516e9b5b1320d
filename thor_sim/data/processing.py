"""The published THÖR-MAGNI processing pipeline: moving-average smoothing and resampling.

Raw recordings are 100 Hz motion capture; the processed data is smoothed with an 800 ms
centred moving average and resampled to 0.4 s (2.5 Hz).
"""

from __future__ import annotations

import logging

import numpy as np

from thor_sim.data.errors import DataError, fmt_num
from thor_sim.data.model import TIME_STEP, Recording

logger = logging.getLogger(__name__)

SMOOTHING_WINDOW: float = 0.8
"""Moving-average window of the published pipeline [s]."""
DIVIDES_TOLERANCE: float = 1e-6
"""Relative tolerance on the output step being a whole multiple of the input step; at other
rates (e.g. 3 Hz or 7 Hz into 0.4 s) positions are interpolated, not taken from the nearest
sample (which would replay a steady walker at alternating speeds)."""


def _interpolated(
    times: np.ndarray,
    out_times: np.ndarray,
    win_pos: np.ndarray,
    win_val: np.ndarray,
    full: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Smoothed positions (P, T', 2) at ``out_times`` (T',), linear between the two input
    samples around each output time (times (T,)); valid (P, T') where both are full windows."""
    upper = np.clip(np.searchsorted(times, out_times, side="right"), 1, len(times) - 1)
    lower = upper - 1  # the last sample at or before each output time
    weight = np.clip((out_times - times[lower]) / (times[upper] - times[lower]), 0.0, 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = win_pos / win_val[..., None]
        w = weight[None, :, None]
        between = mean[:, lower] * (1.0 - w) + mean[:, upper] * w
    exact = weight == 0.0  # on a sample: that sample alone (no neighbour needed)
    smoothed = np.where(exact[None, :, None], mean[:, lower], between)
    valid = np.where(exact[None, :], full[:, lower], full[:, lower] & full[:, upper])
    return valid, smoothed


def resample_recording(
    recording: Recording,
    *,
    dt: float = TIME_STEP,
    window: float = SMOOTHING_WINDOW,
) -> Recording:
    """Smooth with a centred ``window`` [s] moving average, then sample every ``dt`` [s].

    The output grid starts at the first input sample. A resampled step is valid only when
    every input sample inside its window is valid (so smoothing never bridges a tracking
    gap); its action is the action of the nearest input sample.

    Args:
        recording: input at a high, regular rate (e.g. 100 Hz): positions (P, T, 2) [m].
    Returns:
        A Recording on the ``dt`` grid: positions (P, T', 2).
    """
    src_dt = recording.dt
    if src_dt <= 0:
        raise DataError(
            "cannot resample a recording with fewer than two samples", file=recording.source
        )
    if dt < src_dt * 0.999:
        raise DataError(
            f"target step {dt} s is finer than the source step {src_dt:.4f} s",
            file=recording.source,
        )
    times = recording.times
    half = max(int(round(window / src_dt / 2)), 0)  # samples each side
    width = 2 * half + 1
    valid = recording.valid
    pos = np.where(valid[..., None], recording.positions, 0.0)
    # Cumulative sums give every centred window sum in O(T).
    pad_pos = np.pad(pos, ((0, 0), (half + 1, half), (0, 0)))
    pad_val = np.pad(valid.astype(np.int64), ((0, 0), (half + 1, half)))
    csum_pos = np.cumsum(pad_pos, axis=1)
    csum_val = np.cumsum(pad_val, axis=1)
    win_pos = csum_pos[:, width:] - csum_pos[:, :-width]
    win_val = csum_val[:, width:] - csum_val[:, :-width]
    # Windows overlapping the recording's ends hold fewer samples; those are partial.
    full = win_val == width
    n_out = int(np.floor((times[-1] - times[0]) / dt + 1e-9)) + 1
    out_times = times[0] + dt * np.arange(n_out)
    src_index = np.clip(np.searchsorted(times, out_times - src_dt / 2), 0, len(times) - 1)
    ratio = dt / src_dt
    if abs(ratio - round(ratio)) <= DIVIDES_TOLERANCE * ratio:
        out_valid = full[:, src_index]
        with np.errstate(invalid="ignore", divide="ignore"):
            smoothed = win_pos[:, src_index] / win_val[:, src_index][..., None]
    else:
        out_valid, smoothed = _interpolated(times, out_times, win_pos, win_val, full)
        logger.warning(
            "%s: recording %r is sampled every %s s, which does not divide the %s s step: "
            "its %spositions are interpolated linearly between the two nearest samples",
            recording.source,
            recording.name,
            fmt_num(round(src_dt, 6)),
            fmt_num(dt),
            "smoothed " if half > 0 else "",
        )
    out_pos = np.where(out_valid[..., None], smoothed, np.nan)
    return Recording(
        name=recording.name,
        scenario=recording.scenario,
        source=recording.source,
        times=np.round(out_times, 6),
        ag_ids=recording.ag_ids,
        agent_class=np.array(recording.agent_class),
        positions=out_pos,
        valid=out_valid,
        actions=np.array(recording.actions[:, src_index]),
    )
