"""The leaner solver wrappers against the solvers' public Python API on the same recorded
closed-loop QP sequence: the same answers bit for bit."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from scara_qp import make_backend, simulate
from scara_qp.backends.osqp import OSQP
from scara_qp.backends.patterns import triu_values
from scara_qp.model import scenario


@cache
def recorded(spec: str, steps: int) -> tuple:
    sc = scenario.load(spec)
    return tuple(simulate(sc, make_backend("daqp"), steps=steps, keep_qps=True).qps)


class PublicOSQP(OSQP):
    """The OSQP backend through osqp's public OSQP.update and OSQP.solve (as before)."""

    def _update(self, qp) -> None:
        self._solver.update(q=qp.f, l=self._l, u=self._u, Px=triu_values(qp.H_blocks), Ax=self._Ax)

    def _run(self):
        res = self._solver.solve(raise_error=False)
        return res.info, res.x, res.y


@pytest.mark.parametrize(("spec", "steps"), [("paper-encounter", 3000), ("grid-16", 300)])
def test_osqp_through_its_extension_is_its_public_api(spec: str, steps: int) -> None:
    pytest.importorskip("osqp")
    lean, public = make_backend("osqp"), PublicOSQP()
    assert getattr(lean, "_solver", None) is None  # (workspace made on the first solve)
    active = 0
    for qp in recorded(spec, steps):
        a, b = lean.solve(qp), public.solve(qp)
        assert a.status is b.status and a.iterations == b.iterations
        for key in ("x", "z", "z_box"):
            assert np.array_equal(getattr(a, key), getattr(b, key)), key
        active += bool((a.z > 0).any())
    assert active > 0
    assert hasattr(lean._solver, "_solver")  # the extension path ran, not the fallback
