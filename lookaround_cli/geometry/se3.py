"""Rigid transforms (SE(3)) as 4x4 float64 matrices.

Conventions: ``T_a_b`` maps points expressed in frame ``b`` into frame ``a``
(``p_a = T_a_b @ p_b``). Quaternions are ``(x, y, z, w)`` as in ROS and scipy.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def make_transform(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """Build a 4x4 transform.

    Args:
        rotation: (3, 3) rotation matrix.
        translation: (3,) translation in metres.

    Returns:
        (4, 4) float64 homogeneous transform.
    """
    T = np.eye(4)
    T[:3, :3] = rotation
    T[:3, 3] = translation
    return T


def from_quat_trans(quat_xyzw: np.ndarray | Sequence[float], translation: np.ndarray) -> np.ndarray:
    """Transform from a quaternion ``(x, y, z, w)`` (need not be unit) and a translation (m).

    Raises:
        ValueError: if the quaternion has zero or non-finite norm.
    """
    x, y, z, w = (float(v) for v in quat_xyzw)
    n2 = x * x + y * y + z * z + w * w
    if not (n2 > 1e-24) or n2 == float("inf"):
        raise ValueError(f"invalid quaternion {[x, y, z, w]}")
    s = 2.0 / n2  # plain arithmetic: this runs for every TF message of a log (scipy costs ~50x more)
    T = np.eye(4)
    T[:3, :3] = (
        (1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)),
        (s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)),
        (s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)),
    )
    T[:3, 3] = translation
    return T


def to_quat_trans(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split a (4, 4) transform into quaternion ``(x, y, z, w)`` and translation (3,)."""
    from scipy.spatial.transform import Rotation  # imported when needed: scipy.spatial costs ~0.15 s of start-up

    return Rotation.from_matrix(T[:3, :3]).as_quat(), T[:3, 3].copy()


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid (4, 4) transform."""
    R = T[:3, :3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ T[:3, 3]
    return out


def interpolate(stamps_ns: np.ndarray, transforms: np.ndarray, query_ns: np.ndarray) -> np.ndarray:
    """Interpolate transforms: translation linearly, rotation by slerp.

    Args:
        stamps_ns: (N,) strictly increasing int64 sample stamps.
        transforms: (N, 4, 4) samples.
        query_ns: (M,) int64 query stamps, each within ``[stamps_ns[0], stamps_ns[-1]]``.

    Returns:
        (M, 4, 4) interpolated transforms.

    Raises:
        ValueError: if a query lies outside the sampled interval (never extrapolate).
    """
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    query_ns = np.atleast_1d(np.asarray(query_ns, dtype=np.int64))
    if len(stamps_ns) == 0 or query_ns.min() < stamps_ns[0] or query_ns.max() > stamps_ns[-1]:
        raise ValueError("query stamp outside the sampled interval")
    out = np.tile(np.eye(4), (len(query_ns), 1, 1))
    if len(stamps_ns) == 1:
        out[:] = transforms[0]
        return out
    t0 = stamps_ns[0]
    times = (stamps_ns - t0).astype(np.float64)
    q = (query_ns - t0).astype(np.float64)
    from scipy.spatial.transform import Rotation, Slerp

    slerp = Slerp(times, Rotation.from_matrix(transforms[:, :3, :3]))
    out[:, :3, :3] = slerp(q).as_matrix()
    for axis in range(3):
        out[:, axis, 3] = np.interp(q, times, transforms[:, axis, 3])
    return out


def rotation_angle(T: np.ndarray) -> float:
    """Rotation angle (rad) of the rotation part of a (4, 4) transform."""
    c = (np.trace(T[:3, :3]) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


# Fixed conversions between axis conventions.
#: OpenGL/Habitat camera (x right, y up, looking down -z) -> OpenCV optical (x right, y down, z fwd).
T_GL_CV = np.diag([1.0, -1.0, -1.0, 1.0])
