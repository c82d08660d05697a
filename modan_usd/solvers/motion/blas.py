"""Run small dense linear algebra on one BLAS thread.

The solvers make thousands of calls on matrices of tens of rows. OpenBLAS
wakes its thread pool even for these, and on a busy machine (or one core)
waiting for the pool costs far more than the arithmetic: a 270 x 270 banded
Cholesky took 35 ms with the pool and 0.14 ms without it. While a solver
runs, :func:`single_blas_thread` asks every loaded OpenBLAS for one thread
in the calling thread only (``openblas_set_num_threads_local``, OpenBLAS >=
0.3.27) and restores the old count after; where that entry point does not
exist it does nothing. ``threadpoolctl`` does the same more generally.
"""

from __future__ import annotations

import ctypes
from collections.abc import Iterator
from contextlib import contextmanager
from functools import lru_cache


@lru_cache(maxsize=1)
def _setters() -> tuple[ctypes._CFuncPtr, ...]:
    found = []
    try:
        with open("/proc/self/maps") as maps:
            paths = sorted({line.split()[-1] for line in maps if "openblas" in line.lower() and "/" in line})
    except OSError:
        return ()
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
            setter = lib.openblas_set_num_threads_local
        except (OSError, AttributeError):
            continue
        setter.argtypes = [ctypes.c_int]
        setter.restype = ctypes.c_int
        found.append(setter)
    return tuple(found)


@contextmanager
def single_blas_thread() -> Iterator[None]:
    """Limit every loaded OpenBLAS to one thread for the calling thread while the block runs."""
    import numpy  # noqa: F401  (load numpy's and scipy's BLAS before looking for them)
    import scipy.linalg  # noqa: F401

    setters = _setters()
    previous = [setter(1) for setter in setters]
    try:
        yield
    finally:
        for setter, count in zip(setters, previous, strict=True):
            setter(max(int(count), 1))
