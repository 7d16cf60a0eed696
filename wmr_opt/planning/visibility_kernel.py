"""Compiled kernels of the visibility build: tangent pre-filter and grid-walk segment tests.

Two C functions, compiled once with the system's C compiler and cached (as the
simulator's kernel is, in ``$WMR_OPT_CACHE`` or ``~/.cache/wmr_opt``):

* ``vis_candidates`` decides the tangent conditions of all node pairs: today's
  loosened float test rejects the pairs that certainly fail, then the survivors' signs
  are certified with the same error bound (the test's products are cyclic forms of the
  orientations, with the rounded differences the bound covers); the few pairs with an
  uncertain sign are flagged for the exact test.
* ``vis_clear`` tests segments against the boundary edges stored in a uniform grid. A
  segment is walked cell by cell from its start, so a blocked segment stops at its
  first crossing. Each orientation is the float determinant of
  :func:`~wmr_opt.planning.predicates.orient`, trusted only beyond Shewchuk's error
  bound; a segment whose verdict depends on an uncertain sign, or that passes exactly
  through a boundary vertex (where the wedges decide), is *deferred*: the caller
  decides it with the exact NumPy path. So every verdict is exact.

Every edge is registered in all cells within a small margin of it (1e-6 cell), far
more than the rounding of the cell coordinates (~1e-12 cell), so a walked segment
meets every edge that touches it.

When no compiler exists (or the build fails) :func:`load_kernel` returns None and the
caller keeps the NumPy path.
"""

from __future__ import annotations

import ctypes
import logging
from dataclasses import dataclass
from functools import cache

import numpy as np

from wmr_opt import cbuild

logger = logging.getLogger(__name__)

#: No fast-math and no contraction into fused multiply-adds: the error bound of the
#: orientation filter assumes each operation rounded on its own.
CFLAGS = ("-O2", "-fPIC", "-std=c99", "-ffp-contract=off", "-fno-fast-math")

#: Margin of the edge registration, in cells.
_MARGIN_CELLS = 1e-6

