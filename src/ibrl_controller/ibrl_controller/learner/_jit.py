"""numba compilation of the learner's hot kernels (one core: no parallel=True).

Kernels are compiled once per machine and cached on disk (``cache=True``: next to the source,
or in NUMBA_CACHE_DIR). Where no cache location can be written, numba refuses ``cache=True`` at
decoration time; the kernels are then compiled in memory in every process (slower start, same
results). IBRL_NO_NUMBA_CACHE=1 forces that fallback (tests).
"""

from __future__ import annotations

import os
import warnings

import numba


def njit(fn=None, *, inline: bool = False):
    """numba.njit(cache=True) with the in-memory fallback described above. ``inline``: a small
    helper called in an inner loop, inlined into its callers at compile time (numba's
    inline="always"; a plain call between compiled functions costs ~10 ns, more than the
    helper's own arithmetic)."""
    if fn is None:
        return lambda f: njit(f, inline=inline)
    opts = {"nogil": True, "inline": "always" if inline else "never"}
    if os.environ.get("IBRL_NO_NUMBA_CACHE") != "1":
        try:
            return numba.njit(cache=True, **opts)(fn)
        except RuntimeError as exc:  # "cannot cache function ...: no locator available"
            warnings.warn(f"numba cache unavailable, compiling in memory: {exc}", stacklevel=2)
    return numba.njit(cache=False, **opts)(fn)
