"""Reduced visibility graph of the free space: reflex vertices and bitangent edges.

Only reflex vertices of the free space (convex corners of the grown obstacles) can lie
on a shortest path, and a shortest path turns at a vertex only along a line that is
tangent there (both boundary neighbours on one side). The graph keeps exactly those
vertices and the bitangent segments that lie in the closed free space.

Every decision is made with the exact orientation predicate of
:mod:`wmr_opt.planning.predicates`. Two builds give the same edges:

* ``method="pairs"`` (NumPy): a float pre-filter of the tangent conditions over all
  node pairs, then a conservative raster (cells whose closure lies outside the free
  space, which can never reject a valid segment) and exact segment-edge tests on the
  survivors.
* ``method="grid"`` (compiled, :mod:`wmr_opt.planning.visibility_kernel`): the same
  pre-filter in C, and each segment walked through a uniform grid of the boundary
  edges from its start, stopping at the first certain crossing. Signs the float filter
  cannot certify, and passages through boundary vertices, go to the exact NumPy tests.
  ``method="auto"`` (the default) takes it when a C compiler is available.

A boundary vertex that appears more than once (obstacles touching at a point) is kept
once per occurrence, each with its own free wedge, so a path cannot slip through a
zero-width gap by turning at the touching point.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np
import shapely

from wmr_opt.errors import ConfigError
from wmr_opt.planning.geometry import FreeSpace
from wmr_opt.planning.predicates import in_closed_wedge, orient, orient_points
from wmr_opt.planning.visibility_kernel import (
    GridWalker,
    build_edge_grid,
    load_kernel,
    tangent_pairs,
)

logger = logging.getLogger(__name__)

#: Target number of (segment x edge) pairs per vectorised chunk.
_CHUNK_PAIRS = 2_000_000

#: Builds of :class:`VisibilityGraph`.
METHODS = ("auto", "grid", "pairs")


@dataclass(frozen=True)
class BoundaryVertices:
    """The boundary of the free space: its edges and its vertex wedges.

    Where several rings pass through one point (obstacles touching at a corner), the
    free region near that point is the intersection of the rings' free sides: one or
    more disjoint sectors. Each such sector is one *vertex occurrence* here, so a
    path can never pass from one sector to another through the touching point.

    Attributes
    ----------
    pos, prev, nxt : numpy.ndarray
        ``(n, 2)`` [m]: each vertex occurrence and the rays of its free sector, which
        is swept counter-clockwise from ``nxt - pos`` to ``prev - pos``.
    component : numpy.ndarray
        ``(n,)`` index of the free-space component.
    point_id : numpy.ndarray
        ``(n,)`` id shared by occurrences at identical coordinates.
    reflex : numpy.ndarray
        ``(n,)`` bool: the free sector exceeds pi (a right turn ``prev, pos, nxt``).
    edge_start, edge_end : numpy.ndarray
        ``(m, 2)`` [m]: the boundary edges (free region on their left).
    edge_start_id : numpy.ndarray
        ``(m,)`` point id of each edge's start.
    occ_order, occ_first, occ_count : numpy.ndarray
        Occurrences grouped by point id: ``occ_order[occ_first[k]:][:occ_count[k]]``
        are the occurrences of point ``k``.
    """

    pos: np.ndarray
    prev: np.ndarray
    nxt: np.ndarray
    component: np.ndarray
    point_id: np.ndarray
    reflex: np.ndarray
    edge_start: np.ndarray
    edge_end: np.ndarray
    edge_start_id: np.ndarray
    occ_order: np.ndarray
    occ_first: np.ndarray
    occ_count: np.ndarray


def _split_sectors(apex: np.ndarray, prev: np.ndarray,
                   nxt: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Free sectors at a point where several rings meet: ``[(prev, nxt), ...]``.

    Each ring occurrence blocks the sector swept counter-clockwise from its ``prev``
    ray to its ``nxt`` ray; these blocked sectors are disjoint, and the free sectors
    lie between consecutive ones.
    """
    ang = np.arctan2(prev[:, 1] - apex[1], prev[:, 0] - apex[0])
    order = np.argsort(ang)
    out = []
    for k in range(len(order)):
        cur, nxt_blocked = order[k], order[(k + 1) % len(order)]
        # free sector from cur's nxt ray CCW to the next blocked sector's prev ray
        out.append((prev[nxt_blocked], nxt[cur]))
    return out


