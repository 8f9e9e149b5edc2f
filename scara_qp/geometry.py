"""Vectorised closest points and distances between 2-D line segments (metres)."""

import numpy as np

# A segment whose squared length is at most this fraction of the pair's squared scale is a point.
_DEGENERATE_TOL = 1e-24
# Segments whose |sin(angle)| is at most this are parallel (below it the cross product is noise).
_PARALLEL_TOL = 1e-14


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Dot product over the last axis: (..., 2), (..., 2) -> (...,)."""
    return u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1]


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Scalar 2-D cross product u x v: (..., 2), (..., 2) -> (...,)."""
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def segment_closest(
    p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Closest points of segments [p0, p1] and [q0, q1] (arrays of shape (..., 2), broadcast).

    Returns s, t (...,) in [0, 1], c1 = p0 + s (p1 - p0), c2 = q0 + t (q1 - q0) (..., 2) and
    dist = ||c1 - c2|| (...,). Clamped algorithm of Ericson, Real-Time Collision Detection
    §5.1.9, with the line-line parameter taken from 2-D cross products. Non-parallel segments
    with interior closest points get the exact stationary point; parallel ones get s = 0 (then t
    clamped, s recomputed); a zero-length segment gets parameter 0. Always finite, deterministic.
    """
    p0, p1, q0, q1 = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (p0, p1, q0, q1)))
    if p0.shape[-1:] != (2,):
        raise ValueError(f"points must have shape (..., 2), got {p0.shape}")
    d1 = p1 - p0
    d2 = q1 - q0
    r = p0 - q0
    a = _dot(d1, d1)
    e = _dot(d2, d2)
    b = _dot(d1, d2)
    c = _dot(d1, r)
    f = _dot(d2, r)

    tiny = _DEGENERATE_TOL * (a + e + _dot(r, r))
    p_point = a <= tiny
    q_point = e <= tiny
    a_safe = np.where(p_point, 1.0, a)
    e_safe = np.where(q_point, 1.0, e)

    # Line-line parameter s = (d2 x r) / (d1 x d2); equals Ericson's (bf - ce) / (ae - b^2).
    denom = _cross(d1, d2)
    parallel = np.abs(denom) <= _PARALLEL_TOL * np.sqrt(a) * np.sqrt(e)
    s_line = np.clip(_cross(d2, r) / np.where(parallel, 1.0, denom), 0.0, 1.0)
    s = np.where(parallel | p_point, 0.0, s_line)

    # Best t for that s, clamped; if clamping changed it (or q is a point), recompute s.
    t_free = np.where(q_point, 0.0, (b * s + f) / e_safe)
    t = np.clip(t_free, 0.0, 1.0)
    redo = (t != t_free) | q_point
    s_redo = np.clip((b * t - c) / a_safe, 0.0, 1.0)
    s = np.where(p_point, 0.0, np.where(redo, s_redo, s))

    c1 = p0 + s[..., None] * d1
    c2 = q0 + t[..., None] * d2
    diff = c1 - c2
    dist = np.hypot(diff[..., 0], diff[..., 1])
    return np.asarray(s), np.asarray(t), c1, c2, np.asarray(dist)


def segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Distance between segments [p0, p1] and [q0, q1] ((..., 2) each, broadcast) -> (...,)."""
    return segment_closest(p0, p1, q0, q1)[4]
