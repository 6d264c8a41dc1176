"""numba, optional and loaded on first use: importing the simulator never pays for it (the ROS nodes do
not use the kernels), and without numba, with a broken install, or with BEARING_AS_NUMBA=0 in the
environment, the numpy forms are used."""
from __future__ import annotations

import functools
import os


@functools.lru_cache(maxsize=None)
def _numba():
    if os.environ.get("BEARING_AS_NUMBA", "1").strip() == "0":
        return None
    try:
        import numba
    except Exception:  # noqa: BLE001 - missing or broken: fall back to numpy, same results
        return None
    return numba


def available() -> bool:
    return _numba() is not None


@functools.lru_cache(maxsize=None)
def compiled(fn):
    """fn compiled in nopython mode, cached on disk by numba (the first process compiles, ~5 s; later ones
    load the machine code); None without numba."""
    nb = _numba()
    return None if nb is None else nb.njit(cache=True, nogil=True, error_model="numpy")(fn)