def boundary_vertices(free: FreeSpace) -> BoundaryVertices:
    """Collect the boundary edges and vertex sectors of all free components."""
    pos, prev, nxt, comp = [], [], [], []
    for k, poly in enumerate(free.components):
        for ring in [poly.exterior, *poly.interiors]:
            c = np.asarray(ring.coords)[:-1]
            keep = np.any(c != np.roll(c, 1, axis=0), axis=1)
            c = c[keep]
            if len(c) < 3:
                continue
            pos.append(c)
            prev.append(np.roll(c, 1, axis=0))
            nxt.append(np.roll(c, -1, axis=0))
            comp.append(np.full(len(c), k))
    if not pos:
        e2, e1 = np.zeros((0, 2)), np.zeros(0, int)
        return BoundaryVertices(e2, e2, e2, e1, e1, np.zeros(0, bool), e2, e2, e1, e1, e1, e1)
    p, a, b = np.concatenate(pos), np.concatenate(prev), np.concatenate(nxt)
    cmp = np.concatenate(comp)
    _, pid = np.unique(p, axis=0, return_inverse=True)
    pid = pid.reshape(-1)
    edge_start, edge_end, edge_start_id = p, b, pid
    counts = np.bincount(pid)
    multi = counts[pid] > 1
    if np.any(multi):
        vp, va, vb, vc, vid = [p[~multi]], [a[~multi]], [b[~multi]], [cmp[~multi]], [pid[~multi]]
        for point in np.unique(pid[multi]):
            idx = np.nonzero(pid == point)[0]
            for sp, sn in _split_sectors(p[idx[0]], a[idx], b[idx]):
                vp.append(p[idx[0]][None])
                va.append(sp[None])
                vb.append(sn[None])
                vc.append(cmp[idx[:1]])
                vid.append(np.array([point]))
        p, a, b = np.concatenate(vp), np.concatenate(va), np.concatenate(vb)
        cmp, pid = np.concatenate(vc), np.concatenate(vid)
    reflex = orient_points(a, p, b) < 0
    order = np.argsort(pid, kind="stable")
    occ_count = np.bincount(pid, minlength=int(edge_start_id.max()) + 1)
    occ_first = np.cumsum(occ_count) - occ_count
    return BoundaryVertices(p, a, b, cmp, pid, reflex, edge_start, edge_end, edge_start_id,
                            order, occ_first, occ_count)


