"""Reading an occupancy-map image (PGM ``P5``/``P2``, or anything Pillow reads) and
thresholding it into blocked cells (occupied or unknown)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from thor_sim.data.errors import DataError, fmt_num
from thor_sim.limits import MAX_MAP_PIXELS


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


def _pgm_size(data: bytes, file: str) -> tuple[int, int]:
    (width, height), _ = _pgm_tokens(data, 2, file)
    return width, height


def image_size(path: str | Path) -> tuple[int, int]:
    """(width, height) [pixels] of a map image, read from its header (nothing decoded).

    Raises :class:`DataError` naming the file when the image has more than
    :data:`~thor_sim.limits.MAX_MAP_PIXELS` pixels (or so many that Pillow refuses even to
    open it).
    """
    path = Path(path)
    file = str(path)
    with path.open("rb") as fh:
        head = fh.read(2)
    if head in (b"P5", b"P2"):
        width, height = _pgm_size(path.read_bytes(), file)
    else:
        try:
            from PIL import Image, UnidentifiedImageError
        except ImportError:  # pragma: no cover - Pillow ships with matplotlib
            raise DataError("reading a non-PGM map image needs Pillow", file=file) from None
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", Image.DecompressionBombWarning)
                with Image.open(path) as image:
                    width, height = image.size
        except Image.DecompressionBombError:
            raise DataError(
                f"map image has more than {2 * (Image.MAX_IMAGE_PIXELS or 0)} pixels; at most "
                f"{MAX_MAP_PIXELS} are allowed (thor_sim.limits.MAX_MAP_PIXELS)",
                file=file,
            ) from None
        except (UnidentifiedImageError, OSError) as exc:
            raise DataError(f"cannot read map image: {exc}", file=file) from None
    if width * height > MAX_MAP_PIXELS:
        raise DataError(
            f"map image is {width} x {height} = {width * height} pixels; at most "
            f"{MAX_MAP_PIXELS} are allowed (thor_sim.limits.MAX_MAP_PIXELS): crop it or "
            "lower its resolution",
            file=file,
        )
    return width, height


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
    image_size(path)  # the pixel limit, before anything is decoded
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
            rgba = np.asarray(image.convert("RGBA"))
    except (UnidentifiedImageError, OSError) as exc:
        raise DataError(f"cannot read map image: {exc}", file=str(path)) from None
    # the mean of the colour channels: their exact integer sum / 3 (as float64's mean gives)
    grey = rgba[..., :3].sum(axis=2, dtype=np.int64) / 3.0
    return grey, rgba[..., 3] == 0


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
