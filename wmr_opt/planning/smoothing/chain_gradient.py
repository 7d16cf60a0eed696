"""The exact gradient of a tangent chain's length: complex-step differentiation.

SLSQP places the circles of the tangent-circle repair by minimising the chain length
(:meth:`~.tangent_circles._CircleLayout.length`). A forward-difference gradient of it
is noisy (the exact length comes out of a fixed-point iteration converged to
``TUNING.chain_settled_m``), so the line search spends many evaluations per iteration.
Here every variable ``k`` is perturbed by ``i h`` (``h`` = ``TUNING.complex_step``) and
the chain is computed in complex arithmetic by :func:`~.chain_batch.chain_rows` (one
row per variable, the algebra :data:`~.chain_batch.COMPLEX_STEP`): ``Im(length) / h``
is the derivative, exact to rounding since nothing is subtracted (complex-step
differentiation). The real parts are those of the point itself, so every branch (a
clothoid's small or full turn, a piece of zero length) is the same in every row; the
fixed-point iteration runs until the derivatives settle as well, which is the
implicit derivative of the converged chain.

Where the chain does not exist at the point, or it needs the short lead-in of the
second pass (:func:`~.chain_length.chain_length`), or its derivatives do not settle,
:func:`chain_gradient` returns ``None`` and the caller takes a finite difference.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from wmr_opt.planning.smoothing.chain_batch import COMPLEX_STEP, chain_rows
from wmr_opt.planning.smoothing.constants import TUNING


def chain_gradient(layout: Any, x: np.ndarray, attach: tuple[bool, bool],
                   lead: tuple[float, float] | None, proxy: bool) -> np.ndarray | None:
    """Gradient of ``layout.length(x, attach, lead, proxy)`` by complex steps [m / var].

    Parameters
    ----------
    layout, attach, lead, proxy
        As :class:`~.chain_batch.BatchLengths`'s.
    x : numpy.ndarray
        The variables (centres [m], attached circles' angles [rad]).

    Returns
    -------
    numpy.ndarray or None
        ``d length / d x`` (``m`` per variable unit); ``None`` where the chain does not
        exist at ``x`` or needs the short lead-in (take a finite difference there).
    """
    x = np.asarray(x, dtype=float)
    n = len(x)
    if n == 0:
        return np.zeros(0)
    z = x[None, :] + 1j * TUNING.complex_step * np.eye(n)
    total, valid, _retry = chain_rows(COMPLEX_STEP, layout, z, attach, lead, proxy)
    return total.imag / TUNING.complex_step if valid.all() else None


class LengthGradient:
    """The gradient callable of one SLSQP run: complex steps, else a forward difference.

    Parameters
    ----------
    layout : _CircleLayout
        The circle layout.
    batch : callable
        The map of the finite difference's points where :func:`chain_gradient` gives
        ``None`` (``batch(func, points)``, e.g. :class:`~.chain_batch.BatchLengths`).

    Notes
    -----
    A complex-step gradient is charged like the batched forward difference it replaces
    (:func:`~.budget.batch_cost` of the variables: measured about as long), the
    fallback one scalar evaluation more.
    """

    def __init__(self, layout: Any, batch: Any) -> None:
        self.layout = layout
        self.batch = batch

    def __call__(self, x: np.ndarray, attach: tuple[bool, bool],
                 lead: tuple[float, float] | None, proxy: bool
                 ) -> tuple[np.ndarray, float]:
        """The gradient at ``x`` [m per variable unit] and its cost [evaluations]."""
        from wmr_opt.planning.smoothing.budget import batch_cost

        x = np.asarray(x, dtype=float)
        grad = chain_gradient(self.layout, x, attach, lead, proxy)
        if grad is not None and np.all(np.isfinite(grad)):
            return grad, batch_cost(len(x))
        # scipy's forward difference: h = sqrt(eps) * sign(x) * max(1, |x|)
        sign = np.where(x >= 0.0, 1.0, -1.0)
        h = math.sqrt(np.finfo(float).eps) * sign * np.maximum(1.0, np.abs(x))
        h = (x + h) - x
        points = x[None, :] + np.diag(h)
        f0 = self.layout.length(x, attach, lead, proxy)
        values = np.array([float(np.ravel(v)[0]) for v in self.batch(
            lambda p: self.layout.length(p, attach, lead, proxy), list(points))])
        return (values - f0) / h, 1.0 + batch_cost(len(x))