_SOURCE = r"""
#include <stdint.h>
#include <math.h>

#define EPS 1.1102230246251565e-16
#define TINY 1e-280
static const double ERRB = (3.0 + 16.0 * EPS) * EPS;

/* sign of orient(a, b, c) as predicates.orient computes it; 2 when not certain */
static int orient_f(double ax, double ay, double bx, double by, double cx, double cy) {
    double l1 = ax - cx, l2 = by - cy, r1 = ay - cy, r2 = bx - cx;
    double dl = l1 * l2, dr = r1 * r2;
    double det = dl - dr;
    if ((l1 == 0.0 || l2 == 0.0) && (r1 == 0.0 || r2 == 0.0)) return 0;
    double bound = ERRB * (fabs(dl) + fabs(dr));
    if (fabs(det) > bound && bound >= TINY) return det > 0.0 ? 1 : -1;
    return 2;
}

/* sign of l1 * l2 - r1 * r2 with the differences already rounded, as orient_f */
static int sign_f(double l1, double l2, double r1, double r2) {
    double dl = l1 * l2, dr = r1 * r2;
    double det = dl - dr;
    if ((l1 == 0.0 || l2 == 0.0) && (r1 == 0.0 || r2 == 0.0)) return 0;
    double bound = ERRB * (fabs(dl) + fabs(dr));
    if (fabs(det) > bound && bound >= TINY) return det > 0.0 ? 1 : -1;
    return 2;
}

/* tangent test at one end from two certified signs: 1 yes, 0 no, 2 uncertain */
static int tangent_f(int s1, int s2) {
    if (s1 == 2 || s2 == 2) return 2;
    return s1 * s2 >= 0;
}

/* Pairs i < j of one component, at distinct points, tangent at both ends. The signs
   are cyclic forms of orient(u, nxt_u, v) and orient(u, prev_u, v): with EB = nxt - X,
   EA = prev - X and d = X[j] - X[i], orient(nxt_i, X[j], X[i]) = EB_i x d. flag 1:
   some sign uncertain (decide exactly elsewhere). Returns the count (may exceed cap:
   then only cap pairs are written). */
int64_t vis_candidates(int64_t n, const double *X, const double *EA, const double *EB,
                       const int64_t *comp, double tol, int64_t cap, int64_t *oi,
                       int64_t *oj, int8_t *flag) {
    int64_t k = 0;
    for (int64_t i = 0; i + 1 < n; i++) {
        double xi = X[2 * i], yi = X[2 * i + 1];
        double ebx = EB[2 * i], eby = EB[2 * i + 1], eax = EA[2 * i], eay = EA[2 * i + 1];
        int64_t ci = comp[i];
        for (int64_t j = i + 1; j < n; j++) {
            if (comp[j] != ci) continue;
            double dx = X[2 * j] - xi, dy = X[2 * j + 1] - yi;
            /* today's loosened float test first (tol far above the rounding): it
               rejects only pairs whose signs certainly differ at an end */
            double f1 = ebx * dy - eby * dx, f2 = eax * dy - eay * dx;
            if (!((f1 > -tol && f2 > -tol) || (f1 < tol && f2 < tol))) continue;
            double g1 = EB[2 * j + 1] * dx - EB[2 * j] * dy;
            double g2 = EA[2 * j + 1] * dx - EA[2 * j] * dy;
            if (!((g1 > -tol && g2 > -tol) || (g1 < tol && g2 < tol))) continue;
            if (dx == 0.0 && dy == 0.0) continue;
            int tu = tangent_f(sign_f(ebx, dy, eby, dx), sign_f(eax, dy, eay, dx));
            if (tu == 0) continue;
            /* at j: orient(nxt_j, X[i], X[j]) = EB_j x (-d) */
            int tv = tangent_f(sign_f(EB[2 * j], -dy, EB[2 * j + 1], -dx),
                               sign_f(EA[2 * j], -dy, EA[2 * j + 1], -dx));
            if (tv == 0) continue;
            if (k < cap) { oi[k] = i; oj[k] = j; flag[k] = (int8_t)(tu == 2 || tv == 2); }
            k++;
        }
    }
    return k;
}

typedef struct {
    double pu, pv, du, dv;      /* start and direction in cell units */
    int64_t kx, ky, ex, ey;     /* next grid line to cross, last one, per axis */
    int sx, sy;
    double t;                   /* start of the current piece */
} walker;

static void walk_init(walker *w, double pu, double pv, double qu, double qv) {
    w->pu = pu; w->pv = pv; w->du = qu - pu; w->dv = qv - pv; w->t = 0.0;
    if (qu > pu) { w->sx = 1; w->kx = (int64_t)floor(pu) + 1; w->ex = (int64_t)ceil(qu) - 1; }
    else if (qu < pu) { w->sx = -1; w->kx = (int64_t)ceil(pu) - 1; w->ex = (int64_t)floor(qu) + 1; }
    else { w->sx = 0; w->kx = 1; w->ex = 0; }
    if (qv > pv) { w->sy = 1; w->ky = (int64_t)floor(pv) + 1; w->ey = (int64_t)ceil(qv) - 1; }
    else if (qv < pv) { w->sy = -1; w->ky = (int64_t)ceil(pv) - 1; w->ey = (int64_t)floor(qv) + 1; }
    else { w->sy = 0; w->ky = 1; w->ey = 0; }
}

/* Next piece [t0, t1] of the segment between grid-line crossings; its cell rectangle
   (the bounding box of the piece grown by margin, clamped). Returns 0 when done. */
static int walk_next(walker *w, double margin, int64_t nx, int64_t ny,
                     int64_t *i0, int64_t *i1, int64_t *j0, int64_t *j1) {
    if (w->t > 1.0) return 0;
    double tx = 2.0, ty = 2.0;
    if (w->sx && (w->sx > 0 ? w->kx <= w->ex : w->kx >= w->ex))
        tx = ((double)w->kx - w->pu) / w->du;
    if (w->sy && (w->sy > 0 ? w->ky <= w->ey : w->ky >= w->ey))
        ty = ((double)w->ky - w->pv) / w->dv;
    double t1;
    if (tx <= ty && tx <= 1.0) { t1 = tx; w->kx += w->sx; }
    else if (ty < tx && ty <= 1.0) { t1 = ty; w->ky += w->sy; }
    else t1 = 1.0;
    double t0 = w->t;
    double ua = w->pu + t0 * w->du, va = w->pv + t0 * w->dv;
    double ub = (t1 >= 1.0) ? w->pu + w->du : w->pu + t1 * w->du;
    double vb = (t1 >= 1.0) ? w->pv + w->dv : w->pv + t1 * w->dv;
    if (t1 < t0) t1 = t0;
    w->t = (t1 >= 1.0) ? 2.0 : t1;
    double ulo = fmin(ua, ub) - margin, uhi = fmax(ua, ub) + margin;
    double vlo = fmin(va, vb) - margin, vhi = fmax(va, vb) + margin;
    *i0 = (int64_t)floor(ulo); *i1 = (int64_t)floor(uhi);
    *j0 = (int64_t)floor(vlo); *j1 = (int64_t)floor(vhi);
    if (*i0 < 0) *i0 = 0;
    if (*j0 < 0) *j0 = 0;
    if (*i1 > nx - 1) *i1 = nx - 1;
    if (*j1 > ny - 1) *j1 = ny - 1;
    return 1;
}

/* Register every edge in the cells within margin of it: counts (fill == 0) or
   indices (fill == 1, into cell_start offsets advanced in cursor). stamp: ncells. */
void vis_register(int64_t ne, const double *ES, const double *EE, double x0, double y0,
                  double ih, int64_t nx, int64_t ny, double margin, int fill,
                  int64_t *stamp, int64_t *count, int64_t *cursor, int64_t *cell_edges) {
    for (int64_t e = 0; e < ne; e++) {
        walker w;
        walk_init(&w, (ES[2 * e] - x0) * ih, (ES[2 * e + 1] - y0) * ih,
                  (EE[2 * e] - x0) * ih, (EE[2 * e + 1] - y0) * ih);
        int64_t i0, i1, j0, j1;
        while (walk_next(&w, margin, nx, ny, &i0, &i1, &j0, &j1)) {
            for (int64_t i = i0; i <= i1; i++)
                for (int64_t j = j0; j <= j1; j++) {
                    int64_t c = i * ny + j;
                    if (stamp[c] == e) continue;
                    stamp[c] = e;
                    if (fill) cell_edges[cursor[c]++] = e;
                    else count[c]++;
                }
        }
    }
}

/* 0: clear, 1: blocked, 2: deferred (decide exactly elsewhere) */
static int clear_one(double px, double py, double qx, double qy, int64_t sid,
                     double x0, double y0, double ih, int64_t nx, int64_t ny,
                     const int64_t *cell_start, const int64_t *cell_edges,
                     const double *ES, const double *EE, int64_t *estamp) {
    int unsure = 0;
    double lox = fmin(px, qx), hix = fmax(px, qx), loy = fmin(py, qy), hiy = fmax(py, qy);
    walker w;
    walk_init(&w, (px - x0) * ih, (py - y0) * ih, (qx - x0) * ih, (qy - y0) * ih);
    int64_t i0, i1, j0, j1;
    while (walk_next(&w, 0.0, nx, ny, &i0, &i1, &j0, &j1)) {
        for (int64_t i = i0; i <= i1; i++)
            for (int64_t j = j0; j <= j1; j++) {
                int64_t c = i * ny + j;
                for (int64_t k = cell_start[c]; k < cell_start[c + 1]; k++) {
                    int64_t e = cell_edges[k];
                    if (estamp[e] == sid) continue;
                    estamp[e] = sid;
                    double cx = ES[2 * e], cy = ES[2 * e + 1];
                    double dx = EE[2 * e], dy = EE[2 * e + 1];
                    /* disjoint boxes: no crossing, and c is not inside the segment */
                    if (fmax(cx, dx) < lox || fmin(cx, dx) > hix
                        || fmax(cy, dy) < loy || fmin(cy, dy) > hiy) continue;
                    int o1 = orient_f(px, py, qx, qy, cx, cy);
                    int o2 = orient_f(px, py, qx, qy, dx, dy);
                    if (o1 == 2 || o2 == 2) { unsure = 1; continue; }
                    if (o1 * o2 < 0) {
                        int o3 = orient_f(cx, cy, dx, dy, px, py);
                        int o4 = orient_f(cx, cy, dx, dy, qx, qy);
                        if (o3 == 2 || o4 == 2) { unsure = 1; continue; }
                        if (o3 * o4 < 0) return 1;
                    }
                    /* the edge's start exactly on the line, not an end point: wedges */
                    if (o1 == 0 && !(cx == px && cy == py) && !(cx == qx && cy == qy)
                        && cx >= lox && cx <= hix && cy >= loy && cy <= hiy) unsure = 1;
                }
            }
    }
    return unsure ? 2 : 0;
}

void vis_clear(int64_t m, const double *P, const double *Q, double x0, double y0,
               double ih, int64_t nx, int64_t ny, const int64_t *cell_start,
               const int64_t *cell_edges, const double *ES, const double *EE,
               int64_t *estamp, int64_t sid0, int8_t *out) {
    for (int64_t s = 0; s < m; s++)
        out[s] = (int8_t)clear_one(P[2 * s], P[2 * s + 1], Q[2 * s], Q[2 * s + 1], sid0 + s,
                                   x0, y0, ih, nx, ny, cell_start, cell_edges, ES, EE, estamp);
}
"""