class SegmentTester:
    """Decides exactly whether straight segments lie in the closed free space.

    A segment whose end points are boundary vertices or free points, and which leaves
    each end point into that point's free wedge, lies in the closed free space iff it
    crosses no boundary edge properly and passes through no boundary vertex from one
    free wedge into another (or into an obstacle).

    Parameters
    ----------
    free : FreeSpace
        The free space.
    verts : BoundaryVertices
        Its boundary vertices.
    raster_cells : int, optional
        Cells along the longer side of the conservative rejection raster; by default
        about ``8 sqrt(n)`` for ``n`` boundary vertices, between 64 and 2048.
    walker : GridWalker, optional
        The compiled grid walk over the boundary edges; with it, segments are walked
        and only those it leaves undecided go to the exact NumPy tests (the raster is
        then never built).
    """

    def __init__(self, free: FreeSpace, verts: BoundaryVertices,
                 raster_cells: int | None = None, walker: GridWalker | None = None) -> None:
        self.verts = verts
        self._free = free
        self._walker = walker
        self._n_edges = len(verts.edge_start)
        self._tree_built: shapely.STRtree | None = None
        self._blocked: np.ndarray | None = None
        # The raster covers the obstacles (walls far away would only dilute it).
        xmin, ymin, xmax, ymax = free.bounds
        if not free.blocked.is_empty:
            bx0, by0, bx1, by1 = free.blocked.bounds
            xmin, ymin = max(xmin, bx0), max(ymin, by0)
            xmax, ymax = max(min(xmax, bx1), xmin + 1e-9), max(min(ymax, by1), ymin + 1e-9)
        span = max(xmax - xmin, ymax - ymin)
        cells = raster_cells or int(np.clip(8.0 * math.sqrt(max(self._n_edges, 1)), 64, 2048))
        self._h = span / cells
        self._origin = np.array([xmin, ymin])
        self._nx = int(math.ceil((xmax - xmin) / self._h))
        self._ny = int(math.ceil((ymax - ymin) / self._h))
        self._stride = self._ny + 3
        if walker is None:
            self._raster()

    @property
    def _tree(self) -> shapely.STRtree:
        """R-tree on the boundary edges (built on first use)."""
        if self._tree_built is None:
            v = self.verts
            self._tree_built = shapely.STRtree(shapely.linestrings(
                np.stack([v.edge_start, v.edge_end], axis=1)))
        return self._tree_built

    def _raster(self) -> np.ndarray:
        """The flat blocked-cell raster with its False border (built on first use)."""
        if self._blocked is None:
            nx, ny = self._nx, self._ny
            core = self._blocked_cells(self._free, self.verts, nx, ny)[:nx, :ny]
            blocked = np.zeros((nx + 3, ny + 3), dtype=bool)  # False border all round
            blocked[1:nx + 1, 1:ny + 1] = core
            self._blocked = blocked.ravel()
        return self._blocked

    def _blocked_cells(self, free: FreeSpace, verts: BoundaryVertices, nx: int,
                       ny: int) -> np.ndarray:
        """Cells lying entirely outside the closed free space, padded by one row/column.

        A cell that no boundary edge meets is entirely inside or entirely outside the
        free space, which its centre decides. The cells an edge meets are those holding
        its end points and those on both sides of each grid line it crosses; positions
        within 1e-6 cell of a grid line mark both neighbours, so rounding can only add
        cells to this set, never drop one.
        """
        a, b = verts.edge_start, verts.edge_end
        near = np.zeros((nx, ny), dtype=bool)
        fuzz = 1e-6

        def mark(u: np.ndarray, v: np.ndarray) -> None:
            iu0, iv0 = np.floor(u), np.floor(v)
            near[np.clip(iu0, 0, nx - 1).astype(np.int64),
                 np.clip(iv0, 0, ny - 1).astype(np.int64)] = True
            # the few positions within fuzz of a grid line: mark both neighbours
            close = ((u - iu0 < fuzz) | (iu0 + 1 - u < fuzz)
                     | (v - iv0 < fuzz) | (iv0 + 1 - v < fuzz))
            if np.any(close):
                uc, vc = u[close], v[close]
                for du in (-fuzz, fuzz):
                    for dv in (-fuzz, fuzz):
                        iu = np.clip(np.floor(uc + du).astype(np.int64), 0, nx - 1)
                        iv = np.clip(np.floor(vc + dv).astype(np.int64), 0, ny - 1)
                        near[iu, iv] = True

        if len(a):
            pa = (a - self._origin) / self._h
            pb = (b - self._origin) / self._h
            mark(pa[:, 0], pa[:, 1])
            mark(pb[:, 0], pb[:, 1])
            for axis in (0, 1):
                lo = np.floor(np.minimum(pa[:, axis], pb[:, axis])) + 1
                hi = np.ceil(np.maximum(pa[:, axis], pb[:, axis])) - 1
                cnt = np.maximum(0, hi - lo + 1).astype(np.int64)
                seg = np.repeat(np.arange(len(a)), cnt)
                k = lo[seg] + (np.arange(len(seg)) - np.repeat(np.cumsum(cnt) - cnt, cnt))
                t = (k - pa[seg, axis]) / (pb[seg, axis] - pa[seg, axis])
                other = pa[seg, 1 - axis] + t * (pb[seg, 1 - axis] - pa[seg, 1 - axis])
                for side in (-0.5, 0.5):
                    if axis == 0:
                        mark(k + side, other)
                    else:
                        mark(other, k + side)
        gx, gy = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
        cx = self._origin[0] + (gx + 0.5) * self._h
        cy = self._origin[1] + (gy + 0.5) * self._h
        region = free.region
        shapely.prepare(region)
        far = ~near
        inside = np.zeros((nx, ny), dtype=bool)
        inside[far] = shapely.contains_xy(region, cx[far], cy[far])
        blocked = np.zeros((nx + 1, ny + 1), dtype=bool)
        blocked[:nx, :ny] = far & ~inside
        return blocked

    def _raster_rejects_flat(self, ps: np.ndarray, ds: np.ndarray, m: np.ndarray) -> np.ndarray:
        """:meth:`_raster_rejects` with all samples in one flat array (small batches)."""
        seg = np.repeat(np.arange(len(ps)), m)
        t = (np.arange(len(seg)) - np.repeat(np.cumsum(m) - m, m) + 0.5) / m[seg]
        fx = np.clip(ps[seg, 0] + t * ds[seg, 0], 0.0, self._nx + 1.5)
        fy = np.clip(ps[seg, 1] + t * ds[seg, 1], 0.0, self._ny + 1.5)
        hit = self._raster()[fx.astype(np.int64) * self._stride + fy.astype(np.int64)]
        out = np.zeros(len(ps), dtype=bool)
        out[seg[hit]] = True
        return out

    def _raster_rejects(self, P: np.ndarray, Q: np.ndarray, spacing_cells: float) -> np.ndarray:
        """Segments with a sample point in a blocked cell (surely not in free space).

        Segments are grouped by their number of samples (rounded up to a 25 % grid) so
        each group is one broadcast ``(segments, samples)`` array.
        """
        ps = (P - self._origin) / self._h + 1.0  # cell units, shifted past the border
        ds = (Q - P) / self._h
        m = np.maximum(1.0, np.ceil(np.hypot(ds[:, 0], ds[:, 1]) / spacing_cells))
        if len(P) < 2048:  # small batches: one flat gather beats per-group overhead
            return self._raster_rejects_flat(ps, ds, m.astype(np.int64))
        bucket = np.ceil(np.log(m) / np.log(1.25)).astype(np.int64)
        out = np.zeros(len(P), dtype=bool)
        order = np.argsort(bucket, kind="stable")
        bounds = np.searchsorted(bucket[order], np.unique(bucket), side="left")
        bounds = np.append(bounds, len(order))
        xmax, ymax = self._nx + 1.5, self._ny + 1.5
        raster = self._raster()
        for lo, hi in zip(bounds[:-1], bounds[1:], strict=True):
            sel = order[lo:hi]
            count = int(np.ceil(1.25 ** bucket[sel[0]]))
            t = (np.arange(count) + 0.5) / count
            fx = ps[sel, 0, None] + ds[sel, 0, None] * t
            fy = ps[sel, 1, None] + ds[sel, 1, None] * t
            # outside the raster -> the False border (truncation == floor for >= 0)
            np.clip(fx, 0.0, xmax, out=fx)
            np.clip(fy, 0.0, ymax, out=fy)
            idx = fx.astype(np.int64)
            idx *= self._stride
            idx += fy.astype(np.int64)
            out[sel] = raster[idx].any(axis=1)
        return out

    def clear(self, P: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """Whether each segment ``P[i] -> Q[i]`` avoids the obstacles' interiors and gaps.

        The end-point wedge conditions are the caller's (see module docstring).

        Parameters
        ----------
        P, Q : numpy.ndarray
            ``(m, 2)`` end points [m].

        Returns
        -------
        numpy.ndarray of bool
            ``(m,)``.
        """
        P = np.asarray(P, dtype=float).reshape(-1, 2)
        Q = np.asarray(Q, dtype=float).reshape(-1, 2)
        ok = np.ones(len(P), dtype=bool)
        if len(P) == 0 or self._n_edges == 0:
            return ok
        if self._walker is not None:
            verdict = self._walker.classify(P, Q)
            ok = verdict == 0
            undecided = np.nonzero(verdict == 2)[0]
            if len(undecided):
                pu, qu = P[undecided], Q[undecided]
                si, ei = self._edge_candidates(pu, qu)
                ok[undecided] = ~self._exact_blocked(pu, qu, si, ei)
            return ok
        live = np.arange(len(P))
        # coarse first: most blocked segments go early (little work: fewer passes)
        cells = float(np.sum(np.hypot(*(Q - P).T))) / self._h
        for spacing in ((8.0, 2.0, 1.0) if cells > 50_000 else (2.0, 1.0)):
            if len(live):
                live = live[~self._raster_rejects(P[live], Q[live], spacing)]
        ok[:] = False
        ok[live] = True
        if len(live) == 0:
            return ok
        si, ei = self._edge_candidates(P[live], Q[live])
        blocked = self._exact_blocked(P[live], Q[live], si, ei)
        ok[live[blocked]] = False
        return ok

    def _edge_candidates(self, P: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(segment, edge) pairs whose bounding boxes meet.

        Long segments are cut into pieces of about 32 raster cells for the tree query,
        so their boxes stay small; the pairs are then merged per whole segment (the
        exact tests always use whole segments).
        """
        if len(P) < 512:  # small batches: the per-piece bookkeeping costs more than it saves
            pairs = self._tree.query(shapely.linestrings(np.stack([P, Q], axis=1)))
            return pairs[0], pairs[1]
        d = Q - P
        m = np.maximum(1, np.ceil(np.hypot(d[:, 0], d[:, 1]) / (32.0 * self._h))).astype(np.int64)
        seg = np.repeat(np.arange(len(P), dtype=np.int64), m)
        k = (np.arange(len(seg)) - np.repeat(np.cumsum(m) - m, m)).astype(float)
        f0, f1 = (k / m[seg])[:, None], ((k + 1) / m[seg])[:, None]
        a = P[seg] + f0 * d[seg]
        b = np.where(f1 == 1.0, Q[seg], P[seg] + f1 * d[seg])
        a[f0[:, 0] == 0.0] = P[seg[f0[:, 0] == 0.0]]
        # pieces overlap a little so rounding at the cuts cannot open a gap
        pad = 1e-9 * self._h
        lo = np.minimum(a, b) - pad
        hi = np.maximum(a, b) + pad
        pairs = self._tree.query(shapely.box(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1]))
        n_edges = len(self.verts.edge_start)
        key = np.unique(seg[pairs[0]] * n_edges + pairs[1])
        return key // n_edges, key % n_edges

    def _exact_blocked(self, P: np.ndarray, Q: np.ndarray, si: np.ndarray,
                       ei: np.ndarray) -> np.ndarray:
        v = self.verts
        blocked = np.zeros(len(P), dtype=bool)
        for lo in range(0, len(si), _CHUNK_PAIRS):
            s, e = si[lo:lo + _CHUNK_PAIRS], ei[lo:lo + _CHUNK_PAIRS]
            p, q, c = P[s], Q[s], v.edge_start[e]
            o1 = orient_points(p, q, c)
            o2 = orient_points(p, q, v.edge_end[e])
            # A proper crossing needs the edge to straddle the segment's line.
            st = np.nonzero(o1 * o2 < 0)[0]
            ce, de = c[st], v.edge_end[e[st]]
            o34 = orient_points(ce, de, p[st]) * orient_points(ce, de, q[st])
            blocked[s[st[o34 < 0]]] = True
            # Boundary vertex c strictly inside the segment.
            cp, cq = c - p, c - q
            inner = ((o1 == 0) & ~np.all(c == p, axis=1) & ~np.all(c == q, axis=1)
                     & (np.einsum("ij,ij->i", cp, q - p) > 0)
                     & (np.einsum("ij,ij->i", cq, p - q) > 0))
            if not np.any(inner):
                continue
            stride = int(len(v.occ_count))
            key = np.unique(s[inner].astype(np.int64) * stride + v.edge_start_id[e[inner]])
            seg, point = key // stride, key % stride
            # Expand each (segment, point) to the point's sectors.
            cnt = v.occ_count[point]
            grp = np.repeat(np.arange(len(key)), cnt)
            off = np.arange(len(grp)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
            occ = v.occ_order[v.occ_first[point][grp] + off]
            sg = seg[grp]
            passes = (in_closed_wedge(v.pos[occ], v.prev[occ], v.nxt[occ], P[sg])
                      & in_closed_wedge(v.pos[occ], v.prev[occ], v.nxt[occ], Q[sg]))
            any_pass = np.zeros(len(key), dtype=bool)
            np.logical_or.at(any_pass, grp, passes)
            blocked[seg[~any_pass]] = True
        return blocked


def _tangent_ok(apex: np.ndarray, prev: np.ndarray, nxt: np.ndarray,
                other: np.ndarray) -> np.ndarray:
    """Exact: at a reflex vertex, the line to ``other`` is tangent and leaves into free space."""
    f1 = orient_points(apex, nxt, other)
    f2 = orient_points(apex, prev, other)
    return f1 * f2 >= 0


@dataclass(frozen=True)
class PointWedges:
    """Free wedges of a query point: none if it is interior, else one per boundary contact.

    Attributes
    ----------
    point : numpy.ndarray
        ``(2,)`` [m].
    prev, nxt : numpy.ndarray
        ``(w, 2)`` wedge rays (free region left of ``prev -> point -> nxt``).
    component : int
        Free-space component of the point.
    """

    point: np.ndarray
    prev: np.ndarray
    nxt: np.ndarray
    component: int

    def admits(self, targets: np.ndarray) -> np.ndarray:
        """Whether the directions towards ``targets`` ``(m, 2)`` leave into free space."""
        targets = np.asarray(targets, dtype=float).reshape(-1, 2)
        if len(self.prev) == 0:
            return np.ones(len(targets), dtype=bool)
        out = np.zeros(len(targets), dtype=bool)
        for a, b in zip(self.prev, self.nxt, strict=True):
            out |= in_closed_wedge(self.point[None], a[None], b[None], targets)
        return out


class VisibilityGraph:
    """The reduced visibility graph of a free space, built once and queried many times.

    Parameters
    ----------
    free : FreeSpace
        The free space (grown obstacles, walls).
    raster_cells : int, optional
        Resolution of the conservative rejection raster (see :class:`SegmentTester`).
    method : {"auto", "grid", "pairs"}
        The build (see the module docstring): ``"grid"`` needs a C compiler, ``"auto"``
        takes it when one is available and ``"pairs"`` otherwise. All give the same
        edges.

    Attributes
    ----------
    nodes : numpy.ndarray
        ``(n, 2)`` reflex vertex occurrences [m].
    edge_i, edge_j : numpy.ndarray
        ``(m,)`` node indices of each undirected edge (``i < j``).
    edge_length_m : numpy.ndarray
        ``(m,)`` Euclidean lengths [m].
    build_s : float
        Wall-clock build time [s].
    method : str
        The build used (``"grid"`` or ``"pairs"``).

    Raises
    ------
    ConfigError
        On an unknown ``method``, or ``"grid"`` without a usable C compiler.
    """

    def __init__(self, free: FreeSpace, raster_cells: int | None = None,
                 method: str = "auto") -> None:
        t0 = time.perf_counter()
        if method not in METHODS:
            raise ConfigError(f"visibility method: expected one of {', '.join(METHODS)}, "
                              f"got {method!r}")
        lib = load_kernel() if method != "pairs" else None
        if method == "grid" and lib is None:
            raise ConfigError("visibility method 'grid': needs a C compiler ($CC, cc or gcc) "
                              "and none built the kernel (see the log); use 'pairs'")
        self.method = "grid" if lib is not None else "pairs"
        self.free = free
        self.boundary = boundary_vertices(free)
        self._boundary_geom = free.region.boundary
        shapely.prepare(self._boundary_geom)
        self._lib = lib
        walker = None
        if lib is not None and len(self.boundary.edge_start):
            walker = GridWalker(lib, build_edge_grid(lib, self.boundary.edge_start,
                                                     self.boundary.edge_end))
        self.tester = SegmentTester(free, self.boundary, raster_cells, walker)
        b = self.boundary
        sel = np.nonzero(b.reflex)[0]
        self.nodes = b.pos[sel]
        self.node_prev = b.prev[sel]
        self.node_next = b.nxt[sel]
        self.node_component = b.component[sel]
        self.edge_i, self.edge_j = self._bitangent_edges()
        d = self.nodes[self.edge_j] - self.nodes[self.edge_i]
        self.edge_length_m = np.hypot(d[:, 0], d[:, 1])
        self.build_s = time.perf_counter() - t0
        logger.info("visibility graph (%s): %d nodes, %d edges, %.3f s", self.method,
                    len(self.nodes), len(self.edge_i), self.build_s)

    @property
    def n_nodes(self) -> int:
        """Number of graph vertices (reflex vertex occurrences)."""
        return len(self.nodes)

    @property
    def n_edges(self) -> int:
        """Number of undirected edges."""
        return len(self.edge_i)

    def _candidate_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """All pairs i < j satisfying the tangent/wedge conditions at both ends."""
        X, A, B, C = self.nodes, self.node_prev, self.node_next, self.node_component
        n = len(X)
        if n < 2:
            return np.zeros(0, int), np.zeros(0, int)
        span = float(np.max(np.ptp(X, axis=0))) or 1.0
        tol = 1e-9 * span * span  # only loosens the float pre-filter
        if self._lib is not None:
            ci, cj, unsure = tangent_pairs(self._lib, X, A, B, C, tol)
            k = np.nonzero(unsure)[0]
            if len(k) == 0:
                return ci, cj
            keep = np.ones(len(ci), dtype=bool)
            keep[k] = (_tangent_ok(X[ci[k]], A[ci[k]], B[ci[k]], X[cj[k]])
                       & _tangent_ok(X[cj[k]], A[cj[k]], B[cj[k]], X[ci[k]]))
            return ci[keep], cj[keep]
        ci, cj = self._prefilter_numpy(tol)
        distinct = np.any(X[ci] != X[cj], axis=1)
        ci, cj = ci[distinct], cj[distinct]
        exact = (_tangent_ok(X[ci], A[ci], B[ci], X[cj])
                 & _tangent_ok(X[cj], A[cj], B[cj], X[ci]))
        return ci[exact], cj[exact]

    def _prefilter_numpy(self, tol: float) -> tuple[np.ndarray, np.ndarray]:
        """Pairs i < j of one component passing the loosened float tangent test (NumPy)."""
        X, A, B, C = self.nodes, self.node_prev, self.node_next, self.node_component
        n = len(X)
        ea, eb = A - X, B - X
        out_i, out_j = [], []
        # row blocks small enough that only the upper triangle j > i is mostly computed
        rows = max(1, min(_CHUNK_PAIRS // n, max(32, n // 16)))
        for lo in range(0, n - 1, rows):
            hi = min(n - 1, lo + rows)
            i = np.arange(lo, hi)[:, None]
            c0 = lo + 1  # only columns j > i are needed
            dx = X[None, c0:, 0] - X[i, 0]  # v - u
            dy = X[None, c0:, 1] - X[i, 1]
            # at the row vertex u: f1 = orient(u, nxt_u, v), f2 = orient(u, prev_u, v)
            f1 = eb[i, 0] * dy - eb[i, 1] * dx
            f2 = ea[i, 0] * dy - ea[i, 1] * dx
            # at the column vertex v: g1 = orient(v, nxt_v, u), g2 = orient(v, prev_v, u)
            g1 = eb[None, c0:, 1] * dx - eb[None, c0:, 0] * dy
            g2 = ea[None, c0:, 1] * dx - ea[None, c0:, 0] * dy
            ok_u = ((f1 > -tol) & (f2 > -tol)) | ((f1 < tol) & (f2 < tol))
            ok_v = ((g1 > -tol) & (g2 > -tol)) | ((g1 < tol) & (g2 < tol))
            mask = ok_u & ok_v & (np.arange(c0, n)[None, :] > i) & (C[None, c0:] == C[i])
            ii, jj = np.nonzero(mask)
            out_i.append(ii + lo)
            out_j.append(jj + c0)
        return np.concatenate(out_i), np.concatenate(out_j)

    def _bitangent_edges(self) -> tuple[np.ndarray, np.ndarray]:
        ci, cj = self._candidate_pairs()
        if len(ci) == 0:
            return ci, cj
        ok = self.tester.clear(self.nodes[ci], self.nodes[cj])
        return ci[ok], cj[ok]

    # ----------------------------------------------------------------- queries
    def point_wedges(self, point: tuple[float, float], name: str) -> PointWedges:
        """Locate a query point: its component and, if on the boundary, its free wedges.

        Raises
        ------
        GeometryError
            If the point is not in the closed free space (names the obstacle).
        """
        comp = self.free.check_point(point, name)
        p = np.asarray(point, dtype=float)
        if not self._boundary_geom.intersects(shapely.points(p)):  # GEOS: exact predicate
            return PointWedges(p, np.zeros((0, 2)), np.zeros((0, 2)), comp)
        b = self.boundary
        at_vertex = np.nonzero(np.all(b.pos == p, axis=1))[0]
        if len(at_vertex):
            return PointWedges(p, b.prev[at_vertex], b.nxt[at_vertex], comp)
        o = orient(b.pos[:, 0], b.pos[:, 1], b.nxt[:, 0], b.nxt[:, 1], p[0], p[1])
        lo = np.minimum(b.pos, b.nxt)
        hi = np.maximum(b.pos, b.nxt)
        on = (o == 0) & np.all((lo <= p) & (p <= hi), axis=1)
        idx = np.nonzero(on)[0]
        if len(idx):  # on the interior of boundary edges: the half-plane left of each
            return PointWedges(p, b.pos[idx], b.nxt[idx], comp)
        return PointWedges(p, np.zeros((0, 2)), np.zeros((0, 2)), comp)

    def tangent_candidates(self, wedges: PointWedges) -> np.ndarray:
        """Nodes a query point may see along a tangent line (before the segment tests)."""
        X = self.nodes
        cand = np.nonzero((self.node_component == wedges.component)
                          & np.any(X != wedges.point, axis=1))[0]
        if len(cand) == 0:
            return cand
        pt = np.broadcast_to(wedges.point, (len(cand), 2))
        cand = cand[_tangent_ok(X[cand], self.node_prev[cand], self.node_next[cand], pt)]
        return cand[wedges.admits(X[cand])]
