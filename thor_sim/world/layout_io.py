"""Loading any layout file: plain layouts, occupancy-grid map YAMLs and ``auto``.

The one dispatcher over the layout sources, kept apart from :mod:`thor_sim.world.layout`
(layouts as data) so that the map readers (:mod:`thor_sim.world.occupancy`, which build
:class:`~thor_sim.world.layout.Layout` objects) import the data module and this module
imports both, without a cycle.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from thor_sim.data.errors import DataError
from thor_sim.world.layout import Layout, layout_from_dict, layout_path, read_layout_document
from thor_sim.world.occupancy import auto_layout, map_kind, map_layout


def shipped_layouts() -> list[str]:
    """Names of the layouts shipped in ``thor_sim/assets/layouts`` (e.g. ``thor_magni``)."""
    return sorted(p.stem for p in layout_path().parent.glob("*.yaml"))


def resolve_layout_path(path: str | Path) -> Path:
    """The file of a layout value: an existing path as given, else a shipped layout's name
    (a bare name such as ``thor_magni``) → its file. Raises FileNotFoundError otherwise,
    listing the shipped names."""
    given = Path(path)
    if given.exists() or given.suffix or given.name != str(path):
        return given
    if str(path) in shipped_layouts():
        return layout_path(str(path))
    raise FileNotFoundError(
        f"layout {str(path)!r} is neither a file nor a shipped layout (shipped: "
        f"{shipped_layouts()})"
    )


def load_layout(path: str | Path, *, recordings: Sequence[Any] | None = None) -> Layout:
    """Read and validate a layout YAML/JSON file; errors name the file and the element.

    Also reads occupancy-grid map YAMLs (ROS ``map_server`` or THÖR-MAGNI, recognised by
    their keys) and ``"auto"``: a walled box around ``recordings`` (see
    :mod:`thor_sim.world.occupancy`).
    """
    if str(path) == "auto":
        if recordings is None:
            raise DataError("layout 'auto' is built around recordings; none were given")
        return auto_layout(recordings)
    path = resolve_layout_path(path)
    doc = read_layout_document(path)
    try:
        if map_kind(doc) is not None:
            return map_layout(doc, path)
        return layout_from_dict(doc)
    except DataError as exc:
        raise DataError(str(exc), file=str(path)) from None
