from fractions import Fraction

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from wmr_opt.planning.predicates import in_closed_wedge, orient, orient_points


def exact_sign(a, b, c):
    ax, ay, bx, by, cx, cy = (Fraction(v) for v in (*a, *b, *c))
    det = (ax - cx) * (by - cy) - (ay - cy) * (bx - cx)
    return (det > 0) - (det < 0)


coord = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@settings(max_examples=200, deadline=None)
@given(st.tuples(coord, coord), st.tuples(coord, coord), st.floats(0, 1))
def test_orient_is_exact_on_nearly_collinear_points(a, b, t):
    # c on the float-rounded line a-b: the float determinant is unreliable here.
    c = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
    got = orient(a[0], a[1], b[0], b[1], c[0], c[1])
    assert int(got) == exact_sign(a, b, c)


def test_orient_classic_hard_case():
    # Points near (0.5, 0.5) on the diagonal perturbed by single ulps.
    base = 0.5
    xs = base + np.arange(-8, 8) * np.spacing(base)
    a, b = (12.0, 12.0), (24.0, 24.0)
    for x in xs:
        for y in xs:
            assert int(orient(a[0], a[1], b[0], b[1], x, y)) == exact_sign(a, b, (x, y))


def test_orient_points_signs():
    a, b = np.array([0.0, 0.0]), np.array([1.0, 0.0])
    assert orient_points(a, b, np.array([0.5, 1.0])) == 1
    assert orient_points(a, b, np.array([0.5, -1.0])) == -1
    assert orient_points(a, b, np.array([2.0, 0.0])) == 0


def test_wedge_convex_reflex_and_flat():
    apex = np.array([0.0, 0.0])
    # free region left of prev -> apex -> nxt; a left turn gives a convex (90 deg) wedge
    prev, nxt = np.array([0.0, -1.0]), np.array([-1.0, 0.0])
    # ring goes up from (0,-1) to (0,0) then left to (-1,0): free wedge from dir (-1,0)
    # counter-clockwise to (0,-1): the third quadrant
    assert in_closed_wedge(apex, prev, nxt, np.array([-1.0, -1.0]))
    assert not in_closed_wedge(apex, prev, nxt, np.array([1.0, 1.0]))
    assert in_closed_wedge(apex, prev, nxt, np.array([-2.0, 0.0]))  # on a ray
    # reversed ring: a right turn, reflex (270 deg) wedge, the complement
    assert in_closed_wedge(apex, nxt, prev, np.array([1.0, 1.0]))
    assert not in_closed_wedge(apex, nxt, prev, np.array([-1.0, -1.0]))
    # flat: free half-plane left of the straight boundary
    assert in_closed_wedge(apex, np.array([-1.0, 0.0]), np.array([1.0, 0.0]),
                           np.array([0.0, 1.0]))
    assert not in_closed_wedge(apex, np.array([-1.0, 0.0]), np.array([1.0, 0.0]),
                               np.array([0.0, -1.0]))
