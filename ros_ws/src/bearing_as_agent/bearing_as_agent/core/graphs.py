"""Graphs and bearing rigidity (Section II-A, II-C).

A Graph is undirected and connected; its edges are stored as an int array (M, 2) with i < j, rows sorted
lexicographically, and `neighbors[i]` is sorted (neighbour sums are in sorted-id order everywhere).

Bearing rigidity is a generic property: `is_ibr` evaluates rank L_beta = 3N - 4 at random (generic)
positions drawn from a fixed seed, so the answer is deterministic.

Generators for large N (docs/method.md, "Defaults at larger N"): `rigid` links each drone to its RIGID_K nearest neighbours in the
desired formation (degree bounded, independent of N) and checks IBR at that formation; `rbr`'s greedy search
grows like N^5 and is refused above RBR_MAX_N.
"""
from __future__ import annotations

import itertools
import re
from dataclasses import dataclass, field

import numpy as np

from .bearings import bearing_laplacian

GRAPH_NAMES = ("line", "cycle", "complete", "rbr", "rigid", "custom")
# rigid: each drone linked to this many nearest neighbours in the desired formation (edges symmetrised).
RIGID_K = 4
# rbr: the largest N its greedy chord search builds in a few seconds (docs/method.md, "Defaults at larger N").
RBR_MAX_N = 12


class GraphError(ValueError):
    """A graph description is invalid; the message is one line that names the problem."""


@dataclass(frozen=True)
class Graph:
    name: str
    n: int
    edges: np.ndarray = field(repr=False)
    neighbors: tuple = field(init=False, repr=False)

    def __post_init__(self):
        edges = _check_edges(self.edges, self.n)
        object.__setattr__(self, "edges", edges)
        nb = [[] for _ in range(self.n)]
        for i, j in edges:
            nb[i].append(int(j))
            nb[j].append(int(i))
        object.__setattr__(self, "neighbors", tuple(sorted(x) for x in nb))
        if not is_connected(self):
            raise GraphError(f"graph '{self.name}' is disconnected")

    @property
    def m(self) -> int:
        return len(self.edges)

    def edge_list(self) -> str:
        return ",".join(f"{i}-{j}" for i, j in self.edges)


def _check_edges(edges, n: int) -> np.ndarray:
    if n < 2:
        raise GraphError(f"a graph needs at least 2 drones, got n = {n}")
    arr = np.asarray(edges, dtype=int).reshape(-1, 2)
    seen = set()
    for a, b in arr:
        a, b = int(a), int(b)
        if a == b:
            raise GraphError(f"self loop {a}-{b}")
        if not (0 <= a < n and 0 <= b < n):
            raise GraphError(f"edge {a}-{b} names a drone outside 0..{n - 1}")
        key = (min(a, b), max(a, b))
        if key in seen:
            raise GraphError(f"duplicate edge {key[0]}-{key[1]}")
        seen.add(key)
    out = np.array(sorted(seen), dtype=int).reshape(-1, 2)
    return out


def is_connected(graph: Graph) -> bool:
    n = graph.n
    seen = {0}
    stack = [0]
    while stack:
        i = stack.pop()
        for j in graph.neighbors[i]:
            if j not in seen:
                seen.add(j)
                stack.append(j)
    return len(seen) == n


def parse_edges(text: str, n: int) -> np.ndarray:
    """Parse "0-1,1-2,..." into a sorted (M, 2) int array; GraphError on malformed text, self loop,
    duplicate edge or an id outside 0..n-1 (connectivity is checked by Graph)."""
    if not isinstance(text, str) or not text.strip():
        raise GraphError("edge list is empty; expected e.g. '0-1,1-2'")
    pairs = []
    for tok in text.split(","):
        tok = tok.strip()
        m = re.fullmatch(r"(\d+)\s*-\s*(\d+)", tok)
        if not m:
            raise GraphError(f"malformed edge '{tok}'; expected 'i-j' with integer ids, e.g. '0-1,1-2'")
        pairs.append((int(m.group(1)), int(m.group(2))))
    return _check_edges(pairs, n)


