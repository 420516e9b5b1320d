"""Layouts from occupancy-grid maps (ROS ``map_server``, THÖR-MAGNI map images) and ``auto``.

Two map formats, each a small YAML file next to an image (PGM, binary ``P5`` or ascii
``P2``, or anything Pillow reads, e.g. PNG):

ROS ``map_server``::

    image: lab.pgm            # relative to the YAML file
    resolution: 0.05          # metres per pixel
    origin: [-10.0, -5.0, 0.0]  # x, y [m] of the lower-left corner of the image, yaw [rad]
    negate: 0                 # 0/1
    occupied_thresh: 0.65     # occupancy probability above which a cell is occupied
    free_thresh: 0.196        # occupancy probability below which a cell is free
    mode: trinary             # optional: trinary (default) | scale; raw is refused

  A pixel of grey value v (0..255; colour pixels are the mean of their colour channels)
  has occupancy ``p = (255 - v) / 255`` (``v / 255`` when ``negate`` is 1). Image rows run
  top to bottom: the image's last row is the one at ``origin.y``; pixel (row r, column c)
  of an H-row image covers x in ``[ox + c·res, ox + (c+1)·res]``, y in
  ``[oy + (H-1-r)·res, oy + (H-r)·res]``. A non-zero yaw is refused (rotate the image).

THÖR-MAGNI map images::

    image: 1205_SC1A_map.png
    resolution: 0.01          # metres per pixel
    offset: [-860, -1050]     # pixels
    # optional, as for ROS: negate, occupied_thresh, free_thresh

  The dataset's tools convert with ``world = (pixel + offset) * resolution`` on the image
  flipped upside down (``np.flipud``), with integer pixel coordinates at pixel centres (as
  matplotlib's ``imshow`` draws them). So pixel (u, v) is column ``u`` and row ``v``
  counted from the image's **bottom** row (``v = H - 1 - r`` for file row r, y points up),
  and its cell is centred on ``((u + offset_x) · res, (v + offset_y) · res)`` and spans
  ±res/2 around it.

Both: occupied cells *and unknown cells* (occupancy between the thresholds, and fully
transparent pixels) are obstacles — a planner must not route through space nobody mapped.
Horizontal runs of blocked cells are merged with identical runs in the rows below into
axis-aligned rectangles (one :class:`~thor_sim.world.layout.Obstacle` each). The layout's
walls are the map's bounding box; it has no stations or areas.

``auto`` (:func:`auto_layout`): a walled box around the recordings' logged positions plus a
margin, with no inner obstacles — for data whose room is not known.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from thor_sim.data.errors import DataError, fmt_num
from thor_sim.data.model import Recording
from thor_sim.world.layout import Layout, Obstacle

logger = logging.getLogger(__name__)

AUTO_LAYOUT: Final[str] = "auto"
"""The ``layout`` value asking for a walled box around the data."""
AUTO_MARGIN: Final[float] = 2.0
"""Space [m] between the outermost logged position and the auto layout's walls."""
AUTO_MIN_SIZE: Final[float] = 8.0
"""Smallest side [m] of an auto layout (room for a robot route of the default 6 m)."""

ROS_KEYS: Final[frozenset[str]] = frozenset(
    {"image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode", "name"}
)
MAGNI_KEYS: Final[frozenset[str]] = frozenset(
    {"image", "resolution", "offset", "negate", "occupied_thresh", "free_thresh", "name"}
)
DEFAULT_OCCUPIED_THRESH: Final[float] = 0.65
DEFAULT_FREE_THRESH: Final[float] = 0.196
_CHUNK: Final[int] = 2_000_000
"""Largest (points x rectangles) block evaluated at once by the grid clearance."""


