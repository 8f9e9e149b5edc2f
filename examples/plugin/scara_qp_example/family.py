"""jitter-N:seed=S: N SCARAs in a row, 0.45 m apart, each end effector on a circle about its
own base, neighbours half a period apart on opposite elbow branches (as scara-qp's line-N), with
each circle's radius and phase drawn from the seed (numpy's PCG64 seeded by (N, S)): radius
0.20 .. 0.235 m, so neighbours come 0.45 - r_i - r_j (-2 .. 5 cm) close once a period."""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np

from scara_qp import ConfigError, Family

ROBOTS = (2, 16)
SPACING, PERIOD = 0.45, 5.0  # [m] between neighbouring bases, [s] of every circle


def jitter(n: int, seed: int, src: str) -> dict[str, Any]:
    """The raw scenario table of jitter-N:seed=S (the fields of a scenario TOML file)."""
    if not ROBOTS[0] <= n <= ROBOTS[1]:
        raise ConfigError(src, "", f"N must be in {ROBOTS[0]}..{ROBOTS[1]}, got {n}")
    rng = np.random.default_rng([n, seed])
    radius, shift = rng.uniform(0.2, 0.235, n), rng.uniform(-0.2, 0.2, n)
    robots = [
        {
            "base": [SPACING * k, 0.0],
            "links": [0.3, 0.25],
            "elbow": "positive" if k % 2 else "negative",
            "trajectory": {
                "kind": "circle",
                "center": [SPACING * k, 0.0],
                "radius": float(radius[k]),
                "period": PERIOD,
                "phase": math.pi / 4 + math.pi * (k % 2) + float(shift[k]),
                "direction": "ccw",
            },
        }
        for k in range(n)
    ]
    return {
        "name": f"jitter-{n}:seed={seed}",
        "description": f"Example plugin family: {n} SCARAs in a row, circles drawn by seed.",
        "dt": 0.001,
        "duration": PERIOD,
        "safety": {"model": "capsules", "d0": 0.03, "gain": 10.0},  # links guarded
        "control": {"feedback_gain": 5.0, "regularization": 1e-3, "qdot_max": 3.0},
        "robots": robots,
    }


JITTER = Family(
    name="jitter",
    pattern=re.compile(r"jitter-(\d+)(?::seed=(\d+))?"),
    build=lambda m, src: jitter(int(m.group(1)), int(m.group(2) or 0), src),
    describe=f"jitter-N[:seed=S] (N = {ROBOTS[0]}..{ROBOTS[1]}; example plugin)",
    spell=lambda m: f"jitter-{int(m.group(1))}:seed={int(m.group(2) or 0)}",  # the one spelling
    robots=ROBOTS,
)