def line(n: int) -> Graph:
    return Graph("line", n, [(i, i + 1) for i in range(n - 1)])


def cycle(n: int) -> Graph:
    if n < 3:
        raise GraphError(f"a cycle needs at least 3 drones, got n = {n}")
    return Graph("cycle", n, [(i, i + 1) for i in range(n - 1)] + [(0, n - 1)])


def complete(n: int) -> Graph:
    return Graph("complete", n, list(itertools.combinations(range(n), 2)))


# The paper's 1-redundantly rigid graph for N = 7 (docs/method.md): 7-cycle + chords 0-3, 1-5, 2-6, 0-4.
_RBR7_CHORDS = [(0, 3), (1, 5), (2, 6), (0, 4)]


def rbr(n: int) -> Graph:
    """A 1-redundantly bearing rigid graph: IBR, and still IBR after removing any single edge.

    N = 7: the 7-cycle plus chords 0-3, 1-5, 2-6, 0-4 (docs/method.md). Other N: the N-cycle plus chords added
    greedily (each time the chord that most raises the summed rank of L_beta over the graph and all its
    one-edge-removed subgraphs; ties broken by the longest cyclic span, then by ids) until the graph is
    1-redundantly rigid. Verified numerically; GraphError if impossible (N < 4).
    """
    if n < 4:
        raise GraphError(f"no 1-redundantly bearing rigid graph with n = {n} < 4 drones")
    if n > RBR_MAX_N:
        raise GraphError(f"n = {n} is too large for graph 'rbr' (its greedy search is limited to n <= "
                         f"{RBR_MAX_N}); use --graph rigid")
    base = [(i, i + 1) for i in range(n - 1)] + [(0, n - 1)]
    if n == 7:
        g = Graph("rbr", n, base + _RBR7_CHORDS)
        if not is_redundantly_rigid(g):  # pragma: no cover - guarded by a unit test
            raise GraphError("built-in rbr graph for n = 7 is not redundantly rigid")
        return g
    edges = list(base)
    candidates = [c for c in itertools.combinations(range(n), 2) if c not in set(map(tuple, edges))
                  and c != (0, n - 1)]
    rng_pos = _generic_positions(n)
    while True:
        g = Graph("rbr", n, edges)
        if is_redundantly_rigid(g):
            return g
        if not candidates:  # pragma: no cover - the complete graph is redundantly rigid for n >= 4
            raise GraphError(f"could not build a 1-redundantly rigid graph for n = {n}")
        best, best_key = None, None
        for c in candidates:
            trial = edges + [c]
            score = _redundancy_score(np.array(trial), n, rng_pos)
            span = min(c[1] - c[0], n - (c[1] - c[0]))
            key = (score, span, -c[0], -c[1])
            if best_key is None or key > best_key:
                best, best_key = c, key
        edges.append(best)
        candidates.remove(best)


def rigid(n: int, positions=None, k: int = RIGID_K) -> Graph:
    """Bearing rigid graph of bounded degree: drone i linked to its k nearest neighbours (k-d tree) in the
    desired formation `positions` (n, 3) (default: core.scenario.formation_shape(n), the default formation
    at unit scale), edges symmetrised, so every degree is >= min(k, n - 1). GraphError unless it is IBR AT
    that formation (rank L_beta = 3N - 4), or if two desired positions coincide."""
    from scipy.spatial import cKDTree

    from .scenario import formation_shape

    if n < 3:
        raise GraphError(f"graph 'rigid' needs at least 3 drones, got n = {n}")
    pos = formation_shape(n) if positions is None else np.asarray(positions, dtype=float).reshape(n, 3)
    kk = min(int(k), n - 1)
    dist, idx = cKDTree(pos).query(pos, k=kk + 1)
    if np.any(dist[:, 1] <= 0):
        raise GraphError("graph 'rigid': two desired positions coincide")
    # row i of idx: i itself (distance 0) then its neighbours by distance
    a = np.repeat(np.arange(n), kk)
    b = idx[:, 1:].reshape(-1)
    pairs = np.unique(np.sort(np.stack([a, b], axis=1), axis=1), axis=0)
    g = Graph("rigid", n, pairs)
    rank = bearing_rank(g.edges, n, pos[None])
    if rank != 3 * n - 4:
        raise GraphError(f"graph 'rigid' ({kk} nearest neighbours) is not bearing rigid at the desired formation "
                         f"(rank L_beta = {rank} < 3N - 4 = {3 * n - 4}); give a less symmetric --formation")
    return g


