"""numba's njit where numba is installed; elsewhere the same functions run as plain Python."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

try:
    import numba

    HAVE_NUMBA = True
except ImportError:  # correct but slow: the kernels then run interpreted
    HAVE_NUMBA = False


def njit(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Compile fn in nopython mode with an on-disk cache (identity without numba)."""
    return numba.njit(cache=True)(fn) if HAVE_NUMBA else fn
