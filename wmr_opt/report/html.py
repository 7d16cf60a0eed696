"""HTML pages from Jinja2 templates (``wmr_opt/report/templates``), with autoescaping.

Every value a template prints is escaped unless the template says otherwise, so a study
name, description or metric holding ``<script>`` shows as text. Numbers are formatted by
the ``fmt`` filter (:func:`format_value`); figures are local files next to the page and
the CSS is inline, so a page needs no network.
"""

from __future__ import annotations

import json
import logging
import math
from functools import cache

from jinja2 import Environment, PackageLoader, StrictUndefined, select_autoescape

logger = logging.getLogger(__name__)


def format_value(v: object) -> str:
    """A value as the report shows it (plain text; the template escapes it).

    Parameters
    ----------
    v : object
        Booleans give ``yes``/``no``; floats four significant digits, ``–`` for NaN and
        ``∞``/``-∞``; lists are formatted element-wise in brackets; anything else ``str(v)``.

    Returns
    -------
    str
        The text, not yet HTML-escaped.
    """
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if math.isnan(v):
            return "–"
        if math.isinf(v):
            return "∞" if v > 0 else "-∞"
        return f"{v:.4g}"
    if isinstance(v, list):
        return "[" + ", ".join(format_value(x) for x in v) + "]"
    return str(v)


@cache
def environment() -> Environment:
    """The Jinja2 environment of the report templates (autoescaping, strict undefined).

    Returns
    -------
    jinja2.Environment
        Loads from the package folder ``wmr_opt/report/templates``; filter ``fmt`` is
        :func:`format_value`, filter ``json`` is :func:`json.dumps` (keys in their order).
    """
    env = Environment(loader=PackageLoader("wmr_opt.report", "templates"),
                      autoescape=select_autoescape(["html"], default_for_string=True),
                      undefined=StrictUndefined, trim_blocks=True, lstrip_blocks=True,
                      keep_trailing_newline=True)
    env.filters["fmt"] = format_value
    env.filters["json"] = json.dumps
    return env


def render(template: str, **context: object) -> str:
    """Render a report template.

    Parameters
    ----------
    template : str
        File name in ``wmr_opt/report/templates`` (e.g. ``"study.html"``).
    **context
        The template's variables.

    Returns
    -------
    str
        The page's HTML text.
    """
    logger.debug("rendering %s", template)
    return environment().get_template(template).render(**context)
