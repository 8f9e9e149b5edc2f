"""duet-N:seed=S: N SCARAs in a row, 0.5 m apart; robots 2k and 2k + 1 reach towards each
other and run the same circle in opposite directions, so each pair meets twice a period. The
seed draws each pair's circle radius, period and phase (numpy's PCG64 seeded by (N, S))."""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np

from scara_qp import ConfigError, Family

ROBOTS = (2, 16)
SPACING = 0.5  # [m] between neighbouring bases


def duet(n: int, seed: int, src: str) -> dict[str, Any]:
    """The raw scenario table of duet-N:seed=S (the same fields as a scenario TOML file)."""
    if not ROBOTS[0] <= n <= ROBOTS[1]:
        raise ConfigError(src, "", f"N must be in {ROBOTS[0]}..{ROBOTS[1]}, got {n}")
    rng = np.random.default_rng([n, seed])
    robots = []
    for k in range(n):
        if k % 2 == 0:  # a new pair: its shared circle between the two bases
            radius, period = rng.uniform(0.06, 0.1), rng.uniform(4.0, 6.0)
            phase = rng.uniform(-0.3, 0.3)
            center = [SPACING * k + 0.3, 0.3]
        left = k % 2 == 0
        robots.append(
            {
                "base": [SPACING * k, 0.0],
                "links": [0.3, 0.25],
                "elbow": "positive" if left else "negative",
                "trajectory": {
                    "kind": "circle",
                    "center": center,
                    "radius": float(radius),
                    "period": float(period),
                    "phase": float(phase + (0.0 if left else math.pi)),
                    "direction": "ccw" if left else "cw",
                },
            }
        )
    return {
        "name": f"duet-{n}:seed={seed}",
        "description": f"Example plugin family: {n} SCARAs, pairs sharing one circle.",
        "dt": 0.001,
        "duration": 5.0,
        "safety": {"model": "points", "d0": 0.03, "gain": 10.0},
        "control": {"feedback_gain": 5.0, "regularization": 1e-3, "qdot_max": 3.0},
        "robots": robots,
    }


DUET = Family(
    name="duet",
    pattern=re.compile(r"duet-(\d+)(?::seed=(\d+))?"),
    build=lambda m, src: duet(int(m.group(1)), int(m.group(2) or 0), src),
    describe=f"duet-N[:seed=S] (N = {ROBOTS[0]}..{ROBOTS[1]}; example plugin)",
    robots=ROBOTS,
)