_I64 = ctypes.c_int64
_F64 = ctypes.c_double
_PTR = ctypes.c_void_p


@cache
def load_kernel() -> ctypes.CDLL | None:
    """Compile (or load from the cache) the visibility kernel.

    Returns
    -------
    ctypes.CDLL or None
        The library with ``vis_candidates``, ``vis_register`` and ``vis_clear`` bound;
        None when no C compiler exists or the build failed (logged).
    """
    target = cbuild.build_shared(_SOURCE, "wmr_visibility", CFLAGS, ("-shared",),
                                 "the visibility kernel")
    if target is None:
        logger.warning("the visibility graph uses its NumPy path")
        return None
    try:
        lib = ctypes.CDLL(str(target))
    except OSError as err:
        logger.warning("visibility kernel unavailable (%s); using the NumPy path", err)
        return None
    lib.vis_candidates.argtypes = [_I64, _PTR, _PTR, _PTR, _PTR, _F64, _I64, _PTR, _PTR,
                                   _PTR]
    lib.vis_candidates.restype = _I64
    lib.vis_register.argtypes = [_I64, _PTR, _PTR, _F64, _F64, _F64, _I64, _I64, _F64,
                                 ctypes.c_int, _PTR, _PTR, _PTR, _PTR]
    lib.vis_register.restype = None
    lib.vis_clear.argtypes = [_I64, _PTR, _PTR, _F64, _F64, _F64, _I64, _I64, _PTR, _PTR,
                              _PTR, _PTR, _PTR, _I64, _PTR]
    lib.vis_clear.restype = None
    return lib


