"""numba, optional and loaded on first use: importing the simulator never pays for it (the ROS nodes do
not use the kernels), and without numba, with a broken install, or with BEARING_AS_NUMBA=0 in the
environment, the numpy forms are used."""
from __future__ import annotations

import functools
import os
import sys

_disabled = False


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
    return not _disabled and _numba() is not None


def disable(why: BaseException) -> None:
    """A kernel failed to compile (e.g. a distribution's numba that does not match its llvmlite): say so in
    one line and use the numpy forms from now on."""
    global _disabled
    if not _disabled:
        print(f"bearing_as_sim: numba kernels disabled, using numpy ({type(why).__name__}: "
              f"{str(why).splitlines()[0] if str(why) else ''})", file=sys.stderr)
    _disabled = True


_kernels = {}   # fn -> its compiled form (a dict look-up: the engines ask for each kernel every step)


def _jit(fn):
    return _numba().njit(cache=True, nogil=True, error_model="numpy")(fn)


def compiled(fn):
    """fn compiled in nopython mode, cached on disk by numba (the first process compiles, ~5 s; later ones
    load the machine code); None without numba."""
    if _disabled:
        return None
    kernel = _kernels.get(fn)
    if kernel is None:
        if _numba() is None:
            return None
        kernel = _kernels[fn] = _jit(fn)
    return kernel
