"""Leg trajectories packed into a few flat arrays (city-scale flight data).

Tens of thousands of legs as one :class:`~mctp.geometry.flight.trajectory.Trajectory` each cost
about four times their samples' bytes in Python objects; :class:`PackedLegs` keeps their
samples in four arrays (pairs, offsets, times, positions), possibly memory-mapped from
the geometry cache, and makes a trajectory (views into the arrays) when one is asked for.
"""

from __future__ import annotations

import numpy as np

from mctp.geometry.flight.trajectory import Trajectory


class PackedLegs(dict):
    """Legs ``(k, j) -> Trajectory`` whose samples are packed in flat arrays.

    A ``dict`` to its users: packed legs count as present (each is made when asked for,
    as views into the arrays, and not kept); legs stored into it later, e.g. built on
    demand, are kept in memory beside them.

    Parameters
    ----------
    pairs
        ``(p, 2)`` terminal index pairs.
    offsets
        ``(p + 1,)``: the samples of leg ``r`` are rows ``offsets[r]:offsets[r + 1]``.
    t_s, xyz_m
        ``(n,)`` sample times and ``(n, 3)`` positions of all legs, one after another.
    """

    def __init__(self, pairs: np.ndarray, offsets: np.ndarray, t_s: np.ndarray,
                 xyz_m: np.ndarray) -> None:
        super().__init__()
        pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        self._index = {(int(k), int(j)): r for r, (k, j) in enumerate(pairs.tolist())}
        self._pairs, self._offsets, self._t, self._xyz = pairs, offsets, t_s, xyz_m

    @classmethod
    def from_legs(cls, pairs, legs) -> PackedLegs:
        """Pack ``legs`` (trajectories, or ``(t_s, xyz_m)`` array pairs) of ``pairs``."""
        legs = [(leg.t_s, leg.xyz_m) if isinstance(leg, Trajectory) else leg for leg in legs]
        counts = np.array([len(t) for t, _ in legs], dtype=np.int64)
        return cls(np.asarray(pairs, dtype=np.int64).reshape(-1, 2),
                   np.r_[0, np.cumsum(counts)].astype(np.int64),
                   np.concatenate([t for t, _ in legs]) if legs else np.zeros(0),
                   np.concatenate([x for _, x in legs]) if legs else np.zeros((0, 3)))

    def __contains__(self, key) -> bool:
        return dict.__contains__(self, key) or key in self._index

    def __missing__(self, key) -> Trajectory:
        row = self._index[key]
        lo, hi = self._offsets[row], self._offsets[row + 1]
        return Trajectory(self._t[lo:hi], self._xyz[lo:hi])

    def __len__(self) -> int:
        return len(self._index) + sum(1 for key in dict.keys(self) if key not in self._index)

    def __iter__(self):
        yield from self._index
        yield from (key for key in dict.keys(self) if key not in self._index)

    def keys(self):
        return list(iter(self))

    @property
    def nbytes(self) -> int:
        """Bytes of the packed arrays."""
        return int(self._pairs.nbytes + self._offsets.nbytes + self._t.nbytes
                   + self._xyz.nbytes)

    def packed(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``pairs, offsets, t_s, xyz_m`` of every leg, the packed ones and those added."""
        extra = [key for key in dict.keys(self) if key not in self._index]
        if not extra:
            return self._pairs, self._offsets, np.asarray(self._t), np.asarray(self._xyz)
        more = PackedLegs.from_legs(extra, [dict.__getitem__(self, key) for key in extra])
        return (np.concatenate([self._pairs, more._pairs]),
                np.r_[self._offsets, self._offsets[-1] + more._offsets[1:]],
                np.concatenate([self._t, more._t]), np.concatenate([self._xyz, more._xyz]))
