"""A TF tree (like ROS tf2) over a whole log: static and dynamic edges, lookups at any stamp.

Edges are ``T_parent_child``. Static edges hold for all time. Dynamic edges are interpolated
between their samples (translation linearly, rotation by slerp) and are **never extrapolated**:
a lookup outside an edge's sample span fails with a reason. Each frame has at most one parent
(as in tf2); a second parent for the same child is reported as a conflict.
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

from lookaround_cli.geometry.se3 import from_quat_trans, invert


Quat = tuple[float, float, float, float]


def _quat(T: np.ndarray) -> Quat:
    """Unit quaternion ``(x, y, z, w)`` of the rotation part of a (4, 4) or (3, 3) matrix.

    Shepperd's method (the largest of ``w``, ``x``, ``y``, ``z`` first, as scipy does), in plain
    float arithmetic: a TF lookup needs two of these per dynamic edge, and scipy's ``Rotation``
    costs about 0.1 ms per call.
    """
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = T[:3, :3].tolist()
    tr = m00 + m11 + m22
    if tr >= m00 and tr >= m11 and tr >= m22:
        x, y, z, w = m21 - m12, m02 - m20, m10 - m01, 1.0 + tr
    elif m00 >= m11 and m00 >= m22:
        x, y, z, w = 1.0 + 2.0 * m00 - tr, m01 + m10, m02 + m20, m21 - m12
    elif m11 >= m22:
        x, y, z, w = m01 + m10, 1.0 + 2.0 * m11 - tr, m12 + m21, m02 - m20
    else:
        x, y, z, w = m02 + m20, m12 + m21, 1.0 + 2.0 * m22 - tr, m10 - m01
    n = math.sqrt(x * x + y * y + z * z + w * w)
    return x / n, y / n, z / n, w / n


def _qmul(a: Quat, b: Quat) -> Quat:
    """Hamilton product ``a * b`` of ``(x, y, z, w)`` quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def slerp_quat(q0: Quat, q1: Quat, a: float) -> Quat:
    """Spherical interpolation from unit quaternion ``q0`` (``a = 0``) to ``q1`` (``a = 1``).

    The shorter way round, as scipy's ``Slerp`` (``q0 * exp(a * log(q0^-1 q1))``, rotation angle of
    ``q0^-1 q1`` in [0, pi]); the rotations agree with scipy's to about 1e-15.

    Args:
        q0, q1: ``(x, y, z, w)`` unit quaternions.
        a: interpolation parameter in [0, 1].

    Returns:
        The interpolated unit quaternion ``(x, y, z, w)``.
    """
    x, y, z, w = _qmul((-q0[0], -q0[1], -q0[2], q0[3]), q1)
    if w < 0:
        x, y, z, w = -x, -y, -z, -w
    s = math.sqrt(x * x + y * y + z * z)  # sin(angle / 2)
    half = math.atan2(s, w)
    if s < 1e-300:
        return q0
    k = math.sin(a * half) / s
    return _qmul(q0, (k * x, k * y, k * z, math.cos(a * half)))


class TfLookupError(LookupError):
    """A transform cannot be computed; ``str(e)`` says why (no path, would extrapolate...).

    Attributes:
        retry: True when more TF data later in the log could still make the lookup succeed
            (frame not seen yet, stamp after the last sample so far); False when it never can
            (stamp before an edge's first sample, a gap).
    """

    def __init__(self, message: str, retry: bool = False) -> None:
        super().__init__(message)
        self.retry = retry