# --------------------------------------------------------------------------- images
def _pgm_tokens(data: bytes, count: int, file: str) -> tuple[list[int], int]:
    """The first ``count`` whitespace-separated header integers of a PGM (``#`` comments
    skipped) and the offset just after the single whitespace that follows the last one."""
    values: list[int] = []
    i, n = 2, len(data)
    while len(values) < count:
        while i < n and data[i : i + 1].isspace():
            i += 1
        if i < n and data[i : i + 1] == b"#":
            while i < n and data[i : i + 1] not in (b"\n", b"\r"):
                i += 1
            continue
        start = i
        while i < n and not data[i : i + 1].isspace() and data[i : i + 1] != b"#":
            i += 1
        token = data[start:i]
        if not token.isdigit():
            raise DataError(
                f"PGM header: expected width, height and maxval, got {token[:20]!r}", file=file
            )
        values.append(int(token))
    return values, i + 1


def read_pgm(path: str | Path) -> np.ndarray:
    """Grey values (H, W) float64 scaled to 0..255 of a binary (``P5``) or ascii (``P2``) PGM."""
    file = str(path)
    data = Path(path).read_bytes()
    magic = data[:2]
    if magic not in (b"P5", b"P2"):
        raise DataError(f"not a PGM image (magic {magic!r}; expected b'P5' or b'P2')", file=file)
    (width, height, maxval), offset = _pgm_tokens(data, 3, file)
    if width < 1 or height < 1 or not 1 <= maxval <= 65535:
        raise DataError(
            f"PGM header: width {width}, height {height}, maxval {maxval} (expected width, "
            "height >= 1 and 1 <= maxval <= 65535)",
            file=file,
        )
    n = width * height
    if magic == b"P5":
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype("u1")
        body = data[offset:]
        if len(body) < n * dtype.itemsize:
            raise DataError(
                f"PGM image truncated: {width}x{height} needs {n * dtype.itemsize} bytes of "
                f"pixels, the file has {len(body)}",
                file=file,
            )
        values = np.frombuffer(body, dtype=dtype, count=n).astype(np.float64)
    else:
        try:
            values = np.array(data[offset:].split(), dtype=np.float64)
        except ValueError:
            raise DataError("PGM (P2) pixels must be integers", file=file) from None
        if len(values) != n:
            raise DataError(
                f"PGM (P2) image has {len(values)} pixel values, expected {width}x{height} = {n}",
                file=file,
            )
    if values.max() > maxval:
        raise DataError(
            f"PGM pixel value {fmt_num(values.max())} exceeds maxval {maxval}", file=file
        )
    return (values * (255.0 / maxval)).reshape(height, width)


def read_map_image(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Grey values (H, W) float64 in 0..255 and an (H, W) bool mask of transparent pixels.

    PGM files are read directly; other formats with Pillow. Colour pixels are the mean of
    their colour channels; a pixel with alpha 0 is transparent (treated as unknown).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"map image not found: {path}")
    with path.open("rb") as fh:
        magic = fh.read(2)
    if magic in (b"P5", b"P2"):
        grey = read_pgm(path)
        return grey, np.zeros(grey.shape, dtype=bool)
    try:
        from PIL import Image, UnidentifiedImageError
    except ImportError:  # pragma: no cover - Pillow ships with matplotlib
        raise DataError("reading a non-PGM map image needs Pillow", file=str(path)) from None
    try:
        with Image.open(path) as image:
            image.load()
            mode = image.mode
            if mode in ("1", "L", "I", "I;16", "F"):
                arr = np.asarray(image, dtype=np.float64)
                if mode in ("I", "I;16"):
                    arr = arr * (255.0 / 65535.0)
                elif mode == "1":
                    arr = arr * 255.0
                return arr, np.zeros(arr.shape, dtype=bool)
            rgba = np.asarray(image.convert("RGBA"), dtype=np.float64)
    except (UnidentifiedImageError, OSError) as exc:
        raise DataError(f"cannot read map image: {exc}", file=str(path)) from None
    return rgba[..., :3].mean(axis=2), rgba[..., 3] == 0


def blocked_cells(
    grey: np.ndarray,
    transparent: np.ndarray,
    *,
    negate: bool,
    occupied_thresh: float,
    free_thresh: float,
) -> np.ndarray:
    """(H, W) bool: cells that are occupied or unknown (not free).

    Occupancy ``p = (255 - v) / 255`` (``v / 255`` when negated); free where
    ``p < free_thresh``; everything else (occupied ``p > occupied_thresh`` and unknown in
    between) blocks, as do transparent pixels.
    """
    p = grey / 255.0 if negate else (255.0 - grey) / 255.0
    return ~(p < free_thresh) | transparent


