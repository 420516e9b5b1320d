"""`thor-sim data render`: a recording replayed top-down, as a GIF/MP4 animation or a PNG."""

from __future__ import annotations

import logging
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from thor_sim.cli.common import print_json, user_errors

if TYPE_CHECKING:
    import numpy as np

    from thor_sim.data.model import Recording
    from thor_sim.world.layout import Layout

logger = logging.getLogger(__name__)


def select_recording(recordings: Sequence[Recording], ident: str | None) -> Recording:
    """The recording named ``ident`` (or at index ``ident``; the first when None).

    Raises DataError listing the available recordings when there is no match.
    """
    from thor_sim.data.errors import DataError

    if not recordings:
        raise DataError("no recordings found")
    if ident is None:
        return recordings[0]
    for recording in recordings:
        if recording.name == ident:
            return recording
    if ident.isdigit() and int(ident) < len(recordings):
        return recordings[int(ident)]
    names = ", ".join(f"{i}: {r.name}" for i, r in enumerate(recordings))
    raise DataError(f"no recording {ident!r}; available (index: name): {names}")


def render(
    out: Annotated[
        Path, typer.Option("--out", help="Output FILE.gif, FILE.mp4 or FILE.png (one frame).")
    ],
    data: Annotated[
        Path | None,
        typer.Argument(
            help="Tracklet/track CSV file or directory, or builtin:train / builtin:eval "
            "(default: builtin:eval, the runs episodes replay)."
        ),
    ] = None,
    recording: Annotated[
        str | None,
        typer.Option("--recording", help="Recording name or index (default: the first)."),
    ] = None,
    start: Annotated[
        float,
        typer.Option("--start", min=0.0, help="Start (s after the recording's first sample)."),
    ] = 0.0,
    duration: Annotated[
        float | None,
        typer.Option(
            "--duration",
            min=0.0,
            help="Length (s); default 20 s for an animation, the whole recording for --heatmap.",
        ),
    ] = None,
    fps: Annotated[
        float, typer.Option("--fps", min=0.1, help="Frames per second (real-time playback).")
    ] = 5.0,
    layout: Annotated[
        Path | None,
        typer.Option(
            "--layout",
            help="Layout YAML/JSON, map YAML (ROS map_server / THÖR-MAGNI) or 'auto' "
            "(default: the shipped layout for the built-in data, 'auto' for files).",
        ),
    ] = None,
    width: Annotated[int, typer.Option("--width", min=160, help="Frame width (px).")] = 960,
    heatmap: Annotated[
        bool,
        typer.Option(
            "--heatmap",
            help="Write the recording's occupancy heatmap (person-seconds per cell, log "
            "scale) to --out FILE.png instead of a replay.",
        ),
    ] = False,
    cell: Annotated[float, typer.Option("--cell", min=0.05, help="Heatmap cell side (m).")] = 0.25,
    json_output: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Replay a recording in the warehouse as an animation or a still, or its heatmap."""
    with user_errors(ValueError):
        from thor_sim.world.layout import default_layout
        from thor_sim.world.layout_io import load_layout
        from thor_sim.world.render import SUFFIXES, replay_frames, write_animation

        allowed = (".png",) if heatmap else SUFFIXES
        if out.suffix.lower() not in allowed:
            what = "--out of --heatmap" if heatmap else "--out"
            ends = allowed[0] if len(allowed) == 1 else f"one of {', '.join(allowed)}"
            raise ValueError(f"{what} must end in {ends}, got {out.name!r}")
        from thor_sim.data.builtin import builtin_split, default_recordings

        split = builtin_split(data, default="eval", key="DATA")
        if split is not None:
            data = None  # the built-in data: the shipped layout
            recordings = default_recordings(split)
        else:
            from thor_sim.data.loaders import load_recordings

            recordings = load_recordings(data)
        chosen = select_recording(recordings, recording)
        if layout is None and data is not None:
            from thor_sim.data.dataset import data_set_layout

            layout = data_set_layout(data)  # a data set directory: its manifest's room
        if layout is None and data is not None:
            logger.warning(
                "%s: no --layout given for external data: using layout 'auto' (a walled box "
                "around the logged positions, no obstacles)",
                data,
            )
        world_layout = (
            default_layout()
            if layout is None and data is None
            else load_layout("auto" if layout is None else layout, recordings=recordings)
        )
        if heatmap:
            _write_heatmap(world_layout, chosen, out, start, duration, cell, width, json_output)
            return
        if out.suffix.lower() == ".png":
            duration = 0.0
        elif duration is None:
            duration = 20.0
        shapes: list[tuple[int, ...]] = []

        def frames() -> Iterator[np.ndarray]:
            for frame in replay_frames(
                world_layout, chosen, start=start, duration=duration or 0.0, fps=fps, width=width
            ):
                shapes.append(frame.shape)
                yield frame

        write_animation(frames(), out, fps=fps)
        height, frame_width = shapes[0][:2]
        summary = {
            "out": str(out),
            "recording": chosen.name,
            "frames": len(shapes),
            "start_s": start,
            "end_s": start + (len(shapes) - 1) / fps,
            "fps": fps,
            "size": [frame_width, height],
        }
        if json_output:
            print_json(summary)
        else:
            typer.echo(
                f"wrote {out} ({len(shapes)} frames of {chosen.name}, {frame_width}x{height})"
            )


def _write_heatmap(
    layout: Layout,
    recording: Recording,
    out: Path,
    start: float,
    duration: float | None,
    cell: float,
    width: int,
    json_output: bool,
) -> None:
    from thor_sim.world.heatmap import occupancy, plot_occupancy

    occ = occupancy(layout, recording, cell=cell, start=start, duration=duration)
    size = plot_occupancy(layout, recording, occ, out, width=width)
    summary = {
        "out": str(out),
        "recording": recording.name,
        "start_s": occ.start,
        "end_s": occ.end,
        "cell_m": occ.cell,
        "n_samples": occ.n_samples,
        "n_outside": occ.n_outside,
        "max_seconds": float(occ.seconds.max()),
        "size": list(size),
    }
    if json_output:
        print_json(summary)
    else:
        typer.echo(
            f"wrote {out} (occupancy of {recording.name}, {occ.start:.1f}-{occ.end:.1f} s, "
            f"{occ.n_samples} samples, {size[0]}x{size[1]})"
        )
