"""Resource limits: the largest inputs thor-sim accepts, checked before anything is allocated.

Every limit bounds memory or time by the size of an input value, not by what the machine
happens to have: a map image, a layout's walls, a planner's sample count, the observation's
people. Each is checked where the value is read, before the arrays it sizes are built, and
an input beyond it is refused with a one-line error naming the file and key, the value and
the limit (``docs/formats-maps.md``, ``docs/formats.md``). The values leave a wide margin
above real use (the THÖR-MAGNI lab is 20 m x 8 m, a map of it at 1 cm per pixel 2000 x 800
pixels, about ten people at once).
"""

from __future__ import annotations

from typing import Final

MAX_MAP_PIXELS: Final[int] = 16_000_000
"""Largest map image, width x height pixels (e.g. 4000 x 4000), read from the image's
header before its pixels are decoded (this also stops decompression bombs: a small PNG
of a huge image)."""

MIN_MAP_RESOLUTION: Final[float] = 0.001
"""Smallest map resolution [m per pixel] (1 mm; the THÖR-MAGNI maps use 1 cm)."""

MAX_LAYOUT_SIDE: Final[float] = 200.0
"""Longest side of a layout's walls [m] (plain layouts, maps and ``auto``)."""

MAX_LAYOUT_AREA: Final[float] = 10_000.0
"""Largest area inside a layout's walls [m²] (e.g. 100 m x 100 m, 200 m x 50 m): the
5 cm clearance grid and the 10 cm planning grid are sized by it."""

MAX_OBSTACLES: Final[int] = 5_000
"""Most obstacles of a layout (a map: merged rectangles of blocked cells, counted before
they are built)."""

MAX_POLYGON_VERTICES: Final[int] = 1_000
"""Most vertices of one obstacle polygon (the self-intersection check is quadratic)."""

MAX_STATIONS: Final[int] = 1_000
"""Most stations plus areas of a layout."""

MAX_N_PEOPLE: Final[int] = 256
"""Largest ``n_people`` (people in the observation) of the env config."""

MAX_N_RAYS: Final[int] = 4_096
"""Largest ``n_rays`` (range readings in the observation) of the env config."""

MAX_PLANNER_SAMPLES: Final[int] = 10_000
"""Largest ``n_samples`` (``predictive-mpc``: sequences per round) and largest number of
candidate commands of ``predictive-sampler`` (grid plus ``n_random``)."""

MAX_PLANNER_ITERATIONS: Final[int] = 100
"""Largest ``iterations`` (``predictive-mpc``: MPPI rounds per decision)."""

MAX_GENERATED_RUNS: Final[int] = 1_000
"""Most recording runs ``data generate --runs`` simulates (the default set has 9)."""

MAX_GENERATED_DURATION: Final[float] = 3_600.0
"""Longest simulated run [s] of the generator (the default runs are about 4 minutes)."""

MAX_YAML_NODES: Final[int] = 1_000_000
"""Most values a YAML file may hold once its aliases are expanded (``*name`` repeats the
anchored value: nested aliases could make a small file describe an enormous document)."""
