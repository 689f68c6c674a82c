"""3-vector and 3 x 3 rotation arithmetic on plain tuples, for the 1 kHz state read.

PyBullet returns tuples; for vectors of three numbers, Python float arithmetic is several
times faster than building NumPy arrays (``np.cross`` alone costs tens of microseconds on
NumPy 2). Rotation matrices are row-major 9-tuples, as ``pybullet.getMatrixFromQuaternion``
returns them. Tested against NumPy in ``tests/test_sim_sensors.py``.
"""

from __future__ import annotations

__all__ = [
    "Mat3",
    "Vec3",
    "add",
    "cross",
    "m_v",
    "mat_mul",
    "mat_t",
    "mt_v",
    "point_velocity",
    "scale",
    "sub",
]

Vec3 = tuple[float, float, float]
Mat3 = tuple[float, float, float, float, float, float, float, float, float]


def add(a: Vec3, b: Vec3) -> Vec3:
    """a + b."""
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a: Vec3, b: Vec3) -> Vec3:
    """a - b."""
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(s: float, a: Vec3) -> Vec3:
    """s a."""
    return (s * a[0], s * a[1], s * a[2])


def cross(a: Vec3, b: Vec3) -> Vec3:
    """a x b."""
    return (
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


def point_velocity(v: Vec3, w: Vec3, p: Vec3, origin: Vec3) -> Vec3:
    """Velocity of the point p of a rigid body whose point ``origin`` moves at v and which
    turns at w: v + w x (p - origin)."""
    wx, wy, wz = w
    dx, dy, dz = p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]
    return (
        v[0] + (wy * dz - wz * dy),
        v[1] + (wz * dx - wx * dz),
        v[2] + (wx * dy - wy * dx),
    )


def m_v(r: Mat3, v: Vec3) -> Vec3:
    """R v."""
    return (
        r[0] * v[0] + r[1] * v[1] + r[2] * v[2],
        r[3] * v[0] + r[4] * v[1] + r[5] * v[2],
        r[6] * v[0] + r[7] * v[1] + r[8] * v[2],
    )


def mt_v(r: Mat3, v: Vec3) -> Vec3:
    """R^T v."""
    return (
        r[0] * v[0] + r[3] * v[1] + r[6] * v[2],
        r[1] * v[0] + r[4] * v[1] + r[7] * v[2],
        r[2] * v[0] + r[5] * v[1] + r[8] * v[2],
    )


def mat_t(r: Mat3) -> Mat3:
    """R^T."""
    return (r[0], r[3], r[6], r[1], r[4], r[7], r[2], r[5], r[8])


def mat_mul(a: Mat3, b: Mat3) -> Mat3:
    """A B."""
    return (
        a[0] * b[0] + a[1] * b[3] + a[2] * b[6],
        a[0] * b[1] + a[1] * b[4] + a[2] * b[7],
        a[0] * b[2] + a[1] * b[5] + a[2] * b[8],
        a[3] * b[0] + a[4] * b[3] + a[5] * b[6],
        a[3] * b[1] + a[4] * b[4] + a[5] * b[7],
        a[3] * b[2] + a[4] * b[5] + a[5] * b[8],
        a[6] * b[0] + a[7] * b[3] + a[8] * b[6],
        a[6] * b[1] + a[7] * b[4] + a[8] * b[7],
        a[6] * b[2] + a[7] * b[5] + a[8] * b[8],
    )
