"""Closest points and distances between 2-D line segments [m]: one scalar kernel (compiled), an
array wrapper over it."""

from __future__ import annotations

import math

import numpy as np

from ..core.jit import njit

# A segment whose squared length is at most this fraction of the pair's squared scale is a point.
_DEGENERATE_TOL = 1e-24
# Segments whose |sin(angle)| is at most this are parallel (below it the cross product is noise).
_PARALLEL_TOL = 1e-14


@njit
def closest_params(
    p0x: float,
    p0y: float,
    p1x: float,
    p1y: float,
    q0x: float,
    q0y: float,
    q1x: float,
    q1y: float,
) -> tuple[float, float]:
    """Parameters (s, t) in [0, 1] of the closest points p0 + s (p1 - p0), q0 + t (q1 - q0).

    Clamped algorithm of Ericson, Real-Time Collision Detection 5.1.9, with the line-line
    parameter from 2-D cross products. Non-parallel segments with interior closest points get
    the exact stationary point; parallel ones get s = 0 (then t clamped, s recomputed); a
    zero-length segment gets parameter 0. Always finite, deterministic.
    """
    d1x, d1y, d2x, d2y = p1x - p0x, p1y - p0y, q1x - q0x, q1y - q0y
    rx, ry = p0x - q0x, p0y - q0y
    a = d1x * d1x + d1y * d1y
    e = d2x * d2x + d2y * d2y
    b = d1x * d2x + d1y * d2y
    c = d1x * rx + d1y * ry
    f = d2x * rx + d2y * ry
    tiny = _DEGENERATE_TOL * (a + e + rx * rx + ry * ry)
    p_point, q_point = a <= tiny, e <= tiny
    # Line-line parameter s = (d2 x r) / (d1 x d2); equals Ericson's (bf - ce) / (ae - b^2).
    denom = d1x * d2y - d1y * d2x
    s = 0.0
    if not p_point and abs(denom) > _PARALLEL_TOL * math.sqrt(a) * math.sqrt(e):
        s = min(max((d2x * ry - d2y * rx) / denom, 0.0), 1.0)
    # Best t for that s, clamped; if clamping changed it (or q is a point), recompute s.
    t_free = 0.0 if q_point else (b * s + f) / e
    t = min(max(t_free, 0.0), 1.0)
    if p_point:
        s = 0.0
    elif t != t_free or q_point:
        s = min(max((b * t - c) / a, 0.0), 1.0)
    return s, t


@njit
def _closest_many(p0, p1, q0, q1, s, t):
    for k in range(s.shape[0]):
        s[k], t[k] = closest_params(
            p0[k, 0], p0[k, 1], p1[k, 0], p1[k, 1], q0[k, 0], q0[k, 1], q1[k, 0], q1[k, 1]
        )


def segment_closest(
    p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Closest points of segments [p0, p1] and [q0, q1] (arrays of shape (..., 2), broadcast).

    Returns s, t (...,) in [0, 1], c1 = p0 + s (p1 - p0), c2 = q0 + t (q1 - q0) (..., 2) and
    dist = ||c1 - c2|| (...,); see closest_params.
    """
    p0, p1, q0, q1 = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (p0, p1, q0, q1)))
    if p0.shape[-1:] != (2,):
        raise ValueError(f"points must have shape (..., 2), got {p0.shape}")
    shape = p0.shape[:-1]
    flat = [np.ascontiguousarray(x.reshape(-1, 2)) for x in (p0, p1, q0, q1)]
    s, t = np.empty(flat[0].shape[0]), np.empty(flat[0].shape[0])
    _closest_many(*flat, s, t)
    s, t = s.reshape(shape), t.reshape(shape)
    c1 = p0 + s[..., None] * (p1 - p0)
    c2 = q0 + t[..., None] * (q1 - q0)
    diff = c1 - c2
    return s, t, c1, c2, np.asarray(np.hypot(diff[..., 0], diff[..., 1]))


def segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Distance between segments [p0, p1] and [q0, q1] ((..., 2) each, broadcast) -> (...,)."""
    return segment_closest(p0, p1, q0, q1)[4]
