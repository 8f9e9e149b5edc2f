"""C functions called from compiled code by address: the monotonic clock and DAQP's entry.

numba calls a ctypes function held in a global, but then will not cache the kernel (the address
is a constant of the process). These intrinsics take the address as an ordinary integer
argument instead, so the kernels that use them cache like any other.
"""

from __future__ import annotations

import ctypes
import functools

import numpy as np

from .jit import HAVE_NUMBA, njit

CLOCK_MONOTONIC = 1  # Linux's id; time.perf_counter_ns reads the same clock there


@functools.cache
def clock_address() -> int:
    """The address of libc's clock_gettime (0 where there is none: no compiled loop)."""
    try:
        return ctypes.cast(ctypes.CDLL(None).clock_gettime, ctypes.c_void_p).value or 0
    except (OSError, AttributeError):
        return 0


if HAVE_NUMBA:
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic

    @intrinsic
    def call_ppp(typingctx, address, a, b, c):
        """int f(void *a, void *b, void *c) at `address`, every argument an integer."""

        def codegen(context, builder, signature, args):
            word = ir.IntType(64)
            fn = ir.FunctionType(ir.IntType(32), [word, word, word])
            target = builder.inttoptr(args[0], fn.as_pointer())
            return builder.call(target, list(args[1:]))

        return types.int32(types.int64, types.int64, types.int64, types.int64), codegen

    @intrinsic
    def call_ip(typingctx, address, a, b):
        """int f(int a, void *b) at `address`."""

        def codegen(context, builder, signature, args):
            word, small = ir.IntType(64), ir.IntType(32)
            fn = ir.FunctionType(small, [small, word])
            target = builder.inttoptr(args[0], fn.as_pointer())
            return builder.call(target, [builder.trunc(args[1], small), args[2]])

        return types.int32(types.int64, types.int64, types.int64), codegen

    @njit
    def now_ns(address, stamp):
        """CLOCK_MONOTONIC [ns] through clock_gettime at `address`; stamp (2,) int64 scratch."""
        call_ip(address, CLOCK_MONOTONIC, stamp.ctypes.data)
        return stamp[0] * 1_000_000_000 + stamp[1]


def stamp_buffer() -> np.ndarray:
    """Scratch for now_ns: a struct timespec (two 64-bit words)."""
    return np.zeros(2, dtype=np.int64)
