"""Typed forms of what stages record and what they hand to later stages.

A stage's ``run`` still returns its data as a JSON-ready dict (``OUT/<stage>/result.json``
is what the report, a lower layer, reads); the runner wraps it in a :class:`StageRecord`,
and a stage that reads an earlier stage's data reads it through that stage's typed view
(:class:`TuneOutput`), so the fields exchanged are named once, here.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

logger = logging.getLogger(__name__)

@dataclass(frozen=True)
class StageRecord:
    """One finished stage, as ``OUT/<stage>/result.json`` holds it.

    Attributes
    ----------
    stage : str
        The stage's name.
    key : str
        Hex SHA-256 of its declared inputs (:func:`wmr_opt.pipeline.runner.stage_key`).
    status : str
        ``"ran"`` or ``"skipped"`` (a run also reports ``"cached"`` and ``"not run"``
        stages, which write no record).
    seconds : float
        Its run time [s].
    finished_utc : str
        When it finished (ISO 8601, UTC).
    data : dict
        What its ``run`` returned (``{"skipped": why}`` for a skipped stage).
    """

    stage: str
    key: str
    status: str
    seconds: float
    finished_utc: str
    data: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """The JSON document (``stage``, ``key``, ``status``, ``seconds``, ...)."""
        return {"stage": self.stage, "key": self.key, "status": self.status,
                "seconds": self.seconds, "finished_utc": self.finished_utc,
                "data": self.data}

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> StageRecord:
        """Read a ``result.json`` document (missing fields: empty).

        Parameters
        ----------
        doc : dict
            The document.

        Returns
        -------
        StageRecord
        """
        return cls(str(doc.get("stage", "")), str(doc.get("key", "")),
                   str(doc.get("status", "ran")), float(doc.get("seconds", 0.0)),
                   str(doc.get("finished_utc", "")), dict(doc.get("data") or {}))


@dataclass(frozen=True)
class TuneOutput:
    """What the tune stage hands to the deploy stage.

    Attributes
    ----------
    ran : bool
        The tune stage's data are there (it ran and was not skipped).
    skipped : str or None
        Why it was skipped, when it was.
    tuned : str or None
        The verified tuned config, relative to OUT (None: no verified config).
    candidate : str or None
        The unverified candidate, relative to OUT, when tuning found one.
    verified : bool
        The tuned config passed its verification.
    """

    ran: bool
    skipped: str | None = None
    tuned: str | None = None
    candidate: str | None = None
    verified: bool = False

    @classmethod
    def of(cls, data: dict[str, Any] | None) -> TuneOutput:
        """The tune stage's data (or None when it has not run) as a :class:`TuneOutput`.

        Parameters
        ----------
        data : dict or None
            The stage's recorded data.

        Returns
        -------
        TuneOutput
        """
        data = data or {}
        if "skipped" in data:
            return cls(ran=False, skipped=str(data["skipped"]))
        if "tuned" not in data:
            return cls(ran=False)
        return cls(ran=True, tuned=data["tuned"], candidate=data.get("candidate"),
                   verified=bool(data.get("verified", False)))
