"""Who talks to whom: communication topologies as compressed neighbour lists.

A topology is turned into CSR arrays ``(ptr, idx)``: robot i's neighbours (0-based) are
``idx[ptr[i]:ptr[i + 1]]``. The ring follows the paper's indices literally: robot i's
neighbours are i − 1 and i + 1 (mod N). For N = 2 both are the other robot, so the single edge
is **counted twice**, exactly as Eq. 3 reads with indices mod 2 — which also keeps the ring
mode formula λ_k = 2 − 2 cos(2πk/N) true for every N ≥ 2.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from formationlab.errors import ConfigError, UnknownNameError

__all__ = ["TOPOLOGIES", "Topology", "build_topology", "ring_eigenvalues"]

TOPOLOGIES = ("ring", "chain", "complete")


@dataclass(frozen=True)
class Topology:
    """Neighbour lists of a team (0-based, CSR).

    Examples
    --------
    >>> ring = build_topology("ring", 4)
    >>> ring.n_robots, ring.max_degree, ring.neighbours(0).tolist()
    (4, 2, [3, 1])
    >>> ring.as_lists()  # 1-based, as in scenario files
    [[4, 2], [1, 3], [2, 4], [3, 1]]
    >>> ring.edges().tolist()
    [[0, 1], [0, 3], [1, 2], [2, 3]]
    """

    ptr: np.ndarray
    idx: np.ndarray

    @property
    def n_robots(self) -> int:
        return len(self.ptr) - 1

    @property
    def max_degree(self) -> int:
        return int(np.diff(self.ptr).max())

    def neighbours(self, i: int) -> np.ndarray:
        return self.idx[self.ptr[i] : self.ptr[i + 1]]

    def edges(self) -> np.ndarray:
        """Distinct undirected pairs ``(i, j)``, i < j, shape ``(E, 2)`` (read-only)."""
        return self._edges

    @functools.cached_property
    def _edges(self) -> np.ndarray:
        # once per topology: a sweep's runs share their compiled topology
        src = np.repeat(np.arange(self.n_robots), np.diff(self.ptr))
        pairs = np.sort(np.stack([src, self.idx], axis=1), axis=1)
        edges = np.unique(pairs, axis=0).astype(np.int64)
        edges.setflags(write=False)
        return edges

    def laplacian(self) -> np.ndarray:
        """Graph Laplacian with multiplicity (row i: degree on the diagonal, −1 per listing)."""
        n = self.n_robots
        lap = np.zeros((n, n))
        src = np.repeat(np.arange(n), np.diff(self.ptr))
        np.add.at(lap, (src, self.idx), -1.0)
        lap[np.arange(n), np.arange(n)] += np.diff(self.ptr)
        return lap

    def as_lists(self) -> list[list[int]]:
        """1-based neighbour lists, the explicit form used in scenario files."""
        return [[int(j) + 1 for j in self.neighbours(i)] for i in range(self.n_robots)]


def _csr(lists: Sequence[Sequence[int]]) -> Topology:
    ptr = np.zeros(len(lists) + 1, dtype=np.int64)
    ptr[1:] = np.cumsum([len(x) for x in lists])
    flat = [j for x in lists for j in x]
    idx = np.asarray(flat, dtype=np.int64).reshape(-1)
    return Topology(ptr, idx)


def build_topology(
    spec: str | Sequence[Sequence[int]], n: int, field: str = "topology"
) -> Topology:
    """Neighbour lists for ``n`` robots.

    Parameters
    ----------
    spec : {"ring", "chain", "complete"} or list of lists
        A named topology, or explicit 1-based neighbour lists, one per robot.
    n : int
        Number of robots (≥ 2: every topology here couples robots).

    Examples
    --------
    >>> build_topology("ring", 4).as_lists()
    [[4, 2], [1, 3], [2, 4], [3, 1]]
    >>> build_topology("chain", 3).as_lists()
    [[2], [1, 3], [2]]
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 2:
        raise ConfigError("robots", n, "at least 2 robots for a coupled topology")
    if isinstance(spec, str):
        if spec == "ring":
            return _csr([[(i - 1) % n, (i + 1) % n] for i in range(n)])
        if spec == "chain":
            return _csr([[j for j in (i - 1, i + 1) if 0 <= j < n] for i in range(n)])
        if spec == "complete":
            return _csr([[j for j in range(n) if j != i] for i in range(n)])
        raise UnknownNameError(field, spec, [*TOPOLOGIES, "an explicit neighbour list"])
    return _explicit(spec, n, field)


def _explicit(spec: Sequence[Sequence[int]], n: int, field: str) -> Topology:
    if not isinstance(spec, Sequence) or len(spec) != n:
        raise ConfigError(field, spec, f"'ring', 'chain', 'complete' or {n} neighbour lists")
    lists = []
    for i, row in enumerate(spec):
        where = f"{field}[{i + 1}]"
        if isinstance(row, str | bytes) or not isinstance(row, Sequence):
            raise ConfigError(where, row, "a list of robot numbers")
        out = []
        for j in row:
            if isinstance(j, bool) or not isinstance(j, int | np.integer) or not 1 <= j <= n:
                raise ConfigError(where, j, f"a robot number from 1 to {n}")
            if j == i + 1:
                raise ConfigError(where, j, "another robot (a robot is not its own neighbour)")
            out.append(int(j) - 1)
        lists.append(out)
    return _csr(lists)


def ring_eigenvalues(n: int) -> np.ndarray:
    """Eigenvalues λ_k = 2 − 2cos(2πk/N), k = 0…N−1, of the ring Laplacian.

    Examples
    --------
    >>> ring_eigenvalues(4).round(12).tolist()
    [0.0, 2.0, 4.0, 2.0]
    >>> bool(np.allclose(np.sort(ring_eigenvalues(5)),
    ...                  np.linalg.eigvalsh(build_topology("ring", 5).laplacian())))
    True
    """
    k = np.arange(n)
    return 2.0 - 2.0 * np.cos(2.0 * np.pi * k / n)
