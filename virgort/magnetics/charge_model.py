"""Closed-form magnetic-charge model of a uniformly magnetised rectangular prism.

The bottom layer of `virgort.magnetics`: every field the sensor sees (its own magnets,
their images in an obstacle, another robot's magnets) is a sum of these prisms.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

# Corner-sum weights over the axes (face, u-corner, v-corner). The top face (+c) carries
# charge +σ and the bottom face (−c) −σ for a polarisation along +z; the corner signs come
# from evaluating the double antiderivative at the rectangle's four corners.
_FACE = np.array([1.0, -1.0]).reshape(2, 1, 1)
_CORNER = np.array([1.0, -1.0])
_WEIGHT = _FACE * _CORNER.reshape(1, 2, 1) * _CORNER.reshape(1, 1, 2)
_INV_4PI = 1.0 / (4.0 * np.pi)
# x and y antiderivatives are −asinh(·); the minus is folded into their weights.
_WEIGHT3 = np.stack([-_WEIGHT, -_WEIGHT, _WEIGHT])


def prism_field_local(p: FloatArray, half: FloatArray, j: FloatArray | float) -> FloatArray:
    """B (T) of axis-aligned prisms centred at the origin, polarised along +z.

    p: (..., 3) field points in the prism's own frame, m; half: (..., 3) half side
    lengths, m; j: (...) polarisation μ0·M along +z, T (negative flips it). Everything
    broadcasts. Valid outside the prism (inside it returns μ0·H, not B).
    """
    p = np.asarray(p, dtype=float)
    # Per axis the two corner offsets: u = x − x' for x' = −a (weight +1) and x' = +a.
    s = np.stack([p + half, p - half], axis=-1)  # (..., 3, 2)
    sq = s * s
    u = s[..., 0, None, :, None]
    v = s[..., 1, None, None, :]
    w = s[..., 2, ::-1, None, None]  # top face (charge +): z − c; bottom face: z + c
    uu = sq[..., 0, None, :, None]
    vv = sq[..., 1, None, None, :]
    ww = sq[..., 2, ::-1, None, None]
    uw = uu + ww
    vw = vv + ww
    r = np.sqrt(uw + vv)
    # No np.errstate here (it costs more than the arithmetic): points on a face plane's
    # edge lines give nan/inf and a RuntimeWarning, and are outside the model's domain.
    # asinh rather than log(v + R): no cancellation when v is large and negative.
    hx = np.arcsinh(v / np.sqrt(uw))  # each already full (..., 2, 2, 2) by broadcasting
    hy = np.arcsinh(u / np.sqrt(vw))
    hz = np.arctan(u * v / (w * r))
    out = np.einsum("...kfuv,kfuv->...k", np.stack([hx, hy, hz], axis=-4), _WEIGHT3)
    b: FloatArray = out * (np.asarray(j, dtype=float) * _INV_4PI)[..., None]
    return b


def prism_field(
    points: ArrayLike,
    center: ArrayLike,
    dims: ArrayLike,
    magnetization: float | ArrayLike,
    rotation: ArrayLike | None = None,
) -> FloatArray:
    """B (T) of a uniformly magnetised rectangular prism at `points` (..., 3), m.

    center (3,) m; dims (3,) full side lengths along the prism's own x, y, z, m;
    magnetization: polarisation μ0·M in T, either a scalar along the prism's own z axis
    or a (3,) vector in the prism's own frame; rotation: (3, 3) matrix whose columns are
    the prism's axes in the points' frame (None = aligned). Points must lie outside.
    """
    pts = np.asarray(points, dtype=float)
    rot = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
    local = (pts - np.asarray(center, dtype=float)) @ rot  # = Rᵀ(p − c) row-wise
    half = 0.5 * np.asarray(dims, dtype=float)
    m = np.asarray(magnetization, dtype=float)
    if m.ndim == 0:
        b_local = prism_field_local(local, half, m)
    else:
        # A component along x or y is the z case with the axes relabelled cyclically.
        b_local = np.zeros(local.shape)
        for k in range(3):
            if m[k] == 0.0:
                continue
            perm = [(k + 1) % 3, (k + 2) % 3, k]
            b_perm = prism_field_local(local[..., perm], half[perm], m[k])
            b_local[..., perm] += b_perm
    return b_local @ rot.T


def rot_z(angle_rad: float) -> FloatArray:
    """Rotation by `angle_rad` about +z (CCW seen from above)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def tilt(angle_rad: float, azimuth_rad: float = 0.0) -> FloatArray:
    """Rotation that leans +z by `angle_rad` toward the horizontal direction `azimuth_rad`."""
    axis = np.array([-np.sin(azimuth_rad), np.cos(azimuth_rad), 0.0])
    k = np.array(
        [[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]]
    )
    rot: FloatArray = np.eye(3) + np.sin(angle_rad) * k + (1.0 - np.cos(angle_rad)) * (k @ k)
    return rot


def rectangle_solid_angle(p: ArrayLike, half_u: float, half_v: float) -> FloatArray:
    """Solid angle (sr) of the rectangle |x| ≤ half_u, |y| ≤ half_v, z = 0 seen from p.

    The same corner sum as the prism's z field (the face integral of w/R³).
    """
    q = np.asarray(p, dtype=float)
    u = q[..., 0, None, None] + _CORNER.reshape(2, 1) * half_u
    v = q[..., 1, None, None] + _CORNER.reshape(1, 2) * half_v
    w = np.abs(q[..., 2, None, None])
    r = np.sqrt(u * u + v * v + w * w)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.arctan(u * v / (w * r))
    omega: FloatArray = (t * (_CORNER.reshape(2, 1) * _CORNER.reshape(1, 2))).sum(axis=(-2, -1))
    return omega
