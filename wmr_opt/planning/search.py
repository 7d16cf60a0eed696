"""Shortest paths on the visibility graph: Dijkstra (the paper's pseudocode, binary heap).

:class:`Planner` builds the graph of a free space once and answers many start/goal
queries: the start and goal are joined to the graph nodes they see along tangent
lines, and Dijkstra's algorithm runs on the augmented graph.
"""

from __future__ import annotations

import heapq
import logging
import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import dijkstra as csgraph_dijkstra

from wmr_opt.errors import NoPathError
from wmr_opt.planning.geometry import FreeSpace
from wmr_opt.planning.visibility import VisibilityGraph

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class DijkstraResult:
    """Result of :func:`dijkstra`.

    Attributes
    ----------
    path : list of int
        Node indices from source to target (empty if unreachable).
    length : float
        Path length (``inf`` if unreachable).
    visited : int
        Number of nodes extracted from the queue (settled) before stopping.
    """

    path: list[int]
    length: float
    visited: int


def dijkstra(adjacency: list[list[tuple[int, float]]], source: int,
             target: int) -> DijkstraResult:
    """Dijkstra's shortest path as in the paper's §2.2, with a binary heap.

    Parameters
    ----------
    adjacency : list of list of (int, float)
        ``adjacency[u]`` lists ``(v, w(u, v))`` with ``w >= 0``.
    source, target : int
        Node indices.

    Returns
    -------
    DijkstraResult
        Stops as soon as ``target`` is extracted (Extract-Min).
    """
    n = len(adjacency)
    dist = [math.inf] * n  # d[v] := infinity
    previous = [-1] * n  # previous[v] := undefined
    dist[source] = 0.0
    settled = [False] * n  # S := empty set
    queue = [(0.0, source)]  # Q, lazily updated
    visited = 0
    while queue:
        d_u, u = heapq.heappop(queue)  # u := Extract-Min(Q)
        if settled[u]:
            continue
        settled[u] = True  # S := S union {u}
        visited += 1
        if u == target:
            break
        for v, w in adjacency[u]:  # relax (u, v)
            if dist[v] > d_u + w:
                dist[v] = d_u + w
                previous[v] = u
                heapq.heappush(queue, (dist[v], v))  # Update(Q)
    if not math.isfinite(dist[target]):
        return DijkstraResult([], math.inf, visited)
    path = [target]
    while path[-1] != source:
        path.append(previous[path[-1]])
    return DijkstraResult(path[::-1], dist[target], visited)


@dataclass(frozen=True)
class PlannedPath:
    """A shortest collision-free polyline.

    Attributes
    ----------
    points : numpy.ndarray
        ``(k, 2)`` waypoints [m] from start to goal (start and goal included).
    length_m : float
        Length of the polyline [m].
    visited : int
        Nodes settled by Dijkstra before reaching the goal.
    query_s : float
        Wall-clock time of the query [s].
    """

    points: np.ndarray
    length_m: float
    visited: int
    query_s: float


class Planner:
    """Shortest-path planner over a fixed free space (graph built once).

    Parameters
    ----------
    free : FreeSpace
        The free space of the grown map.
    raster_cells : int, optional
        Resolution of the visibility tester's rejection raster.
    """

    def __init__(self, free: FreeSpace, raster_cells: int | None = None) -> None:
        self.free = free
        self.graph = VisibilityGraph(free, raster_cells)
        g = self.graph
        # Each undirected edge stored once; queries append the start and goal rows.
        base = coo_matrix((g.edge_length_m, (g.edge_i, g.edge_j)),
                          shape=(g.n_nodes, g.n_nodes)).tocsr()
        self._data, self._indices, self._indptr = base.data, base.indices, base.indptr

    def adjacency(self) -> list[list[tuple[int, float]]]:
        """The graph's adjacency lists (for :func:`dijkstra`)."""
        adj: list[list[tuple[int, float]]] = [[] for _ in range(self.graph.n_nodes)]
        for i, j, w in zip(self.graph.edge_i, self.graph.edge_j, self.graph.edge_length_m,
                           strict=True):
            adj[int(i)].append((int(j), float(w)))
            adj[int(j)].append((int(i), float(w)))
        return adj

    def query(self, start: tuple[float, float], goal: tuple[float, float]) -> PlannedPath:
        """Shortest path from ``start`` to ``goal``.

        Raises
        ------
        GeometryError
            If the start or goal lies inside a grown obstacle or outside the bounds.
        NoPathError
            If the goal is not reachable (another free component, or blocked).
        """
        t0 = time.perf_counter()
        g = self.graph
        ws = g.point_wedges(start, "start")
        wg = g.point_wedges(goal, "goal")
        s_pt, g_pt = ws.point, wg.point
        if ws.component != wg.component:
            raise NoPathError(f"goal {tuple(goal)} is not reachable from start {tuple(start)}: "
                              "they lie in different components of the free space "
                              "(an enclosed pocket or a blocked passage)")
        if np.all(s_pt == g_pt):
            return PlannedPath(np.array([s_pt, g_pt]), 0.0, 0, time.perf_counter() - t0)
        # One batch of segment tests: start -> nodes, goal -> nodes, start -> goal.
        si, gi = g.tangent_candidates(ws), g.tangent_candidates(wg)
        direct = bool(ws.admits(g_pt[None])[0] and wg.admits(s_pt[None])[0])
        P = np.vstack([np.broadcast_to(s_pt, (len(si), 2)), np.broadcast_to(g_pt, (len(gi), 2)),
                       s_pt[None]])
        Q = np.vstack([g.nodes[si], g.nodes[gi], g_pt[None]])
        if not direct:
            P, Q = P[:-1], Q[:-1]
        ok = g.tester.clear(P, Q)
        if direct and ok[-1]:
            length = float(np.hypot(*(g_pt - s_pt)))
            return PlannedPath(np.array([s_pt, g_pt]), length, 0, time.perf_counter() - t0)
        si, gi = si[ok[:len(si)]], gi[ok[len(si):len(si) + len(gi)]]
        sd = np.hypot(*(g.nodes[si] - s_pt).T)
        gd = np.hypot(*(g.nodes[gi] - g_pt).T)
        n = g.n_nodes
        S, G = n, n + 1
        nnz = len(self._data)
        order_s, order_g = np.argsort(si), np.argsort(gi)
        mat = csr_matrix((np.concatenate([self._data, sd[order_s], gd[order_g]]),
                          np.concatenate([self._indices, si[order_s], gi[order_g]]),
                          np.concatenate([self._indptr, [nnz + len(si), nnz + len(si) + len(gi)]])),
                         shape=(n + 2, n + 2))
        # csgraph treats explicit zeros as missing edges; coincident nodes are excluded.
        dist, pred = csgraph_dijkstra(mat, directed=False, indices=S, return_predecessors=True)
        if not math.isfinite(dist[G]):
            raise NoPathError(f"goal {tuple(goal)} is not reachable from start {tuple(start)}")
        order = [G]
        while order[-1] != S:
            order.append(int(pred[order[-1]]))
        order.reverse()
        pts = np.vstack([s_pt] + [g.nodes[k] for k in order[1:-1]] + [g_pt])
        visited = int(np.count_nonzero(dist <= dist[G]))
        return PlannedPath(pts, float(dist[G]), visited, time.perf_counter() - t0)


def polyline_length(points: np.ndarray) -> float:
    """Length of a polyline ``(k, 2)`` [m]."""
    pts = np.asarray(points, dtype=float)
    return float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))