def _ptr(a: np.ndarray) -> int:
    return a.ctypes.data


def tangent_pairs(lib: ctypes.CDLL, X: np.ndarray, A: np.ndarray, B: np.ndarray,
                  component: np.ndarray, tol: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs ``i < j`` of one component, at distinct points, tangent at both ends.

    Parameters
    ----------
    lib : ctypes.CDLL
        The kernel (:func:`load_kernel`).
    X, A, B : numpy.ndarray
        ``(n, 2)`` nodes and their previous / next boundary neighbours [m].
    component : numpy.ndarray
        ``(n,)`` free-space component of each node.
    tol : float
        Slack [m^2] of the loosened first test (far above the rounding of ``1e-16``
        times the squared extent of the nodes), which only rejects certain failures.

    Returns
    -------
    i, j : numpy.ndarray
        ``(k,)`` int64 node indices, in row-major order.
    uncertain : numpy.ndarray of bool
        ``(k,)``: a sign was beyond the float filter; the pair is tangent at both ends
        unless the exact test says otherwise. The other pairs are certainly tangent.
    """
    X = np.ascontiguousarray(X, dtype=float)
    ea = np.ascontiguousarray(A - X)  # one rounded subtraction, as the kernel assumes
    eb = np.ascontiguousarray(B - X)
    comp = np.ascontiguousarray(component, dtype=np.int64)
    n = len(X)
    cap = max(1024, 16 * n)
    while True:
        oi, oj = np.empty(cap, np.int64), np.empty(cap, np.int64)
        flag = np.empty(cap, np.int8)
        k = lib.vis_candidates(n, _ptr(X), _ptr(ea), _ptr(eb), _ptr(comp), tol, cap,
                               _ptr(oi), _ptr(oj), _ptr(flag))
        if k <= cap:
            return oi[:k], oj[:k], flag[:k].astype(bool)
        cap = int(k)


@dataclass(frozen=True)
class EdgeGrid:
    """Boundary edges stored in a uniform grid of square cells (CSR per cell).

    Attributes
    ----------
    origin : numpy.ndarray
        ``(2,)`` lower-left corner [m].
    inv_cell : float
        Cells per metre [1/m].
    nx, ny : int
        Cells along x and y.
    cell_start : numpy.ndarray
        ``(nx * ny + 1,)`` offsets into ``cell_edges``; cell ``(i, j)`` is ``i * ny + j``.
    cell_edges : numpy.ndarray
        Edge indices of each cell.
    edge_start, edge_end : numpy.ndarray
        ``(m, 2)`` the edges [m] (contiguous copies).
    """

    origin: np.ndarray
    inv_cell: float
    nx: int
    ny: int
    cell_start: np.ndarray
    cell_edges: np.ndarray
    edge_start: np.ndarray
    edge_end: np.ndarray


def build_edge_grid(lib: ctypes.CDLL, edge_start: np.ndarray, edge_end: np.ndarray,
                    cells_per_edge: float = 4.0, max_cells: int = 4_000_000) -> EdgeGrid:
    """Register boundary edges in a uniform grid over their bounding box.

    Parameters
    ----------
    lib : ctypes.CDLL
        The kernel (:func:`load_kernel`).
    edge_start, edge_end : numpy.ndarray
        ``(m, 2)`` edges [m], ``m >= 1``.
    cells_per_edge : float
        Grid cells per edge (sets the cell size).
    max_cells : int
        Upper bound on the number of cells.
    """
    es = np.ascontiguousarray(edge_start, dtype=float)
    ee = np.ascontiguousarray(edge_end, dtype=float)
    pts = np.concatenate([es, ee])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    w, h = max(hi[0] - lo[0], 1e-12), max(hi[1] - lo[1], 1e-12)
    cells = min(max_cells, max(1.0, cells_per_edge * len(es)))
    size = max(np.sqrt(w * h / cells), max(w, h) / np.sqrt(max_cells))
    nx = max(1, int(np.ceil(w / size)))
    ny = max(1, int(np.ceil(h / size)))
    inv = 1.0 / size
    ncell = nx * ny
    stamp = np.full(ncell, -1, np.int64)
    count = np.zeros(ncell, np.int64)
    lib.vis_register(len(es), _ptr(es), _ptr(ee), lo[0], lo[1], inv, nx, ny, _MARGIN_CELLS,
                     0, _ptr(stamp), _ptr(count), _ptr(count), _ptr(count))
    cell_start = np.zeros(ncell + 1, np.int64)
    np.cumsum(count, out=cell_start[1:])
    cursor = cell_start[:-1].copy()
    cell_edges = np.empty(int(cell_start[-1]), np.int64)
    stamp[:] = -1
    lib.vis_register(len(es), _ptr(es), _ptr(ee), lo[0], lo[1], inv, nx, ny, _MARGIN_CELLS,
                     1, _ptr(stamp), _ptr(count), _ptr(cursor), _ptr(cell_edges))
    return EdgeGrid(lo.astype(float), float(inv), nx, ny, cell_start, cell_edges, es, ee)


class GridWalker:
    """Segment tests on an :class:`EdgeGrid`: clear, blocked or deferred (uncertain).

    Parameters
    ----------
    lib : ctypes.CDLL
        The kernel (:func:`load_kernel`).
    grid : EdgeGrid
        The boundary edges.
    """

    def __init__(self, lib: ctypes.CDLL, grid: EdgeGrid) -> None:
        self._lib = lib
        self.grid = grid
        self._stamp = np.full(len(grid.edge_start), -1, np.int64)
        self._next_id = 0

    def classify(self, P: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """Verdict of each segment ``P[i] -> Q[i]``.

        Parameters
        ----------
        P, Q : numpy.ndarray
            ``(m, 2)`` end points [m].

        Returns
        -------
        numpy.ndarray of int8
            ``(m,)``: 0 no boundary edge crosses it properly and it passes through no
            boundary vertex; 1 an edge crosses it properly; 2 undecided by the float
            filter, or through a vertex (decide exactly elsewhere).
        """
        P = np.ascontiguousarray(P, dtype=float).reshape(-1, 2)
        Q = np.ascontiguousarray(Q, dtype=float).reshape(-1, 2)
        out = np.empty(len(P), np.int8)
        g = self.grid
        self._lib.vis_clear(len(P), _ptr(P), _ptr(Q), g.origin[0], g.origin[1], g.inv_cell,
                            g.nx, g.ny, _ptr(g.cell_start), _ptr(g.cell_edges),
                            _ptr(g.edge_start), _ptr(g.edge_end), _ptr(self._stamp),
                            self._next_id, _ptr(out))
        self._next_id += len(P)
        return out
