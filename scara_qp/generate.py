"""Generated scenario families line-N and grid-N: N robots whose workspaces overlap, each
meeting its neighbours, for scaling studies (N = 2 .. 128).

Robots sit on a grid of spacing SPACING (one row for line-N, ceil(sqrt N) columns for grid-N).
Each end effector runs a counter-clockwise circle of radius RADIUS about its own base;
neighbours (horizontal or vertical) are half a period apart and on opposite elbow branches, in
a checkerboard. Two neighbours' end effectors then face each other once per period,
SPACING - 2 RADIUS = 1 cm apart, inside d0 = 3 cm: every neighbour pair binds its barrier.
Horizontal neighbours face each other at angles 0 or pi, vertical ones at pi/2 or 3 pi/2; every
arm starts at pi/4 (or 5 pi/4), so the first vertical meeting comes after 1/8 of a period and
the first horizontal one after 3/8 (line-N: t = 1.875 s). The opposite elbow branches keep the
links of neighbours from crossing at the start (diagonal neighbours are translated copies of
each other and keep their distance).
"""

from __future__ import annotations

import math
from typing import Any

from .errors import ConfigError

SPACING, RADIUS, LINKS, PERIOD = 0.45, 0.22, [0.3, 0.25], 5.0
N_MIN, N_MAX = 2, 128


def generated(family: str, n: int, src: str) -> dict[str, Any]:
    """The raw scenario table of line-N or grid-N."""
    if not N_MIN <= n <= N_MAX:
        raise ConfigError(src, "", f"N must be in {N_MIN}..{N_MAX}, got {n}")
    cols = n if family == "line" else math.ceil(math.sqrt(n))
    robots = []
    for k in range(n):
        row, col = divmod(k, cols)
        base = [col * SPACING, row * SPACING]
        odd = (row + col) % 2
        phase = math.pi / 4 + math.pi * odd
        robots.append(
            {
                "base": base,
                "links": list(LINKS),
                "elbow": "positive" if odd else "negative",
                "trajectory": {
                    "kind": "circle",
                    "center": base,
                    "radius": RADIUS,
                    "period": PERIOD,
                    "phase": phase,
                    "direction": "ccw",
                },
            }
        )
    shape = f"one row of {n}" if family == "line" else f"{cols} columns"
    return {
        "name": f"{family}-{n}",
        "description": (
            f"Generated: {n} SCARAs on a grid ({shape}, spacing {SPACING} m), circles of radius "
            f"{RADIUS} m about their bases, neighbours half a period apart so that each pair of "
            "horizontal or vertical neighbours comes within 1 cm once per period (d0 = 3 cm)."
        ),
        "dt": 0.001,
        "duration": PERIOD,
        "safety": {"model": "points", "d0": 0.03, "gain": 10.0},
        "control": {"feedback_gain": 5.0, "regularization": 1e-3, "qdot_max": 3.0},
        "robots": robots,
    }