def cell_rectangles(blocked: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Cover the True cells of ``blocked`` (H, W) with disjoint rectangles.

    Each row's maximal horizontal runs are extended down through the following rows while
    the same run (same first and last column) is there. Returns ``(row0, col0, row1, col1)``
    half-open in image indices (row 0 = the image's top row), ordered by (row0, col0).
    """
    blocked = np.asarray(blocked, dtype=bool)
    height, width = blocked.shape
    padded = np.zeros((height, width + 2), dtype=np.int8)
    padded[:, 1:-1] = blocked
    change = np.diff(padded, axis=1)  # +1 at a run start, -1 one past its end
    open_runs: dict[tuple[int, int], int] = {}  # (c0, c1) -> first row
    done: list[tuple[int, int, int, int]] = []
    for r in range(height):
        starts = np.flatnonzero(change[r] == 1)
        ends = np.flatnonzero(change[r] == -1)
        runs = set(zip(starts.tolist(), ends.tolist(), strict=True))
        for run in [k for k in open_runs if k not in runs]:
            done.append((open_runs.pop(run), run[0], r, run[1]))
        for run in runs:
            open_runs.setdefault(run, r)
    done.extend((r0, c0, height, c1) for (c0, c1), r0 in open_runs.items())
    return sorted(done)


# --------------------------------------------------------------------------- grid layout
@dataclass(frozen=True)
class GridFrame:
    """Where an occupancy grid lies in the world.

    Attributes:
        x0, y0: world position [m] of the lower-left corner of the image's bottom-left cell.
        resolution: cell size [m].
        blocked: (H, W) bool, row 0 = the image's top row; True = occupied or unknown.
    """

    x0: float
    y0: float
    resolution: float
    blocked: np.ndarray

    def cell_bounds(self, row0: int, col0: int, row1: int, col1: int) -> tuple[float, ...]:
        """World rectangle (xmin, ymin, xmax, ymax) [m] of image cells rows row0..row1-1,
        columns col0..col1-1."""
        h, res = self.blocked.shape[0], self.resolution
        return (
            self.x0 + col0 * res,
            self.y0 + (h - row1) * res,
            self.x0 + col1 * res,
            self.y0 + (h - row0) * res,
        )

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """The map's bounding box (xmin, ymin, xmax, ymax) [m]."""
        h, w = self.blocked.shape
        return self.cell_bounds(0, 0, h, w)  # type: ignore[return-value]

    def cell_of(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(row, col, inside-map) (N,) of world points (N, 2) [m]."""
        h, w = self.blocked.shape
        col = np.floor((points[:, 0] - self.x0) / self.resolution)
        up = np.floor((points[:, 1] - self.y0) / self.resolution)
        inside = (col >= 0) & (col < w) & (up >= 0) & (up < h)
        col = np.clip(col, 0, w - 1).astype(np.int64)
        row = (h - 1 - np.clip(up, 0, h - 1)).astype(np.int64)
        return row, col, inside


@dataclass(frozen=True, eq=False)
class GridLayout(Layout):
    """A :class:`Layout` whose obstacles are the merged rectangles of an occupancy grid.

    Geometry queries use the rectangles directly (vectorised) instead of the general
    polygon code: ``clearance`` is the signed distance to the nearest rectangle or wall
    (exact outside obstacles; inside, minus the depth in the deepest containing
    rectangle) and ``inside_obstacle`` a cell lookup (True for points in a blocked cell).
    """

    frame: GridFrame | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.frame is None:
            raise DataError(f"GridLayout {self.name!r} needs its grid frame")
        rects = np.array(
            [
                [
                    o.polygon[:, 0].min(),
                    o.polygon[:, 1].min(),
                    o.polygon[:, 0].max(),
                    o.polygon[:, 1].max(),
                ]
                for o in self.obstacles
            ],
            dtype=np.float64,
        ).reshape(-1, 4)
        object.__setattr__(self, "_rects", rects)

    @property
    def rectangles(self) -> np.ndarray:
        """(R, 4) obstacle rectangles (xmin, ymin, xmax, ymax) [m]."""
        return self._rects  # type: ignore[attr-defined,no-any-return]

    def inside_obstacle(self, points: np.ndarray) -> np.ndarray:
        pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
        assert self.frame is not None
        row, col, inside = self.frame.cell_of(pts)
        return inside & self.frame.blocked[row, col]

    def clearance(self, points: np.ndarray) -> np.ndarray:
        pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
        x0, y0, x1, y1 = self.bounds
        wall = np.minimum.reduce([pts[:, 0] - x0, x1 - pts[:, 0], pts[:, 1] - y0, y1 - pts[:, 1]])
        rects = self.rectangles
        if not len(rects):
            return wall
        out = np.empty(len(pts))
        step = max(1, _CHUNK // len(rects))
        for a in range(0, len(pts), step):
            p = pts[a : a + step]
            dx = np.maximum(rects[None, :, 0] - p[:, None, 0], p[:, None, 0] - rects[None, :, 2])
            dy = np.maximum(rects[None, :, 1] - p[:, None, 1], p[:, None, 1] - rects[None, :, 3])
            outside = np.hypot(np.maximum(dx, 0.0), np.maximum(dy, 0.0))
            sdf = outside + np.minimum(np.maximum(dx, dy), 0.0)
            out[a : a + step] = sdf.min(axis=1)
        return np.minimum(wall, out)


def grid_layout(name: str, frame: GridFrame) -> GridLayout:
    """The layout of an occupancy grid: walls = the map's bounding box, one rectangle
    obstacle ``occupied_<k>`` per merged block of blocked cells."""
    rects = cell_rectangles(frame.blocked)
    obstacles = []
    for k, (r0, c0, r1, c1) in enumerate(rects):
        xa, ya, xb, yb = frame.cell_bounds(r0, c0, r1, c1)
        polygon = np.array([[xa, ya], [xb, ya], [xb, yb], [xa, yb]], dtype=np.float64)
        obstacles.append(Obstacle(name=f"occupied_{k}", kind="occupied", polygon=polygon))
    logger.info(
        "map %r: %dx%d cells of %s m, %d blocked, %d obstacle rectangles",
        name,
        frame.blocked.shape[1],
        frame.blocked.shape[0],
        fmt_num(frame.resolution),
        int(frame.blocked.sum()),
        len(obstacles),
    )
    return GridLayout(
        name=name, bounds=frame.bounds, obstacles=tuple(obstacles), stations=(), frame=frame
    )


# --------------------------------------------------------------------------- map YAMLs
def map_kind(doc: Any) -> str | None:
    """``"ros"`` or ``"magni"`` when a parsed YAML document is a map description (it has
    ``image`` and ``resolution``, plus ``origin`` or ``offset``), else None."""
    if not isinstance(doc, dict) or "image" not in doc or "walls" in doc:
        return None
    if "origin" in doc:
        return "ros"
    if "offset" in doc:
        return "magni"
    return "ros" if "resolution" in doc else None


def _number(doc: dict[str, Any], key: str, default: float | None = None) -> float:
    if key not in doc:
        if default is None:
            raise DataError(f"missing {key!r}")
        return default
    value = doc[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise DataError(f"{key!r} must be a finite number, got {value!r}")
    return float(value)


def _numbers(doc: dict[str, Any], key: str, n: int, what: str) -> list[float]:
    value = doc.get(key)
    if (
        not isinstance(value, list)
        or len(value) != n
        or any(isinstance(v, bool) or not isinstance(v, int | float) for v in value)
        or not all(math.isfinite(v) for v in value)
    ):
        raise DataError(f"{key!r} must be a list of {n} finite numbers {what}, got {value!r}")
    return [float(v) for v in value]


def _thresholds(doc: dict[str, Any]) -> tuple[bool, float, float]:
    negate = doc.get("negate", 0)
    if negate not in (0, 1) or isinstance(negate, float):
        raise DataError(f"'negate' must be 0 or 1, got {negate!r}")
    occupied = _number(doc, "occupied_thresh", DEFAULT_OCCUPIED_THRESH)
    free = _number(doc, "free_thresh", DEFAULT_FREE_THRESH)
    if not 0.0 <= free <= occupied <= 1.0:
        raise DataError(
            f"thresholds must satisfy 0 <= free_thresh <= occupied_thresh <= 1, got "
            f"free_thresh {fmt_num(free)}, occupied_thresh {fmt_num(occupied)}"
        )
    return bool(negate), occupied, free


def map_layout(doc: dict[str, Any], path: str | Path) -> GridLayout:
    """The :class:`GridLayout` of a ROS or THÖR-MAGNI map YAML ``doc`` read from ``path``
    (the image is resolved relative to it). Errors name the file and the key."""
    path = Path(path)
    kind = map_kind(doc)
    if kind is None:
        raise DataError("not a map description (needs 'image', 'resolution', 'origin'|'offset')")
    allowed = ROS_KEYS if kind == "ros" else MAGNI_KEYS
    unknown = sorted(set(doc) - allowed)
    if unknown:
        label = "ROS map_server" if kind == "ros" else "THÖR-MAGNI map"
        raise DataError(
            f"unknown keys {unknown} in a {label} YAML; expected some of {sorted(allowed)}"
        )
    image = doc["image"]
    if not isinstance(image, str) or not image.strip():
        raise DataError(f"'image' must be a file name, got {image!r}")
    resolution = _number(doc, "resolution")
    if resolution <= 0:
        raise DataError(f"'resolution' must be > 0 metres per pixel, got {fmt_num(resolution)}")
    negate, occupied, free = _thresholds(doc)
    image_path = Path(image) if Path(image).is_absolute() else path.parent / image
    if kind == "ros":
        mode = doc.get("mode", "trinary")
        if mode not in ("trinary", "scale"):
            raise DataError(
                f"'mode' {mode!r} is not supported; expected 'trinary' or 'scale' (both are "
                "thresholded with occupied_thresh / free_thresh)"
            )
        ox, oy, yaw = _numbers(doc, "origin", 3, "(x [m], y [m], yaw [rad])")
        if yaw != 0.0:
            raise DataError(
                f"'origin' yaw {fmt_num(yaw)} rad is not supported: only axis-aligned maps "
                "(yaw 0) load; rotate the image and set yaw to 0"
            )
    else:
        offset = _numbers(doc, "offset", 2, "(x, y) in pixels")
    if not image_path.is_file():
        raise FileNotFoundError(f"{path}: map image {image!r} not found (looked for {image_path})")
    grey, transparent = read_map_image(image_path)
    blocked = blocked_cells(
        grey, transparent, negate=negate, occupied_thresh=occupied, free_thresh=free
    )
    if kind == "magni":
        # Pixel (u, v) centred on ((u + offset) * res); its cell starts half a pixel lower.
        ox, oy = ((offset[0] - 0.5) * resolution, (offset[1] - 0.5) * resolution)
    if blocked.all():
        raise DataError(
            f"map image {image!r} has no free cell (occupied_thresh {fmt_num(occupied)}, "
            f"free_thresh {fmt_num(free)}, negate {int(negate)})"
        )
    name = str(doc.get("name", path.stem))
    frame = GridFrame(x0=ox, y0=oy, resolution=resolution, blocked=blocked)
    frame.blocked.setflags(write=False)
    return grid_layout(name, frame)


# --------------------------------------------------------------------------- auto
def data_extent(recordings: Sequence[Recording]) -> tuple[float, float, float, float] | None:
    """(xmin, ymin, xmax, ymax) [m] of every valid logged position, or None when none."""
    lows, highs = [], []
    for rec in recordings:
        pos = rec.positions[rec.valid]
        pos = pos[np.isfinite(pos).all(axis=1)]
        if len(pos):
            lows.append(pos.min(axis=0))
            highs.append(pos.max(axis=0))
    if not lows:
        return None
    lo, hi = np.min(lows, axis=0), np.max(highs, axis=0)
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def auto_layout(
    recordings: Sequence[Recording],
    *,
    margin: float = AUTO_MARGIN,
    min_size: float = AUTO_MIN_SIZE,
) -> Layout:
    """Layout ``auto``: walls ``margin`` [m] around the recordings' logged positions (each
    side at least ``min_size`` [m], centred on the data), no obstacles, stations or areas."""
    extent = data_extent(recordings)
    if extent is None:
        raise DataError("layout 'auto' needs logged positions; the recordings have none")
    bounds = []
    for lo, hi in ((extent[0], extent[2]), (extent[1], extent[3])):
        lo, hi = lo - margin, hi + margin
        if hi - lo < min_size:
            mid = (lo + hi) / 2
            lo, hi = mid - min_size / 2, mid + min_size / 2
        bounds.append((round(lo, 3), round(hi, 3)))
    (x0, x1), (y0, y1) = bounds
    return Layout(name=AUTO_LAYOUT, bounds=(x0, y0, x1, y1), obstacles=(), stations=())


# --------------------------------------------------------------------------- checks
@dataclass(frozen=True)
class ObstacleOverlap:
    """Logged samples inside a layout's obstacles.

    Attributes:
        n_inside: valid samples strictly inside an obstacle.
        n_samples: valid samples in total.
        first: (recording name, agent id, time [s], x [m], y [m]) of the first one, or None.
    """

    n_inside: int
    n_samples: int
    first: tuple[str, str, float, float, float] | None

    @property
    def share(self) -> float | None:
        """n_inside / n_samples (None without samples)."""
        return self.n_inside / self.n_samples if self.n_samples else None


def obstacle_overlap(recordings: Sequence[Recording], layout: Layout) -> ObstacleOverlap:
    """Count the valid logged samples of ``recordings`` that lie inside obstacles."""
    n_inside = n_samples = 0
    first = None
    for rec in recordings:
        valid = rec.valid & np.isfinite(rec.positions).all(axis=2)
        n_samples += int(valid.sum())
        if not layout.obstacles or not valid.any():
            continue
        agents, steps = np.nonzero(valid)
        inside = layout.inside_obstacle(rec.positions[agents, steps])
        n_inside += int(inside.sum())
        if first is None and inside.any():
            k = int(np.argmax(inside))
            a, s = int(agents[k]), int(steps[k])
            x, y = rec.positions[a, s]
            first = (rec.name, rec.ag_ids[a], float(rec.times[s]), float(x), float(y))
    return ObstacleOverlap(n_inside, n_samples, first)


def warn_obstacle_overlap(recordings: Sequence[Recording], layout: Layout) -> ObstacleOverlap:
    """:func:`obstacle_overlap`, logging a warning with the count when any sample is inside."""
    overlap = obstacle_overlap(recordings, layout)
    if overlap.n_inside and overlap.first is not None:
        name, agent, t, x, y = overlap.first
        logger.warning(
            "%d of %d logged samples (%.1f %%) lie inside obstacles of layout %r; first: "
            "recording %r, agent %r at t = %s s, (%s, %s) m",
            overlap.n_inside,
            overlap.n_samples,
            100.0 * (overlap.share or 0.0),
            layout.name,
            name,
            agent,
            fmt_num(t),
            fmt_num(round(x, 3)),
            fmt_num(round(y, 3)),
        )
    return overlap


def layout_files(path: str | Path) -> list[Path]:
    """The files a layout file reads: the file itself, plus the image of a map YAML
    (for fingerprints: a changed image changes the layout)."""
    import yaml

    path = Path(path)
    files = [path]
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError):
        return files
    if map_kind(doc) is not None and isinstance(doc.get("image"), str):
        image = Path(doc["image"])
        image = image if image.is_absolute() else path.parent / image
        if image.is_file():
            files.append(image)
    return files
