"""The unit each quantity is shown in, the same on the run's page and on the study pages.

Inside, every metric is SI with its unit in its name (``rms_error_m``, ``min_p_norm_mps``).
The pages show lengths in mm, speeds in mm/s and angles in degrees (the robot's errors are
millimetres), everything else in its SI unit; a table row names the quantity in words, the
unit in its own column, and the metric's key (SI) last, so the three never disagree.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from wmr_opt.sim.metrics import METRICS

#: SI unit of a metric -> (unit shown, factor from SI).
SHOWN_UNITS: dict[str, tuple[str, float]] = {
    "m": ("mm", 1e3),
    "m/s": ("mm/s", 1e3),
    "rad": ("deg", 180.0 / math.pi),
}


@dataclass(frozen=True)
class Shown:
    """How one metric is shown.

    Attributes
    ----------
    key : str
        The metric's name (SI unit in it), as in JSON and the study criteria.
    quantity : str
        What it is, in words, without a unit.
    unit : str
        The unit shown ("" for a count, a flag or a ratio).
    factor : float
        Shown value = factor x SI value.
    """

    key: str
    quantity: str
    unit: str
    factor: float

    def value(self, si: float | None) -> float:
        """The SI value in the shown unit (NaN for a missing value).

        Parameters
        ----------
        si : float or None
            The metric's value in SI.

        Returns
        -------
        float
        """
        if si is None:
            return math.nan
        return self.factor * float(si) if not isinstance(si, bool) else float(si)


_BY_NAME = {m.name: m for m in METRICS}


def shown(name: str) -> Shown:
    """How the metric ``name`` is shown on every page.

    Parameters
    ----------
    name : str
        A metric of :data:`wmr_opt.sim.metrics.METRICS`.

    Returns
    -------
    Shown

    Raises
    ------
    KeyError
        For a name that is not a metric.
    """
    metric = _BY_NAME[name]
    unit, factor = SHOWN_UNITS.get(metric.unit, (metric.unit, 1.0))
    if unit == "1":
        unit = ""
    # The description's bracketed SI unit ("... [m]") says the key's unit, not the shown one.
    quantity = re.sub(r"\s*\[[^\]]*\]", "", metric.description).strip()
    return Shown(name, quantity, unit, factor)
