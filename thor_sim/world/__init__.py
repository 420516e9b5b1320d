"""The warehouse world: layout, pymunk replay, rendering."""

import thor_sim.kernel_cache  # noqa: F401 - before any kernel: numba's cache keyed on every kernel file
