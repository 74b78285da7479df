"""The one rotation-conversion module of b2h-robot.

Every conversion between axis-angle, rotation matrices, quaternions (x, y, z, w) and the
continuous 6D representation lives here, vectorised over any leading batch shape.  Nothing else in
the project re-implements a conversion.

Conventions
-----------
- axis-angle: ``(..., 3)``, direction = axis, norm = angle in radians (SMPL-X convention).
- matrix: ``(..., 3, 3)``, rotating column vectors: ``v_world = R @ v_local``.
- quaternion: ``(..., 4)`` ordered ``(x, y, z, w)``; outputs have ``w >= 0``.
- 6D: ``(..., 6)``, the first two *columns* of the matrix, concatenated: ``[R[:, 0], R[:, 1]]``
  (Zhou et al., CVPR 2019).
- Euler angles: intrinsic rotations in the order the letters are given (``"ZYX"`` means rotate about
  Z, then about the new Y, then the new X), which is how BVH ``CHANNELS`` are read.

Non-finite input raises :class:`ValueError` naming the argument; no function silently returns NaN.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = [
    "aa_to_matrix",
    "matrix_to_aa",
    "aa_to_quat",
    "quat_to_aa",
    "quat_to_matrix",
    "matrix_to_quat",
    "matrix_to_6d",
    "sixd_to_matrix",
    "aa_to_6d",
    "sixd_to_aa",
    "sixd_to_quat",
    "euler_to_matrix",
    "matrix_to_euler",
    "axis_rotation",
    "quat_multiply",
    "quat_conjugate",
    "quat_slerp",
    "unit_quat_slerp",
    "unit_quat_to_aa",
    "finite_aa_to_quat",
    "unit_quats_to_aa_floats",
    "finite_aa_to_quats_floats",
    "unit_quats_slerp_floats",
    "finite_aa_to_matrix",
    "finite_unit_quat_to_matrix",
    "finite_matrix_to_euler",
    "finite_sixd_to_quat",
    "aa_slerp",
    "rotation_angle",
    "check_finite",
    "frame_from_unit_columns",
]

_EPS = 1e-8
_EYE3 = np.eye(3)
_EYE3.flags.writeable = False


def check_finite(x: np.ndarray, name: str) -> np.ndarray:
    """Return ``x`` as a float array, raising ``ValueError`` if it holds NaN or inf."""
    arr = np.asarray(x, dtype=np.float64)
    if not np.isfinite(arr).all():
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        raise ValueError(f"{name}: {bad} non-finite value(s) (NaN or inf) in input of shape {arr.shape}")
    return arr


def _norm(v: np.ndarray, keepdims: bool = False) -> np.ndarray:
    # np.linalg.norm(v, axis=-1) of a float64 array, bit for bit, without its per-call overhead
    return np.sqrt(np.add.reduce(v * v, axis=-1, keepdims=keepdims))


def _check_last(arr: np.ndarray, dims: tuple[int, ...], name: str) -> None:
    if arr.shape[len(arr.shape) - len(dims):] != dims or arr.ndim < len(dims):
        raise ValueError(f"{name}: expected shape (..., {', '.join(map(str, dims))}), got {arr.shape}")


def aa_to_matrix(aa: np.ndarray) -> np.ndarray:
    """Axis-angle ``(..., 3)`` to rotation matrix ``(..., 3, 3)`` (Rodrigues, stable near 0)."""
    aa = check_finite(aa, "aa")
    _check_last(aa, (3,), "aa")
    return finite_aa_to_matrix(aa)


# the skew matrix [[0, -v2, v1], [v2, 0, -v0], [-v1, v0, 0]] row by row: its six off-diagonal entries
# (flat index into the 3 x 3) are sign * v[component]
_SKEW_AT = np.array([1, 2, 3, 5, 6, 7])
_SKEW_OF = np.array([2, 1, 2, 0, 1, 0])
_SKEW_SIGN = np.array([-1.0, 1.0, 1.0, -1.0, -1.0, 1.0])


# R = c + outer(q, q).flat @ _QQ_TO_M for a unit quaternion (x, y, z, w): each entry of the rotation matrix is
# 1 (diagonal) plus two of the products q_a q_b with factors +-2
_QQ_TO_M = np.zeros((16, 9))
for _e, _terms in enumerate([((-2, 1, 1), (-2, 2, 2)), ((2, 0, 1), (-2, 2, 3)), ((2, 0, 2), (2, 1, 3)),
                             ((2, 0, 1), (2, 2, 3)), ((-2, 0, 0), (-2, 2, 2)), ((2, 1, 2), (-2, 0, 3)),
                             ((2, 0, 2), (-2, 1, 3)), ((2, 1, 2), (2, 0, 3)), ((-2, 0, 0), (-2, 1, 1))]):  # fmt: skip
    for _k, _a, _b in _terms:
        _QQ_TO_M[4 * _a + _b, _e] += _k
_EYE_FLAT = np.eye(3).reshape(9)
del _e, _terms, _k, _a, _b


def finite_unit_quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """:func:`quat_to_matrix` of finite unit quaternions ``(..., 4)``, without the checks and the normalisation
    (hot paths: the streaming node's window input): the matrix entries as one constant linear map of the
    products ``q_a q_b``, in four numpy calls; equal to :func:`quat_to_matrix` to float64 rounding (tests)."""
    qq = (q[..., :, None] * q[..., None, :]).reshape(-1, 16)
    return (qq @ _QQ_TO_M + _EYE_FLAT).reshape(q.shape[:-1] + (3, 3))


def finite_aa_to_matrix(aa: np.ndarray) -> np.ndarray:
    """:func:`aa_to_matrix` of a finite float64 ``(..., 3)`` array, without the checks (hot paths)."""
    p = aa.reshape(-1, 3).T.copy()  # one contiguous row per component
    p *= p
    theta = np.sqrt(p[0] + p[1] + p[2]).reshape(aa.shape[:-1] + (1, 1))  # _norm(aa), the same sum in order
    k = np.zeros(aa.shape[:-1] + (9,))
    k[..., _SKEW_AT] = aa.take(_SKEW_OF, axis=-1) * _SKEW_SIGN  # the skew matrix of aa
    k = k.reshape(aa.shape[:-1] + (3, 3))
    small = theta < 1e-4
    # sin(t)/t and (1-cos t)/t^2 with Taylor expansions for small angles
    if small.any():
        th = np.where(small, 1.0, theta)
        a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(th) / th)
        b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(th)) / th**2)
    else:  # np.where picks the second branch everywhere: the same values
        a = np.sin(theta) / theta
        b = (1.0 - np.cos(theta)) / theta**2
    return _EYE3 + a * k + b * (k @ k)


def _unit_quat(q: np.ndarray) -> np.ndarray:
    """Checked quaternions ``(..., 4)`` scaled to unit length; a zero-length one is not a rotation."""
    q = check_finite(q, "q")
    _check_last(q, (4,), "q")
    n = _norm(q, keepdims=True)
    if np.any(n < _EPS):
        raise ValueError("q: zero-length quaternion cannot be a rotation")
    return q / n


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Quaternion ``(..., 4)`` (x, y, z, w) to matrix; the quaternion is normalised first."""
    q = _unit_quat(q)
    x, y, z, w = np.moveaxis(q, -1, 0)
    out = np.empty(q.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - z * w)
    out[..., 0, 2] = 2 * (x * z + y * w)
    out[..., 1, 0] = 2 * (x * y + z * w)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - x * w)
    out[..., 2, 0] = 2 * (x * z - y * w)
    out[..., 2, 1] = 2 * (y * z + x * w)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Rotation matrix ``(..., 3, 3)`` to quaternion (x, y, z, w) with ``w >= 0``.

    Uses the numerically stable branch on the largest diagonal term, so angles near pi are exact.
    """
    m = check_finite(m, "m")
    _check_last(m, (3, 3), "m")
    batch = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    tr = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    return _matrix_to_quat(m, tr).reshape(batch + (4,))


def _matrix_to_quat(m: np.ndarray, tr: np.ndarray) -> np.ndarray:
    """:func:`matrix_to_quat` of finite matrices ``m (N, 3, 3)`` with traces ``tr (N,)`` -> ``(N, 4)``."""
    q = np.empty((m.shape[0], 4))
    diag = np.stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2], tr], axis=-1)
    case = np.argmax(diag, axis=-1)
    if (case == 3).all():  # every trace positive (small rotations: most hand joints): the c == 3 branch alone
        s = np.sqrt(1.0 + tr) * 2.0
        q[:, 3] = 0.25 * s
        q[:, 0] = (m[:, 2, 1] - m[:, 1, 2]) / s
        q[:, 1] = (m[:, 0, 2] - m[:, 2, 0]) / s
        q[:, 2] = (m[:, 1, 0] - m[:, 0, 1]) / s
        q /= _norm(q, keepdims=True)
        neg = q[:, 3:4] < 0
        return np.where(neg, -q, q) if neg.any() else q
    for c in range(4):
        sel = case == c
        if not np.any(sel):
            continue
        r = m[sel]
        if c == 3:
            s = np.sqrt(1.0 + tr[sel]) * 2.0
            q[sel, 3] = 0.25 * s
            q[sel, 0] = (r[:, 2, 1] - r[:, 1, 2]) / s
            q[sel, 1] = (r[:, 0, 2] - r[:, 2, 0]) / s
            q[sel, 2] = (r[:, 1, 0] - r[:, 0, 1]) / s
        else:
            i, j, k = c, (c + 1) % 3, (c + 2) % 3
            s = np.sqrt(np.maximum(1.0 + r[:, i, i] - r[:, j, j] - r[:, k, k], 0.0)) * 2.0
            q[sel, i] = 0.25 * s
            q[sel, 3] = (r[:, k, j] - r[:, j, k]) / s
            q[sel, j] = (r[:, j, i] + r[:, i, j]) / s
            q[sel, k] = (r[:, k, i] + r[:, i, k]) / s
    q /= _norm(q, keepdims=True)
    return np.where(q[:, 3:4] < 0, -q, q)


def quat_to_aa(q: np.ndarray) -> np.ndarray:
    """Quaternion (x, y, z, w) to axis-angle with angle in [0, pi]."""
    return unit_quat_to_aa(_unit_quat(q))


def unit_quat_to_aa(q: np.ndarray) -> np.ndarray:
    """:func:`quat_to_aa` of finite unit quaternions, without the checks and the normalisation (hot paths)."""
    if q.size == 0:
        return q[..., :3].copy()
    if q[..., 3].min() < 0:
        q = np.where(q[..., 3:4] < 0, -q, q)
    v = q[..., :3]
    s = _norm(v, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., 3:4])
    if s.min() >= 1e-6:  # np.where(small, ...) picks the second branch everywhere: the same values
        return v * (angle / s)
    small = s < 1e-6
    # angle / sin(angle/2) -> 2 as s -> 0
    scale = np.where(small, 2.0 / np.maximum(q[..., 3:4], _EPS), angle / np.where(small, 1.0, s))
    return v * scale


def aa_to_quat(aa: np.ndarray) -> np.ndarray:
    """Axis-angle to quaternion (x, y, z, w) with ``w >= 0``."""
    aa = check_finite(aa, "aa")
    _check_last(aa, (3,), "aa")
    return finite_aa_to_quat(aa)


def finite_aa_to_quat(aa: np.ndarray) -> np.ndarray:
    """:func:`aa_to_quat` of a finite float64 ``(..., 3)`` array, without the checks (hot paths)."""
    theta = _norm(aa, keepdims=True)
    small = theta < 1e-6
    half = theta / 2.0
    if small.any():
        k = np.where(small, 0.5 - theta**2 / 48.0, np.sin(half) / np.where(small, 1.0, theta))
    else:  # np.where picks the second branch everywhere: the same values
        k = np.sin(half) / theta
    q = np.concatenate([aa * k, np.cos(half)], axis=-1)
    # cos(theta / 2) < 0 only past theta = pi
    return np.where(q[..., 3:4] < 0, -q, q) if (half > np.pi / 2).any() else q


def matrix_to_aa(m: np.ndarray) -> np.ndarray:
    """Rotation matrix to axis-angle (through the stable quaternion path)."""
    return quat_to_aa(matrix_to_quat(m))


def matrix_to_6d(m: np.ndarray) -> np.ndarray:
    """Rotation matrix ``(..., 3, 3)`` to 6D ``(..., 6)``: first column then second column."""
    m = check_finite(m, "m")
    _check_last(m, (3, 3), "m")
    return np.concatenate([m[..., :, 0], m[..., :, 1]], axis=-1)


def sixd_to_matrix(d6: np.ndarray) -> np.ndarray:
    """6D ``(..., 6)`` to rotation matrix by Gram-Schmidt (any non-degenerate 6D is accepted)."""
    d6 = check_finite(d6, "d6")
    _check_last(d6, (6,), "d6")
    a1, a2 = d6[..., :3], d6[..., 3:]
    n1 = _norm(a1, keepdims=True)
    if np.any(n1 < _EPS):
        raise ValueError("d6: first column has zero length")
    b1 = a1 / n1
    a2p = a2 - np.sum(b1 * a2, axis=-1, keepdims=True) * b1
    n2 = _norm(a2p, keepdims=True)
    if np.any(n2 < _EPS):
        raise ValueError("d6: columns are parallel, not a rotation")
    return frame_from_unit_columns(b1, a2p / n2)


def frame_from_unit_columns(b1: np.ndarray, b2: np.ndarray) -> np.ndarray:
    """The rotation matrix ``(..., 3, 3)`` with columns ``b1``, ``b2``, ``b1 x b2`` (orthonormal ``(..., 3)``
    inputs; unchecked: the last step of :func:`sixd_to_matrix`'s Gram-Schmidt)."""
    out = np.empty(b1.shape + (3,))
    out[..., 0] = b1
    out[..., 1] = b2
    # np.cross(b1, b2), component by component (the same products and differences)
    out[..., 0, 2] = b1[..., 1] * b2[..., 2] - b1[..., 2] * b2[..., 1]
    out[..., 1, 2] = b1[..., 2] * b2[..., 0] - b1[..., 0] * b2[..., 2]
    out[..., 2, 2] = b1[..., 0] * b2[..., 1] - b1[..., 1] * b2[..., 0]
    return out


def aa_to_6d(aa: np.ndarray) -> np.ndarray:
    return matrix_to_6d(aa_to_matrix(aa))


def sixd_to_aa(d6: np.ndarray) -> np.ndarray:
    return matrix_to_aa(sixd_to_matrix(d6))


def sixd_to_quat(d6: np.ndarray) -> np.ndarray:
    """6D ``(..., 6)`` to quaternion (x, y, z, w) with ``w >= 0``: :func:`sixd_to_aa` before its last step.

    ``matrix_to_quat(sixd_to_matrix(d6))``, bit for bit (:func:`finite_sixd_to_quat`)."""
    d6 = check_finite(d6, "d6")
    _check_last(d6, (6,), "d6")
    return finite_sixd_to_quat(d6)


# the rotation matrix stored column after column, one row per entry: M[3 j + i] = m[i, j] (M[::4]: the diagonal)
_M_CROSS_A = np.array([1, 2, 0])  # b1 x b2 = b1[A] * b2[B] - b1[B] * b2[A]
_M_CROSS_B = np.array([2, 0, 1])
_M_QV_PLUS = np.array([5, 6, 1])  # m21, m02, m10
_M_QV_MINUS = np.array([7, 2, 3])  # m12, m20, m01


def finite_sixd_to_quat(d6: np.ndarray) -> np.ndarray:
    """:func:`sixd_to_quat` of a finite float ``(..., 6)`` array, without the finite check (hot paths).

    The same arithmetic as ``matrix_to_quat(sixd_to_matrix(d6))`` (so the same bits: the row sums are
    added in the same order) on one row per component, so every numpy call runs on contiguous arrays;
    a degenerate 6D still raises :class:`ValueError`.
    """
    batch = d6.shape[:-1]
    # (6, N) float64 (float32 widens exactly, as in check_finite): a1 then a2, one row per component
    d = np.array(d6.reshape(-1, 6).T, dtype=np.float64, order="C")
    n = d.shape[1]
    a1, a2 = d[:3], d[3:]
    p = a1 * a1
    n1 = np.sqrt(p[0] + p[1] + p[2])
    if (n1 < _EPS).any():
        raise ValueError("d6: first column has zero length")
    m = np.empty((9, n))
    b1 = np.divide(a1, n1, out=m[:3])
    p = b1 * a2
    a2p = a2 - (p[0] + p[1] + p[2]) * b1
    p = a2p * a2p
    n2 = np.sqrt(p[0] + p[1] + p[2])
    if (n2 < _EPS).any():
        raise ValueError("d6: columns are parallel, not a rotation")
    b2 = np.divide(a2p, n2, out=m[3:6])
    np.subtract(b1.take(_M_CROSS_A, axis=0) * b2.take(_M_CROSS_B, axis=0),
                b1.take(_M_CROSS_B, axis=0) * b2.take(_M_CROSS_A, axis=0), out=m[6:])  # fmt: skip
    tr = m[0] + m[4] + m[8]
    q = np.empty((4, n))
    if (tr > m[::4]).all():  # matrix_to_quat's case 3 (the trace the largest) in every row: its fast branch
        s = np.sqrt(1.0 + tr) * 2.0
        other: list[tuple[int, np.ndarray]] = []
    else:  # case 3 everywhere (the trace floored where it is not taken: no NaN), then the other rows redone
        case = np.argmax(np.concatenate([m[::4], tr[None]]), axis=0)
        s = np.sqrt(np.maximum(1.0 + tr, 1.0)) * 2.0  # 1 + tr >= 1 in the rows of case 3
        other = [(c, np.flatnonzero(case == c)) for c in range(3)]
    np.multiply(0.25, s, out=q[3])
    np.divide(m.take(_M_QV_PLUS, axis=0) - m.take(_M_QV_MINUS, axis=0), s, out=q[:3])
    for c, rows in other:
        if rows.size == 0:
            continue
        i, j, k = c, (c + 1) % 3, (c + 2) % 3
        r = m[:, rows]  # r[3 b + a] = m[a, b]
        sc = np.sqrt(np.maximum(1.0 + r[4 * i] - r[4 * j] - r[4 * k], 0.0)) * 2.0
        q[i, rows] = 0.25 * sc
        q[3, rows] = (r[3 * j + k] - r[3 * k + j]) / sc
        q[j, rows] = (r[3 * i + j] + r[3 * j + i]) / sc
        q[k, rows] = (r[3 * i + k] + r[3 * k + i]) / sc
    p = q * q
    out = np.empty((n, 4))
    np.divide(q.T, np.sqrt(p[0] + p[1] + p[2] + p[3])[:, None], out=out)
    # in case 3, tr >= 0 and w = sqrt(1 + tr) / 2 > 0: only the other cases can have a sign to flip
    if other:
        neg = out[:, 3] < 0
        if neg.any():
            out[neg] = -out[neg]
    return out.reshape(batch + (4,))


def axis_rotation(axis: str, angle: np.ndarray) -> np.ndarray:
    """Matrices ``(..., 3, 3)`` for rotations of ``angle`` (rad) about ``"X"``, ``"Y"`` or ``"Z"``."""
    angle = check_finite(angle, "angle")
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(angle.shape + (3, 3))
    ax = axis.upper()
    if ax == "X":
        out[..., 0, 0] = 1
        out[..., 1, 1], out[..., 1, 2], out[..., 2, 1], out[..., 2, 2] = c, -s, s, c
    elif ax == "Y":
        out[..., 1, 1] = 1
        out[..., 0, 0], out[..., 0, 2], out[..., 2, 0], out[..., 2, 2] = c, s, -s, c
    elif ax == "Z":
        out[..., 2, 2] = 1
        out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1] = c, -s, s, c
    else:
        raise ValueError(f"axis: expected 'X', 'Y' or 'Z', got {axis!r}")
    return out


