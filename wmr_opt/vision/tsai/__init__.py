"""Tsai's mono-view coplanar calibration (paper section 4.2) with a CasADi Stage 2.

* :mod:`~wmr_opt.vision.tsai.stage1` (linear): the radial alignment constraint gives R,
  Tx, Ty (paper eq. 25);
* :mod:`~wmr_opt.vision.tsai.stage2`: a linear estimate of f and Tz with kappa1 = 0
  (eq. 26), then the nonlinear refinement of f, Tz, kappa1 as a CasADi/IPOPT NLP (the paper
  used steepest descent), or, with ``stage2_solver="willson"``, by MINPACK ``lmdif`` with
  Willson's residuals and tolerances (it stops slightly earlier in the flat f-Tz valley,
  where his ``ccal`` stops);
* :mod:`~wmr_opt.vision.tsai.refine`: optionally the full maximum-likelihood refinement of
  distorted-pixel residuals over R, T, f, kappa1 (and kappa2, Cx, Cy);
* :mod:`~wmr_opt.vision.tsai.diagnostics`: the covariance, corr(f, Tz), the condition
  number and the target tilt; when f and Tz are not separately observable (tilt below
  ~15 deg) the calibration holds f at a given value, or fits the plane-to-image homography
  plus kappa1 instead (:mod:`wmr_opt.vision.homography`);
* :mod:`~wmr_opt.vision.tsai.driver`: :func:`calibrate`, which runs them in turn.

The steps of Stage 1 and the linear Stage 2 follow Willson's reference implementation
(``cc_compute_U``, ``cc_compute_Tx_and_Ty``, ``cc_compute_R``,
``cc_compute_approximate_f_and_Tz``) so that its results are reproduced digit for digit.
The submodules log to children of the ``wmr_opt.vision.tsai`` logger.
"""

from wmr_opt.vision.tsai.diagnostics import (
    DEGENERATE_CORR,
    DEGENERATE_TILT_DEG,
    Robust,
    diagnose,
    homography_fallback,
    is_degenerate,
    tilt_deg,
    weighted_covariance,
)
from wmr_opt.vision.tsai.driver import calibrate
from wmr_opt.vision.tsai.refine import Solver, refine_full
from wmr_opt.vision.tsai.refine import _free_mask as _free_mask  # tests import it
from wmr_opt.vision.tsai.stage1 import (
    TY_RELATIVE_MIN,
    Stage1Result,
    check_points,
    flip_handedness,
    shift_for_ty,
)
from wmr_opt.vision.tsai.stage1 import stage1 as stage1  # the function (after the module)
from wmr_opt.vision.tsai.stage2 import (
    WILLSON_LMDIF,
    Stage2Solver,
    linear_f_tz,
    refine_f_tz_kappa,
    stage2_linear,
)

__all__ = [
    "DEGENERATE_CORR",
    "DEGENERATE_TILT_DEG",
    "TY_RELATIVE_MIN",
    "WILLSON_LMDIF",
    "Robust",
    "Solver",
    "Stage1Result",
    "Stage2Solver",
    "calibrate",
    "check_points",
    "diagnose",
    "flip_handedness",
    "homography_fallback",
    "is_degenerate",
    "linear_f_tz",
    "refine_f_tz_kappa",
    "refine_full",
    "shift_for_ty",
    "stage1",
    "stage2_linear",
    "tilt_deg",
    "weighted_covariance",
]
