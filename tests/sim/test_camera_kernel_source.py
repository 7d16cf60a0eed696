"""The camera kernel's C: generated from its one definition of options, kinds and rows."""

from __future__ import annotations

import re

import pytest

from wmr_opt.control.estimator import ESTIMATOR_KINDS, EstimatorConfig, EstimatorKind
from wmr_opt.control.smc import CONTROLLER_PARAM_NAMES
from wmr_opt.sim import camera_kernel as ck


@pytest.fixture(scope="module")
def source() -> str:
    return ck.c_source("nominal", True, False, True)


def test_every_option_is_unpacked_by_name_in_its_place(source):
    reads = re.findall(r"const (\w+) (\w+) = (?:\(\w+\))?opt\[(\d+)\];", source)
    assert [(name, int(index)) for _, name, index in reads] == [
        (option.name, j) for j, option in enumerate(ck.CAMERA_OPTIONS)]
    assert [ctype for ctype, _, _ in reads] == [o.ctype for o in ck.CAMERA_OPTIONS]
    # nothing else reads the option array
    assert len(re.findall(r"\bopt\[", source)) == len(ck.OPTION_NAMES)
    assert ck.OPTION_NAMES == tuple(o.name for o in ck.CAMERA_OPTIONS)


def test_the_estimator_kinds_are_an_enum_in_the_c_and_compared_by_equality(source):
    enum = dict((name, int(value)) for name, value in
                re.findall(r"WMR_ESTIMATOR_(\w+) = (\d+),", source))
    assert enum == {kind.name: kind.value for kind in EstimatorKind}
    assert ESTIMATOR_KINDS == ("ideal", "differentiate", "ekf")
    assert [EstimatorConfig(kind=k).code for k in ESTIMATOR_KINDS] == list(EstimatorKind)
    assert "kind == WMR_ESTIMATOR_EKF" in source
    assert not re.search(r"kind [<>]", source)


def test_the_nominal_model_is_read_from_the_rows_of_beta_hat(source):
    """The estimators' nominal steps (prefixes ``nn_``, ``pm_``, ``pn_``, ``nr_``) read the
    controller parameters only at the rows of ``beta_hat1`` and ``beta_hat2``."""
    rows = [CONTROLLER_PARAM_NAMES.index(n) for n in ("beta_hat1", "beta_hat2")]
    for prefix in ("nn_a", "pm_m", "pn_m", "nr_a"):
        read = [int(j) for j in re.findall(rf"\b{prefix}\d+ = cp\[(\d+) \* n \+ i\];",
                                           source)]
        assert read == rows, prefix


def test_an_unknown_option_name_is_refused():
    with pytest.raises(KeyError, match="camera kernel option 'ekf_pos_var'"):
        ck._o("ekf_pos_var")