def euler_to_matrix(angles_rad: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler angles ``(..., len(order))`` in ``order`` (e.g. ``"ZXY"``) to matrices.

    ``R = R_order[0](a0) @ R_order[1](a1) @ ...``; this is how BVH channel lists compose.
    """
    angles_rad = check_finite(angles_rad, "angles_rad")
    if angles_rad.shape[-1] != len(order) or not order:
        raise ValueError(f"angles_rad: last axis {angles_rad.shape[-1]} does not match order {order!r}")
    out = np.broadcast_to(np.eye(3), angles_rad.shape[:-1] + (3, 3)).copy()
    for i, ax in enumerate(order):
        out = out @ axis_rotation(ax, angles_rad[..., i])
    return out


def matrix_to_euler(m: np.ndarray, order: str) -> np.ndarray:
    """Inverse of :func:`euler_to_matrix` for a three-letter order of distinct axes (Tait-Bryan)."""
    m = check_finite(m, "m")
    _check_last(m, (3, 3), "m")
    order = order.upper()
    if len(order) != 3 or len(set(order)) != 3 or set(order) - set("XYZ"):
        raise ValueError(f"order: expected a permutation of 'XYZ', got {order!r}")
    return finite_matrix_to_euler(m, order)


def finite_matrix_to_euler(m: np.ndarray, order: str) -> np.ndarray:
    """:func:`matrix_to_euler` of a finite float64 ``(..., 3, 3)`` array and an upper-case order, unchecked
    (hot paths: the keypoint retargeting's joint-space prior, once per tick)."""
    i, j, k = ("XYZ".index(c) for c in order)
    # parity of the permutation decides the sign pattern
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    out = np.empty(m.shape[:-1])
    b = out[..., 1]
    np.arcsin(np.minimum(np.maximum(sign * m[..., i, k], -1.0), 1.0), out=b)  # np.clip, bit for bit
    np.arctan2(-sign * m[..., j, k], m[..., k, k], out=out[..., 0])
    np.arctan2(-sign * m[..., i, j], m[..., i, i], out=out[..., 2])
    gimbal = np.abs(np.cos(b)) < 1e-6
    if np.any(gimbal):
        out[..., 0] = np.where(gimbal, np.arctan2(sign * m[..., k, j], m[..., j, j]), out[..., 0])
        out[..., 2] = np.where(gimbal, 0.0, out[..., 2])
    return out


def quat_multiply(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Hamilton product ``q1 * q2`` of (x, y, z, w) quaternions (apply q2 first, then q1)."""
    q1 = check_finite(q1, "q1")
    q2 = check_finite(q2, "q2")
    _check_last(q1, (4,), "q1")
    _check_last(q2, (4,), "q2")
    # components by indexing into a preallocated result (no moveaxis/stack overhead); same arithmetic
    x1, y1, z1, w1 = q1[..., 0], q1[..., 1], q1[..., 2], q1[..., 3]
    x2, y2, z2, w2 = q2[..., 0], q2[..., 1], q2[..., 2], q2[..., 3]
    out = np.empty(np.broadcast_shapes(q1.shape, q2.shape))
    out[..., 0] = w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2
    out[..., 1] = w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2
    out[..., 2] = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2
    out[..., 3] = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
    return out


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    q = check_finite(q, "q")
    return q * np.array([-1.0, -1.0, -1.0, 1.0])


def quat_slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Spherical interpolation between unit quaternions, shortest path; ``t`` broadcasts."""
    q0 = check_finite(q0, "q0")
    q1 = check_finite(q1, "q1")
    t = np.asarray(t, dtype=np.float64)[..., None] if np.ndim(t) else float(t)
    return unit_quat_slerp(q0 / _norm(q0, keepdims=True), q1 / _norm(q1, keepdims=True), t)


def unit_quat_slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """:func:`quat_slerp` of finite unit quaternions without the checks and normalisation; ``t`` a float
    or an array that broadcasts against ``q0[..., :1]`` (hot paths).

    Written for few numpy calls (the streaming node runs two or three per tick on 32 rotations, where
    each call's fixed cost is most of the work): the tests of a branch read one reduction, and for a
    float ``t`` both weights come from one ``sin``; the same values as the plain formula, bit for bit
    (tests/test_rotations.py).
    """
    dot = np.add.reduce(q0 * q1, axis=-1, keepdims=True)  # np.sum, without its per-call overhead
    if dot.size == 0:
        return q0 * q1
    if dot.min() < 0:
        neg = dot < 0
        q1 = np.where(neg, -q1, q1)
        dot = np.abs(dot)
    omega = np.arccos(np.minimum(dot, 1.0))  # np.clip(dot, -1, 1) of finite dot >= 0, bit for bit
    so = np.sin(omega)
    if so.min() < 1e-6:
        lin = so < 1e-6
        w0 = np.where(lin, 1.0 - t, np.sin((1.0 - t) * omega) / np.where(lin, 1.0, so))
        w1 = np.where(lin, t, np.sin(t * omega) / np.where(lin, 1.0, so))
        out = w0 * q0 + w1 * q1
    elif isinstance(t, float):  # np.where picks the second branch everywhere: the same values
        w = np.sin(omega * np.array([1.0 - t, t])) / so  # (..., 2): both weights in one call
        out = w[..., :1] * q0 + w[..., 1:] * q1
    else:
        out = np.sin((1.0 - t) * omega) / so * q0 + np.sin(t * omega) / so * q1
    out = out / _norm(out, keepdims=True)
    if out[..., 3].min() < 0:
        return np.where(out[..., 3:4] < 0, -out, out)
    return out


def aa_slerp(aa0: np.ndarray, aa1: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Slerp between axis-angle rotations (through quaternions)."""
    return quat_to_aa(quat_slerp(aa_to_quat(aa0), aa_to_quat(aa1), t))


def rotation_angle(m_or_aa: np.ndarray) -> np.ndarray:
    """Rotation angle in radians of matrices ``(..., 3, 3)`` or axis-angles ``(..., 3)``."""
    x = check_finite(m_or_aa, "m_or_aa")
    if x.shape[-2:] == (3, 3):
        tr = np.clip((np.trace(x, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
        return np.arccos(tr)
    return _norm(x)


# -- a few rotations in Python floats (the node's per-tick arm path) ----------------------------------
#
# The streaming node converts six arm rotations per datagram and per tick.  On so few values numpy's
# per-call cost is most of the work, and on some machines a call after the node's idle gap between
# ticks costs 5 to 20 times a warm one (docs/performance.md, "The same command on another machine");
# the same formulas in Python floats touch far less code.  They follow the vectorised hot-path
# functions above operation for operation (same branches, same order of sums); the results agree with
# them to float64 rounding (the transcendental functions may differ in the last bit between libm and
# numpy's SIMD kernels), checked in tests/test_rotations.py.

Quat = tuple[float, float, float, float]
AxisAngle = tuple[float, float, float]


def unit_quats_to_aa_floats(qs: Sequence[Sequence[float]]) -> list[AxisAngle]:
    """:func:`unit_quat_to_aa` of a few finite unit quaternions ``(x, y, z, w)``, in Python floats."""
    out = []
    for x, y, z, w in qs:
        if w < 0:
            x, y, z, w = -x, -y, -z, -w
        s = math.sqrt(x * x + y * y + z * z)
        k = 2.0 / max(w, _EPS) if s < 1e-6 else 2.0 * math.atan2(s, w) / s
        out.append((x * k, y * k, z * k))
    return out


def finite_aa_to_quats_floats(aas: Sequence[Sequence[float]]) -> list[Quat]:
    """:func:`finite_aa_to_quat` of a few finite axis-angles, in Python floats (``w >= 0``)."""
    out = []
    for x, y, z in aas:
        theta = math.sqrt(x * x + y * y + z * z)
        half = theta / 2.0
        k = 0.5 - theta**2 / 48.0 if theta < 1e-6 else math.sin(half) / theta
        q = (x * k, y * k, z * k, math.cos(half))
        out.append((-q[0], -q[1], -q[2], -q[3]) if q[3] < 0 else q)
    return out


def unit_quats_slerp_floats(q0s: Sequence[Sequence[float]], q1s: Sequence[Sequence[float]], t: float) -> list[Quat]:
    """:func:`unit_quat_slerp` of a few pairs of finite unit quaternions at one ``t``, in Python floats."""
    out = []
    for (a0, a1, a2, a3), (b0, b1, b2, b3) in zip(q0s, q1s, strict=True):
        dot = a0 * b0 + a1 * b1 + a2 * b2 + a3 * b3
        if dot < 0:
            b0, b1, b2, b3, dot = -b0, -b1, -b2, -b3, -dot
        omega = math.acos(min(dot, 1.0))
        so = math.sin(omega)
        if so < 1e-6:
            w0, w1 = 1.0 - t, t
        else:
            w0, w1 = math.sin((1.0 - t) * omega) / so, math.sin(t * omega) / so
        o0, o1, o2, o3 = w0 * a0 + w1 * b0, w0 * a1 + w1 * b1, w0 * a2 + w1 * b2, w0 * a3 + w1 * b3
        n = math.sqrt(o0 * o0 + o1 * o1 + o2 * o2 + o3 * o3)
        o0, o1, o2, o3 = o0 / n, o1 / n, o2 / n, o3 / n
        out.append((-o0, -o1, -o2, -o3) if o3 < 0 else (o0, o1, o2, o3))
    return out
