"""Saving report figures: one helper for the study report and the run figures."""

from __future__ import annotations

import logging
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

logger = logging.getLogger(__name__)

FIGURE_FORMATS = ("png", "svg")


def save_figure(fig: plt.Figure, folder: str | Path, name: str, fmt: str = "png",
                dpi: int = 120) -> Path:
    """Save ``fig`` as ``folder/name.fmt`` with a tight layout and close it.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure; it is closed afterwards.
    folder : path
        Existing output folder.
    name : str
        File name without the extension.
    fmt : {"png", "svg"}
        File format.
    dpi : int
        Resolution of a PNG [dots per inch].

    Returns
    -------
    pathlib.Path
        The file written.
    """
    if fmt not in FIGURE_FORMATS:
        plt.close(fig)
        raise ValueError(f"figure {name!r}: format {fmt!r} is not one of {FIGURE_FORMATS}")
    path = Path(folder) / f"{name}.{fmt}"
    try:
        if fig.get_layout_engine() is None:  # a constrained layout is kept as it is
            fig.tight_layout()
        fig.savefig(path, dpi=dpi)
    finally:
        plt.close(fig)
    logger.debug("saved figure %s", path)
    return path