def make_graph(name: str, n: int, edges=None, positions=None) -> Graph:
    """Build a graph by name (line|cycle|complete|rbr|rigid|custom). `custom` takes `edges` as text "0-1,1-2"
    or an (M, 2) array; giving `edges` with any other name is an error. `rigid` is built on the desired
    formation `positions` (n, 3) (default: the default formation's shape)."""
    if edges is not None and name not in ("custom",):
        if name in GRAPH_NAMES:
            raise GraphError(f"edges given for graph '{name}'; use name 'custom' for a user edge list")
    if name == "line":
        return line(n)
    if name == "cycle":
        return cycle(n)
    if name == "complete":
        return complete(n)
    if name == "rbr":
        return rbr(n)
    if name == "rigid":
        return rigid(n, positions)
    if name == "custom":
        if edges is None:
            raise GraphError("graph 'custom' needs an edge list, e.g. '0-1,1-2'")
        arr = parse_edges(edges, n) if isinstance(edges, str) else edges
        return Graph("custom", n, arr)
    raise GraphError(f"unknown graph '{name}'; choose one of {', '.join(GRAPH_NAMES)}")


# --- bearing rigidity -------------------------------------------------------------------------------

def _generic_positions(n: int, rng=None, trials: int = 2) -> np.ndarray:
    rng = np.random.default_rng(12345) if rng is None else rng
    return rng.standard_normal((trials, n, 3))


def bearing_rank(edges: np.ndarray, n: int, positions: np.ndarray) -> int:
    """rank L_beta at each of the positions (T, n, 3); returns the maximum (the generic rank)."""
    edges = np.asarray(edges, dtype=int).reshape(-1, 2)
    if len(edges) == 0:
        return 0
    L = bearing_laplacian(positions, edges, n)
    w = np.linalg.eigvalsh(L)
    tol = 1e-9 * np.maximum(w[..., -1:], 1.0)
    return int(np.max(np.sum(w > tol, axis=-1)))


def is_ibr(graph: Graph, rng=None, positions: np.ndarray | None = None) -> bool:
    """Infinitesimally bearing rigid in 3D: rank L_beta = 3N - 4 at generic positions."""
    pos = _generic_positions(graph.n, rng) if positions is None else np.asarray(positions).reshape(-1, graph.n, 3)
    return bearing_rank(graph.edges, graph.n, pos) == 3 * graph.n - 4


def ibr_rank(graph: Graph, positions: np.ndarray) -> int:
    """rank L_beta of the graph at the given positions (n, 3) (IBR there iff it is 3N - 4)."""
    return bearing_rank(graph.edges, graph.n, np.asarray(positions, dtype=float).reshape(1, graph.n, 3))


def is_redundantly_rigid(graph: Graph, rng=None, positions: np.ndarray | None = None) -> bool:
    """1-redundantly bearing rigid: IBR, and IBR after removing any single edge."""
    pos = _generic_positions(graph.n, rng) if positions is None else np.asarray(positions).reshape(-1, graph.n, 3)
    return _redundancy_score(graph.edges, graph.n, pos) == (graph.m + 1) * (3 * graph.n - 4)


def _redundancy_score(edges: np.ndarray, n: int, pos: np.ndarray) -> int:
    edges = np.asarray(edges).reshape(-1, 2)
    total = bearing_rank(edges, n, pos)
    for k in range(len(edges)):
        total += bearing_rank(np.delete(edges, k, axis=0), n, pos)
    return total
