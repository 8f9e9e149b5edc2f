"""DAQP's C entry point daqp_quadprog, called through ctypes on buffers kept between steps.

daqp.solve (the Cython wrapper) spends about 2.5 us of each call parsing its 22 arguments and
making fresh arrays, around a solve that takes DAQP under 1 us at N = 3. The extension module
exports daqp_quadprog(result, problem, settings); called on structs whose pointers never change,
what is left around the solve is one ctypes call and reading the result (about 1.5 us; both
measured in results/speed.md). The struct layouts are daqp 0.11's:

    DAQPProblem   int n, m, ms; double *H, *f, *A, *bupper, *blower; int *sense, *break_points;
                  int nh, problem_type
    DAQPSettings  double primal_tol, dual_tol, zero_tol, pivot_tol, progress_tol;
                  int cycle_tol, iter_limit; ... (filled by daqp_default_settings)
    DAQPResult    double *x, *lam, fval, soft_slack; int exitflag, iter, nodes;
                  double solve_time, setup_time

`load` returns None, and the daqp backend uses daqp.solve, unless daqp is 0.11.x, exports both
functions, its default settings read back where this layout puts them, and two check QPs
(one solved, one stopped by iter_limit) give daqp.solve's answers bit for bit.
"""

from __future__ import annotations

import ctypes
import functools
from importlib import metadata

import numpy as np

# Where the layouts above put the settings the backend sets (daqp.solve's keyword names: word
# index in the struct viewed as that type) and the result's fields (int32 / float64 words).
SETTINGS = {
    "primal_tol": (np.float64, 0),
    "dual_tol": (np.float64, 1),
    "iter_limit": (np.int32, 11),
}
EXITFLAG, ITER, SOLVE_TIME, SETUP_TIME = 8, 9, 6, 7
# Struct buffers are larger than the structs, so a field a patch release appends stays in them.
WORDS = 64


class Direct:
    """One DAQP problem and result over kept arrays: H (n, n), f (n,), A (rows, n) storage,
    bupper, blower, sense (ms + rows,), the first ms of them simple bounds on x[:ms].
    solve(m) solves with the first m - ms rows of A into x (n,) and lam (m,)."""

    def __init__(self, quadprog, settings: np.ndarray, ms: int, *arrays: np.ndarray) -> None:
        H, f, A, bupper, blower, sense = arrays
        n = f.shape[0]
        self._arrays = arrays  # the structs point into these: keep them alive
        self.x, self.lam = np.zeros(n), np.zeros(bupper.shape[0])
        self.problem = np.zeros(WORDS, dtype=np.int64)
        self.problem_ints = self.problem.view(np.int32)
        self.problem_ints[0], self.problem_ints[2] = n, ms
        self.problem[2:8] = [a.ctypes.data for a in arrays]
        self.result = np.zeros(WORDS)
        self.result.view(np.int64)[:2] = self.x.ctypes.data, self.lam.ctypes.data
        self.result_ints = self.result.view(np.int32)
        self.settings = settings
        self._call = functools.partial(
            quadprog, self.result.ctypes.data, self.problem.ctypes.data, settings.ctypes.data
        )

    def solve(self, m: int) -> tuple[int, int, float]:
        """(exitflag, iterations, solve + setup time [s]) with m constraints in all; the answer
        is in x and lam[:m] until the next call."""
        self.problem_ints[1] = m
        self._call()
        ints, own = self.result_ints, self.result.item(SOLVE_TIME) + self.result.item(SETUP_TIME)
        return ints.item(EXITFLAG), ints.item(ITER), own

    def kernel_arrays(self) -> tuple[np.ndarray, ...]:
        """What compiled code needs to call DAQP on this problem (daqp.solve_compiled): the
        problem struct as int32 words, the result struct as float64 and as int32 words, x, lam
        and the settings struct."""
        return self.problem_ints, self.result, self.result_ints, self.x, self.lam, self.settings


class API:
    """The two exported functions and DAQP's default settings."""

    def __init__(self, lib: ctypes.CDLL) -> None:
        self.quadprog = lib.daqp_quadprog
        self.quadprog.argtypes, self.quadprog.restype = [ctypes.c_void_p] * 3, ctypes.c_int
        self.address = ctypes.cast(self.quadprog, ctypes.c_void_p).value  # for compiled calls
        fill = lib.daqp_default_settings
        fill.argtypes, fill.restype = [ctypes.c_void_p], None
        self.defaults = np.zeros(WORDS)
        fill(self.defaults.ctypes.data)

    def settings(self, given: dict[str, float]) -> np.ndarray:
        """A settings struct: the defaults with `given` written in, keyed by daqp.solve's
        keyword names (as daqp.daqp_settings makes them; SETTINGS lists those known)."""
        s = self.defaults.copy()
        for key, value in given.items():
            kind, word = SETTINGS[key]
            s.view(kind)[word] = value
        return s

    def default(self, key: str) -> float:
        """DAQP's default for one of SETTINGS, read where the layout puts it."""
        kind, word = SETTINGS[key]
        return self.defaults.view(kind)[word].item()

    def direct(self, settings: np.ndarray, ms: int, *arrays: np.ndarray) -> Direct:
        return Direct(self.quadprog, settings, ms, *arrays)


@functools.cache
def load() -> API | None:
    """The checked C API of the installed daqp, or None (see the module docstring)."""
    try:
        import daqp

        if not metadata.version("daqp").startswith("0.11."):
            return None
        api = API(ctypes.CDLL(daqp.__file__))
    except (ImportError, OSError, AttributeError, metadata.PackageNotFoundError):
        return None
    documented = {"primal_tol": 1e-6, "dual_tol": 1e-12, "iter_limit": 10000}
    if any(api.default(key) != value for key, value in documented.items()):
        return None
    return api if _agrees(api, daqp.solve) else None


def _agrees(api: API, solve) -> bool:
    """A 6-variable QP with 4 rows, 2 of them binding (3 iterations), solved by both paths:
    default settings, then iter_limit = 1 (DAQP stops early). Same x, exitflag and iterations,
    and the same lam where DAQP defines it (an optimal exit)."""
    rng = np.random.default_rng(7)
    n, m = 6, 4
    R = rng.normal(size=(n, n))
    H, f, A = R @ R.T + np.eye(n), rng.normal(size=n), rng.normal(size=(m, n))
    bu = np.concatenate([np.full(n, 0.5), 0.1 * rng.normal(size=m)])
    bl = np.concatenate([np.full(n, -0.5), np.full(m, -1e30)])
    sense = np.zeros(n + m, dtype=np.intc)
    for given in ({}, {"iter_limit": 1}):
        x, _, flag, info = solve(H, f, A, bu, bl, sense, **given)
        direct = api.direct(api.settings(given), n, H, f, A, bu, bl, sense.copy())
        flag2, its2, _ = direct.solve(n + m)
        same = np.array_equal(x, direct.x) and (flag < 0 or np.array_equal(info["lam"], direct.lam))
        if not (same and flag == flag2 and info["iterations"] == its2):
            return False
    return True
