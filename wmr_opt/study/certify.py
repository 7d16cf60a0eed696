"""Certification: a Monte Carlo sized from a target failure probability, stopped early.

A ``montecarlo`` study with ``[montecarlo] target_failure_probability`` plans the samples
that bound ``P_fail`` by the target at ``confidence`` with no failure
(:func:`~wmr_opt.study.montecarlo.zero_failure_samples`). After every committed chunk the
driver checks the failures seen so far: once the Clopper-Pearson bound with *all* planned
samples and those failures exceeds the target, no outcome of the remaining samples can
certify, so the rest is not run (:class:`StopRule`); the store keeps the stop
(:meth:`~wmr_opt.study.store.StudyStore.stop_stage`), and a re-run plans only the chunks
that were done. :func:`certification` is the verdict, from the stored results.
"""

from __future__ import annotations

from typing import Any

from wmr_opt.study.montecarlo import clopper_pearson_upper
from wmr_opt.study.store import StudyStore

#: The stage whose chunks are counted.
STAGE = "mc"


def target_of(kind: str, params: dict[str, Any]) -> tuple[float, float] | None:
    """``(target failure probability, confidence)`` of a certification, else None.

    Parameters
    ----------
    kind : str
        The study's kind; only ``montecarlo`` certifies.
    params : dict
        The kind's resolved parameters.
    """
    target = params.get("target_failure_probability")
    if kind != "montecarlo" or target is None:
        return None
    return float(target), float(params.get("confidence", 0.95))


def unreachable(failures: int, planned: int, target: float, confidence: float) -> bool:
    """True when ``failures`` alone keep the bound above ``target`` with all ``planned``.

    Parameters
    ----------
    failures : int
        Failed samples so far.
    planned : int
        Samples the study plans in all.
    target : float
        Target failure probability (a probability, 0..1).
    confidence : float
        Confidence of the one-sided Clopper-Pearson bound (0..1).
    """
    return failures > 0 and clopper_pearson_upper(failures, planned, confidence) > target


def verdict_text(failures: int, samples: int, planned: int, target: float,
                 confidence: float) -> tuple[bool, str]:
    """Whether the samples certify the target, and the verdict as one line.

    Parameters
    ----------
    failures, samples : int
        Failed samples and samples run.
    planned : int
        Samples the study planned.
    target, confidence : float
        Target failure probability and the confidence of the bound (0..1).

    Returns
    -------
    (bool, str)
        ``(True, "certified: P_fail <= u at confidence c with n samples")`` or
        ``(False, "target unreachable: k failures in n samples; ...")`` (or not complete).
    """
    upper = clopper_pearson_upper(failures, samples, confidence)
    if unreachable(failures, planned, target, confidence) or \
            (samples >= planned and upper > target):
        best = clopper_pearson_upper(failures, planned, confidence)
        return False, (f"target unreachable: {failures} failures in {samples} samples; "
                       f"upper bound {upper:.3g} > target {target:g} (at best {best:.3g} "
                       f"had all {planned} planned samples been run)")
    if samples < planned:
        return False, (f"not certified: {samples} of {planned} planned samples run "
                       f"({failures} failures); upper bound {upper:.3g} > target {target:g}")
    extra = f" ({failures} failures)" if failures else ""
    return True, (f"certified: P_fail <= {upper:.3g} at confidence {confidence:g} with "
                  f"{samples} samples{extra}")


def certification(params: dict[str, Any], failures: int, samples: int,
                  stopped: bool) -> dict[str, Any]:
    """The certification record of ``summary.json`` and the report.

    Parameters
    ----------
    params : dict
        The ``montecarlo`` parameters (``target_failure_probability``, ``confidence``,
        ``samples`` = the planned count).
    failures, samples : int
        Failed samples and samples run (from the store).
    stopped : bool
        Whether the run stopped early (the store's stop record).

    Returns
    -------
    dict
        ``certified``, ``verdict`` (one line), ``failures``, ``samples``,
        ``planned_samples``, ``failure_upper`` (the Clopper-Pearson bound reached at
        ``confidence``), ``target_failure_probability``, ``confidence``, ``stopped_early``.
    """
    target, confidence = float(params["target_failure_probability"]), \
        float(params["confidence"])
    planned = int(params["samples"])
    ok, text = verdict_text(failures, samples, planned, target, confidence)
    return {"certified": ok, "verdict": text, "failures": failures, "samples": samples,
            "planned_samples": planned,
            "failure_upper": clopper_pearson_upper(failures, samples, confidence),
            "target_failure_probability": target, "confidence": confidence,
            "stopped_early": stopped}


class StopRule:
    """The driver's running count of a certification's failures, and when to stop.

    Parameters
    ----------
    params : dict
        The ``montecarlo`` parameters.
    store : StudyStore
        The open store: the counts start from its finished chunks (a resumed run).
    """

    def __init__(self, params: dict[str, Any], store: StudyStore) -> None:
        self.target = float(params["target_failure_probability"])
        self.confidence = float(params["confidence"])
        self.planned = int(params["samples"])
        self.samples, self.failures = store.sample_counts(STAGE)

    def add(self, result: dict[str, Any]) -> bool:
        """Count a committed chunk's result; True once the target is unreachable."""
        summary = result["summary"]
        self.samples += int(summary["samples"])
        self.failures += int(summary["failed_samples"])
        return self.fired()

    def fired(self) -> bool:
        """True when the failures so far make the target unreachable."""
        return unreachable(self.failures, self.planned, self.target, self.confidence)

    def record(self, store: StudyStore) -> dict[str, Any]:
        """What the store keeps of the stop: the chunks done, the counts and the verdict."""
        _, text = verdict_text(self.failures, self.samples, self.planned, self.target,
                               self.confidence)
        chunks = sorted({int(p["chunk"]) for p in store.done_params(STAGE)})
        return {"chunks": chunks, "failures": self.failures, "samples": self.samples,
                "planned_samples": self.planned, "verdict": text}


def kept_chunks(chunks: list[dict[str, Any]], store: StudyStore) -> list[dict[str, Any]]:
    """The planned chunks of a stopped certification: only those done when it stopped.

    Parameters
    ----------
    chunks : list of dict
        The full plan (``chunk``, ``size`` each).
    store : StudyStore
        The open store; without a stop record the plan is returned whole.
    """
    record = store.stop_record(STAGE)
    if record is None:
        return chunks
    done = set(record["chunks"])
    return [c for c in chunks if c["chunk"] in done]


def stop_rule(spec_kind: str, params: dict[str, Any], stage: str,
              store: StudyStore) -> StopRule | None:
    """The stop rule of ``stage`` of a study, if it certifies (else None).

    Parameters
    ----------
    spec_kind : str
        The study's kind.
    params : dict
        The kind's parameters.
    stage : str
        The stage about to run.
    store : StudyStore
        The open store.
    """
    if stage != STAGE or target_of(spec_kind, params) is None:
        return None
    return StopRule(params, store)
