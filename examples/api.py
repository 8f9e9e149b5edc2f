"""The Python API in a few lines: one run, its tables and figures, a QP export.

    python examples/api.py [OUT_DIR] [DURATION]

Runs paper-encounter (DURATION seconds, default the scenario's 10 s) with DAQP and with the
paper's network at k0 = 1e3, prints the headline metrics, writes each run's files, the paper's
panels and the two runs overlaid (PNG and PDF), and the QP sequence as a pickle-free .npz.
"""

import sys
from pathlib import Path

import numpy as np

import scara_qp

out = Path(sys.argv[1] if len(sys.argv) > 1 else "example-out")
overrides = [f"duration={sys.argv[2]}"] if len(sys.argv) > 2 else []

runs = {}
for backend in ("daqp", "rnn:k0=1e3"):
    result = scara_qp.run("paper-encounter", backend=backend, overrides=overrides)
    runs[backend] = result
    m = result.summary
    print(
        f"{backend}: tracking RMS {m['tracking_rms'] * 1e3:.3g} mm, min point distance "
        f"{m['min_point_distance'] * 1e3:.3g} mm, median solve {m['solve_us_median']:.3g} us"
    )
    result.save(out / result.record.backend.replace(":", "_"))  # the canonical spec names it

daqp = runs["daqp"]
worst = daqp.trace.assign(
    err=np.hypot(daqp.trace.x - daqp.trace.x_ref, daqp.trace.y - daqp.trace.y_ref)
)
print(worst.groupby("robot")["err"].max().rename("max tracking error [m]").to_string())
print(daqp.steps["status"].value_counts().to_string())

fig = scara_qp.plots.paper_panels(daqp.record)
scara_qp.plots.save(fig, out / "daqp_panels", ["png", "pdf"])
fig = scara_qp.plots.compare_panels({k: r.record for k, r in runs.items()})
scara_qp.plots.save(fig, out / "compare", ["png", "pdf"])

sc = scara_qp.load("paper-encounter", overrides)
trace = scara_qp.simulation.simulate(sc, scara_qp.make_backend("daqp"), keep_qps=True)
scara_qp.write_qps(trace, out / "qps.npz")
with np.load(out / "qps.npz", allow_pickle=False) as qps:
    print(f"{qps['t'].size} QPs, {qps['h'].size} rows in all -> {out / 'qps.npz'}")
