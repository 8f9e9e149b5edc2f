"""Target 5: the capsules model's step at grid-64 with DAQP, the point-to-link rows (12 per robot
pair, the package's Builder) against the earlier one-closest-point-row-per-link-pair form (4 per
robot pair, bench.baselines.LinkPairBuilder, the same compiled kernels but the rows).

Both run the same closed loop (simulate, cull on, STEPS steps) in alternating rounds; the step
time is simulate's own step_ns after WARMUP steps, pooled over the rounds. The two loops follow
slightly different paths (different rows bind), so their QPs are not the same ones: the ratio is
of the whole step as a user of each model sees it. Both run the Python loop (the compiled loop
runs the package's Builder only). `python -m bench.capsules` runs this alone
and prints its section of speed.md (bench.report.capsules_report).
"""

from __future__ import annotations

import argparse

import numpy as np

from scara_qp import Builder, simulate
from scara_qp.backends import make_backend

from .baselines import LinkPairBuilder
from .common import load, med_us, p95_us

SCENARIO = "grid-64"
# 1 s: the first meetings of vertical neighbours (at 1/8 of the 5 s period) bind rows
STEPS, WARMUP, ROUNDS = 1000, 50, 3
FORMS = {"point_to_link": Builder, "link_pairs": LinkPairBuilder}


def capsules_study(rounds: int = ROUNDS, steps: int = STEPS, warmup: int = WARMUP) -> dict:
    sc = load(SCENARIO, (f"duration={steps * 0.001:g}", 'safety.model="capsules"'))
    for cls in FORMS.values():  # compile caches, imports
        simulate(sc, make_backend("daqp"), steps=20, builder=cls(sc), compiled=False)
    keep = slice(warmup, None)
    got: dict[str, dict[str, list]] = {k: {} for k in FORMS}
    for _ in range(rounds):
        for key, cls in FORMS.items():
            tr = simulate(sc, make_backend("daqp"), builder=cls(sc), compiled=False)
            for name, v in (
                ("step", tr.step_ns[keep]),
                ("build", tr.build_ns[keep]),
                ("solve", tr.solve_ns[keep]),
                ("rows", tr.rows[keep]),
                ("active", tr.active[keep]),
                ("clearance", tr.min_link_clearance),
            ):
                got[key].setdefault(name, []).append(v)
    out: dict = {
        "name": SCENARIO,
        "scenario": f"{SCENARIO} (capsules, cull on), {steps} steps, warm-up {warmup}",
        "rounds": rounds,
        "candidates": {k: int(cls(sc).n_candidates) for k, cls in FORMS.items()},
    }
    for key, g in got.items():
        pooled = {name: np.concatenate(v) for name, v in g.items()}
        out[key] = {
            "step_us": med_us(pooled["step"]),
            "step_us_p95": p95_us(pooled["step"]),
            "step_us_round_medians": [med_us(v) for v in g["step"]],
            "build_us": med_us(pooled["build"]),
            "solve_us": med_us(pooled["solve"]),
            "rows_mean": float(pooled["rows"].mean()),
            "active_mean": float(pooled["active"].mean()),
            "min_link_clearance_m": float(pooled["clearance"].min()),
        }
    out["ratio_step"] = out["point_to_link"]["step_us"] / out["link_pairs"]["step_us"]
    out["ratio_step_round_max"] = max(
        a / b
        for a, b in zip(
            out["point_to_link"]["step_us_round_medians"],
            out["link_pairs"]["step_us_round_medians"],
            strict=True,
        )
    )
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.capsules", description=__doc__.split("\n")[0])
    p.add_argument("--rounds", type=int, default=ROUNDS)
    p.add_argument("--steps", type=int, default=STEPS)
    args = p.parse_args(argv)
    from .report import capsules_report

    print("\n".join(capsules_report(capsules_study(args.rounds, args.steps), {})))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