class _DynamicEdge:
    """Samples of one dynamic edge in growable arrays (amortised O(1) append, lazy re-sort)."""

    def __init__(self, parent: str) -> None:
        self.parent = parent
        self.n = 0
        self._stamps = np.empty(16, dtype=np.int64)
        self._T = np.empty((16, 4, 4))
        self._sorted = True

    def append(self, stamp_ns: int, T: np.ndarray) -> None:
        if self.n == len(self._stamps):
            self._stamps = np.resize(self._stamps, 2 * self.n)
            self._T = np.resize(self._T, (2 * self.n, 4, 4))
        if self.n and stamp_ns <= self._stamps[self.n - 1]:
            self._sorted = False
        self._stamps[self.n] = stamp_ns
        self._T[self.n] = T
        self.n += 1

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(stamps (N,), T (N, 4, 4)), sorted by stamp; for equal stamps the last sample received wins."""
        if not self._sorted:
            st, T = self._stamps[: self.n], self._T[: self.n]
            order = np.argsort(st, kind="stable")
            st, T = st[order], T[order]
            keep = np.r_[st[1:] != st[:-1], True]
            self.n = int(keep.sum())
            self._stamps[: self.n], self._T[: self.n] = st[keep], T[keep]
            self._sorted = True
        return self._stamps[: self.n], self._T[: self.n]


class TfTree:
    """Collects TF samples, then answers ``lookup(target, source, stamp_ns)``.

    Usage: call :meth:`add` for every sample (any order), then lookups. Adding after a lookup is
    allowed; arrays are re-sorted lazily.

    Args:
        max_gap_ns: dynamic edges whose neighbouring samples around the query are further apart than
            this are treated as a gap (no interpolation across dropouts). None disables the check.
    """

    def __init__(self, max_gap_ns: int | None = None) -> None:
        self.max_gap_ns = max_gap_ns
        self._static: dict[str, tuple[str, np.ndarray]] = {}
        self._dyn: dict[str, _DynamicEdge] = {}
        self.conflicts: dict[str, set[str]] = defaultdict(set)

    # ---- building -----------------------------------------------------------------------------
    def add(self, parent: str, child: str, T: np.ndarray, stamp_ns: int, static: bool) -> None:
        """Add one sample of edge ``parent -> child`` (``T`` is (4, 4) ``T_parent_child``)."""
        parent, child = parent.lstrip("/"), child.lstrip("/")
        if not parent or not child or parent == child:
            return
        known = self._parent_of(child)
        if known is not None and known != parent:
            self.conflicts[child].update({known, parent})
            return
        if static:
            self._static[child] = (parent, np.asarray(T, dtype=np.float64))
            self._dyn.pop(child, None)
            return
        if child in self._static:
            return
        edge = self._dyn.get(child)
        if edge is None:
            edge = self._dyn[child] = _DynamicEdge(parent)
        edge.append(int(stamp_ns), T)

    def _parent_of(self, child: str) -> str | None:
        if child in self._static:
            return self._static[child][0]
        if child in self._dyn:
            return self._dyn[child].parent
        return None

    # ---- queries ------------------------------------------------------------------------------
    @property
    def frames(self) -> set[str]:
        """All frame names seen."""
        out: set[str] = set()
        for child, (parent, _) in self._static.items():
            out |= {child, parent}
        for child, edge in self._dyn.items():
            out |= {child, edge.parent}
        return out

    def parent(self, frame: str) -> str | None:
        """The parent of ``frame`` or None for a root / unknown frame."""
        return self._parent_of(frame.lstrip("/"))

    def is_static(self, frame: str) -> bool:
        """Whether the edge from ``frame`` to its parent is static."""
        return frame.lstrip("/") in self._static

    def chain_to_root(self, frame: str) -> list[str]:
        """``[frame, parent, grandparent, ..., root]``."""
        chain = [frame.lstrip("/")]
        while (p := self._parent_of(chain[-1])) is not None:
            if p in chain:  # a cycle would loop forever; report it as a conflict
                self.conflicts[p].add(chain[-1])
                break
            chain.append(p)
        return chain

    def root(self, frame: str) -> str:
        """The root of the tree ``frame`` belongs to."""
        return self.chain_to_root(frame)[-1]

    def span(self, frame: str) -> tuple[int, int] | None:
        """Intersection of the sample spans of the dynamic edges from ``frame`` to its root (ns).

        Returns None when the chain is fully static (valid for all time).
        """
        lo, hi, any_dyn = -(2**62), 2**62, False
        for f in self.chain_to_root(frame)[:-1]:
            if f in self._static:
                continue
            stamps, _ = self._dyn[f].arrays()
            lo, hi, any_dyn = max(lo, int(stamps[0])), min(hi, int(stamps[-1])), True
        return (lo, hi) if any_dyn else None

    def _edge_at(self, child: str, stamp_ns: int) -> np.ndarray:
        if child in self._static:
            return self._static[child][1]
        edge = self._dyn[child]
        parent = edge.parent
        stamps, Ts = edge.arrays()
        if stamp_ns < stamps[0] or stamp_ns > stamps[-1]:
            raise TfLookupError(
                f"{parent} -> {child}: stamp {stamp_ns * 1e-9:.3f} s is outside its samples "
                f"[{stamps[0] * 1e-9:.3f}, {stamps[-1] * 1e-9:.3f}] s (no extrapolation)",
                retry=stamp_ns > stamps[-1])
        i = int(np.searchsorted(stamps, stamp_ns, side="left"))
        if stamps[i] == stamp_ns:
            return Ts[i].copy()
        t0, t1 = int(stamps[i - 1]), int(stamps[i])
        if self.max_gap_ns is not None and t1 - t0 > self.max_gap_ns:
            raise TfLookupError(f"{parent} -> {child}: gap of {(t1 - t0) * 1e-9:.2f} s in its samples around {stamp_ns * 1e-9:.3f} s")
        a = (stamp_ns - t0) / (t1 - t0)
        return from_quat_trans(slerp_quat(_quat(Ts[i - 1]), _quat(Ts[i]), a), (1 - a) * Ts[i - 1, :3, 3] + a * Ts[i, :3, 3])

    def _to_root(self, frame: str, stamp_ns: int) -> tuple[str, np.ndarray]:
        """``(root, T_root_frame)`` at ``stamp_ns``."""
        T = np.eye(4)
        chain = self.chain_to_root(frame)
        for f in chain[:-1]:
            T = self._edge_at(f, stamp_ns) @ T
        return chain[-1], T

    def lookup(self, target: str, source: str, stamp_ns: int) -> np.ndarray:
        """``T_target_source`` at ``stamp_ns`` (maps source-frame points into the target frame).

        Raises:
            TfLookupError: if the frames are unknown, not connected, or a dynamic edge on the
                path would need extrapolation.
        """
        target, source = target.lstrip("/"), source.lstrip("/")
        known = self.frames
        for f in (target, source):
            if f not in known:
                raise TfLookupError(f"frame {f!r} never appears in TF", retry=True)
        # Only walk to the lowest common ancestor so that unrelated edges above it cannot fail.
        ct, cs = self.chain_to_root(target), self.chain_to_root(source)
        common = next((f for f in cs if f in set(ct)), None)
        if common is None:
            raise TfLookupError(
                f"TF frames {source!r} (root {cs[-1]!r}) and {target!r} (root {ct[-1]!r}) are not connected", retry=True)
        T_common_source = np.eye(4)
        for f in cs[: cs.index(common)]:
            T_common_source = self._edge_at(f, stamp_ns) @ T_common_source
        T_common_target = np.eye(4)
        for f in ct[: ct.index(common)]:
            T_common_target = self._edge_at(f, stamp_ns) @ T_common_target
        return invert(T_common_target) @ T_common_source

    def describe(self) -> str:
        """A one-line-per-tree text of the frames (for error messages and ``info``)."""
        roots: dict[str, list[str]] = defaultdict(list)
        for f in sorted(self.frames):
            roots[self.root(f)].append(f)
        return "; ".join(f"{r}: {', '.join(fs)}" for r, fs in roots.items())
