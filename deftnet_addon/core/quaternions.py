"""Unit quaternions in Blender's (w, x, y, z) layout, vectorised over leading axes.

Rotation conventions follow Blender: an Euler order ``'XYZ'`` applies X first, then Y,
then Z (matrix ``Rz @ Ry @ Rx``); axis-angle is stored as ``(angle, x, y, z)``.
"""
import numpy as np
from numpy.typing import ArrayLike

EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
_AXIS = {"X": 0, "Y": 1, "Z": 2}
_EPS = 1e-12


def normalize(q: ArrayLike) -> np.ndarray:
    """Return ``q`` scaled to unit length (zero quaternions become identity)."""
    q = np.asarray(q, dtype=np.float64)
    n = np.sqrt(np.einsum("...i,...i->...", q, q))[..., None]
    ok = n > _EPS
    out = q / np.where(ok, n, 1.0)
    if not ok.all():
        out = np.where(ok, out, np.array([1.0, 0.0, 0.0, 0.0]))
    return out


def multiply(a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack((
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ), axis=-1)


def conjugate(q: ArrayLike) -> np.ndarray:
    """Inverse of a unit quaternion."""
    q = np.array(q, dtype=np.float64)
    q[..., 1:] *= -1.0
    return q


def from_axis_angle(axis: ArrayLike, angle: ArrayLike) -> np.ndarray:
    """Quaternion for a rotation of ``angle`` radians about ``axis`` (normalised here)."""
    axis = np.asarray(axis, dtype=np.float64)
    angle = np.asarray(angle, dtype=np.float64)
    n = np.linalg.norm(axis, axis=-1, keepdims=True)
    unit = np.where(n > _EPS, axis / np.maximum(n, _EPS), 0.0)
    half = 0.5 * angle[..., None]
    return normalize(np.concatenate((np.cos(half), np.sin(half) * unit), axis=-1))


def to_axis_angle(q: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(angle, axis)`` with angle in [0, pi]; identity gives axis (0, 1, 0) like Blender."""
    q = normalize(q)
    q = np.where(q[..., :1] < 0.0, -q, q)
    s = np.linalg.norm(q[..., 1:], axis=-1)
    angle = 2.0 * np.arctan2(s, q[..., 0])
    axis = np.where(s[..., None] > _EPS, q[..., 1:] / np.maximum(s, _EPS)[..., None],
                    np.array([0.0, 1.0, 0.0]))
    return angle, axis


def from_expmap(r: ArrayLike) -> np.ndarray:
    """Quaternion from an exponential map (rotation vector, radians)."""
    r = np.asarray(r, dtype=np.float64)
    return from_axis_angle(r, np.linalg.norm(r, axis=-1))


def to_expmap(q: ArrayLike) -> np.ndarray:
    """Rotation vector with angle in [0, pi] for unit quaternions ``q``."""
    angle, axis = to_axis_angle(q)
    return axis * angle[..., None]


def _axis_quat(axis_index, angle):
    q = np.zeros(np.shape(angle) + (4,))
    q[..., 0] = np.cos(0.5 * angle)
    q[..., 1 + axis_index] = np.sin(0.5 * angle)
    return q


def from_euler(angles: ArrayLike, order: str = "XYZ") -> np.ndarray:
    """Quaternion from Euler angles (..., 3) given as (x, y, z) in Blender's ``order``."""
    angles = np.asarray(angles, dtype=np.float64)
    if order not in EULER_ORDERS:
        raise ValueError(f"unknown Euler order {order!r}")
    q = None
    for letter in order:                      # first letter is applied first
        i = _AXIS[letter]
        qi = _axis_quat(i, angles[..., i])
        q = qi if q is None else multiply(qi, q)
    return q


def to_matrix(q: ArrayLike) -> np.ndarray:
    """3x3 rotation matrices (..., 3, 3) for unit quaternions."""
    q = normalize(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (yy + zz)
    m[..., 0, 1] = 2 * (xy - wz)
    m[..., 0, 2] = 2 * (xz + wy)
    m[..., 1, 0] = 2 * (xy + wz)
    m[..., 1, 1] = 1 - 2 * (xx + zz)
    m[..., 1, 2] = 2 * (yz - wx)
    m[..., 2, 0] = 2 * (xz - wy)
    m[..., 2, 1] = 2 * (yz + wx)
    m[..., 2, 2] = 1 - 2 * (xx + yy)
    return m


def from_matrix(m: ArrayLike) -> np.ndarray:
    """Unit quaternions (w >= 0) from rotation matrices (..., 3, 3)."""
    m = np.asarray(m, dtype=np.float64)
    shape = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    tr = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    cands = np.stack((
        np.stack((1 + tr, m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]), -1),
        np.stack((m[:, 2, 1] - m[:, 1, 2], 1 + m[:, 0, 0] - m[:, 1, 1] - m[:, 2, 2], m[:, 0, 1] + m[:, 1, 0], m[:, 0, 2] + m[:, 2, 0]), -1),
        np.stack((m[:, 0, 2] - m[:, 2, 0], m[:, 0, 1] + m[:, 1, 0], 1 - m[:, 0, 0] + m[:, 1, 1] - m[:, 2, 2], m[:, 1, 2] + m[:, 2, 1]), -1),
        np.stack((m[:, 1, 0] - m[:, 0, 1], m[:, 0, 2] + m[:, 2, 0], m[:, 1, 2] + m[:, 2, 1], 1 - m[:, 0, 0] - m[:, 1, 1] + m[:, 2, 2]), -1),
    ), axis=1)
    diag = np.stack((tr, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]), -1)
    best = np.argmax(diag, axis=1)
    q = normalize(cands[np.arange(len(m)), best])
    q = np.where(q[:, :1] < 0.0, -q, q)
    return q.reshape(shape + (4,))


def to_euler(q: ArrayLike, order: str = "XYZ") -> np.ndarray:
    """Euler angles (x, y, z) in Blender's ``order`` for unit quaternions."""
    if order not in EULER_ORDERS:
        raise ValueError(f"unknown Euler order {order!r}")
    m = to_matrix(q)
    i, j, k = (_AXIS[c] for c in order)
    # R = R_k R_j R_i; sign of the permutation decides the signs below.
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    out = np.empty(m.shape[:-2] + (3,))
    sy = np.clip(-sign * m[..., k, i], -1.0, 1.0)
    out[..., j] = np.arcsin(sy)
    gimbal = np.abs(sy) > 1.0 - 1e-9
    out[..., i] = np.where(gimbal, 0.0, np.arctan2(sign * m[..., k, j], m[..., k, k]))
    out[..., k] = np.where(gimbal, np.arctan2(-sign * m[..., i, j], m[..., j, j]),
                           np.arctan2(sign * m[..., j, i], m[..., i, i]))
    return out


def make_continuous(q: ArrayLike, axis: int = 0) -> np.ndarray:
    """Flip signs along ``axis`` so consecutive quaternions lie in the same hemisphere."""
    q = np.array(q, dtype=np.float64)
    q = np.moveaxis(q, axis, 0)
    if len(q) > 1:
        dots = np.einsum("...i,...i->...", q[1:], q[:-1])
        flipped = dots < 0.0
        if flipped.any():
            flips = np.cumprod(np.where(flipped, -1.0, 1.0), axis=0)
            q[1:] *= flips[..., None]
    return np.moveaxis(q, 0, axis)


def slerp(a: ArrayLike, b: ArrayLike, t: ArrayLike) -> np.ndarray:
    """Spherical interpolation from ``a`` to ``b`` at ``t`` (broadcast), shortest arc."""
    a = normalize(a)
    b = normalize(b)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(dot < 0.0, -b, b)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    small = sin_theta < 1e-6
    safe = np.where(small, 1.0, sin_theta)
    wa = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    wb = np.where(small, t, np.sin(t * theta) / safe)
    return normalize(wa * a + wb * b)
