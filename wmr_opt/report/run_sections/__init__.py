"""The sections of a pipeline run's page: one module per stage, each ``section(view)``.

A section is a dict with ``title``, ``template`` (under ``templates/run/``), ``anchor``
and whatever its template prints; ``summary`` holds its lines for ``summary.md``.
"""
