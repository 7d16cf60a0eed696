import numpy as np
import pytest

from wmr_opt.errors import ConfigError
from wmr_opt.model.params import PlantBatch, RobotParams, UncertaintyBox, b1_of, b2_of


def test_paper_defaults_and_gains():
    rp = RobotParams()
    assert (rp.mass_kg, rp.yaw_inertia_kgm2, rp.wheel_radius_m, rp.half_track_m,
            rp.wheel_inertia_kgm2) == (20.6, 2.0, 0.110, 0.200, 0.0)
    # docs/equations.md §1c: 1/b1 = 2.266, 1/b2 = 1.100, b1 = 0.441, b2 = 0.909
    assert rp.beta1 == pytest.approx(2.266, abs=1e-3)
    assert rp.beta2 == pytest.approx(1.100, abs=1e-3)
    assert rp.b1 == pytest.approx(0.441, abs=1e-3)
    assert rp.b2 == pytest.approx(0.909, abs=1e-3)


def test_b2_explicit_form_equals_seed_form_with_c():
    m, inertia, r, b, iw = 20.6, 2.0, 0.11, 0.2, 0.006
    c = r / (2 * b)
    seed_form = b / (r * (inertia + iw / (2 * c**2)))
    assert b2_of(m, inertia, r, b, iw) == pytest.approx(seed_form, rel=1e-12)
    assert b1_of(m, inertia, r, b, iw) == pytest.approx(1 / (r * (m + 2 * iw / r**2)))


@pytest.mark.parametrize("kwargs, key", [
    ({"mass_kg": -1.0}, "mass_kg"), ({"wheel_radius_m": 0.0}, "wheel_radius_m"),
    ({"half_track_m": float("nan")}, "half_track_m"), ({"yaw_inertia_kgm2": "2"},
                                                        "yaw_inertia_kgm2"),
    ({"wheel_inertia_kgm2": -0.1}, "wheel_inertia_kgm2"),
])
def test_bad_parameters_name_the_key(kwargs, key):
    with pytest.raises(ConfigError, match=key):
        RobotParams(**kwargs)


def test_vertices_are_all_corners():
    rp = RobotParams()
    box = UncertaintyBox()
    v = box.vertices(rp)
    assert len(v) == 64
    lo = rp.as_vector() * (1 - box.relative_half_widths)
    hi = rp.as_vector() * (1 + box.relative_half_widths)
    for j in range(4):
        assert set(np.round(v.params[:, j], 12)) == {round(lo[j], 12), round(hi[j], 12)}
    assert set(v.disturbance_Nm.ravel()) == {-0.5, 0.5}
    assert len({tuple(row) for row in np.hstack([v.params, v.disturbance_Nm])}) == 64
    # zero widths drop their axes
    assert len(UncertaintyBox(0.2, 0.0, 0.0, 0.0, (0.5, 0.0)).vertices(rp)) == 4


def test_sample_inside_box_and_reproducible():
    rp, box = RobotParams(), UncertaintyBox()
    a = box.sample(500, np.random.default_rng(3), rp)
    b = box.sample(500, np.random.default_rng(3), rp)
    assert np.array_equal(a.params, b.params)
    lo = rp.as_vector() * (1 - box.relative_half_widths)
    hi = rp.as_vector() * (1 + box.relative_half_widths)
    assert np.all(a.params >= lo - 1e-15) and np.all(a.params <= hi + 1e-15)
    assert np.all(np.abs(a.disturbance_Nm) <= 0.5)


def test_beta_max_bounds_every_interior_point():
    rp, box = RobotParams(), UncertaintyBox()
    beta_hat, beta_max = box.controller_bounds(rp)
    assert np.allclose(beta_hat, [rp.beta1, rp.beta2])
    s = box.sample(20000, np.random.default_rng(0), rp).params.T
    beta = np.stack([1 / b1_of(*s), 1 / b2_of(*s)])
    assert np.all(np.abs(beta - beta_hat[:, None]) <= beta_max[:, None] + 1e-12)
    # and the bound is attained (tight), at a corner
    assert np.max(np.abs(beta[0] - beta_hat[0])) > 0.9 * beta_max[0]


def test_plant_batch_concat():
    rp = RobotParams()
    one = PlantBatch.single(rp, (0.3, -0.3))
    two = one.concat(one)
    assert len(two) == 2 and two.disturbance_Nm.tolist() == [[0.3, -0.3], [0.3, -0.3]]


def test_bad_box():
    with pytest.raises(ConfigError, match="uncertainty.mass"):
        UncertaintyBox(mass=1.5)
    with pytest.raises(ConfigError, match="d_max_Nm"):
        UncertaintyBox(d_max_Nm=(0.5, -1.0))
