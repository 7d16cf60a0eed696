"""C snippets of the EKF's clones (stochastic cloning of the frames in flight).

With ``predict = true`` the EKF fuses each frame at the time it was exposed without
replaying the ticks since (docs/camera_loop.md): at the exposure it keeps a clone of its
pose with the covariances (:data:`~wmr_opt.sim.camera_layout.FRAME_WIDTH`), every filter
period the clones follow its covariance step and encoder update, and at the arrival the
running state is corrected through the clone's cross-covariance. The snippets here are
the bodies of the kernel's SIMD loops over the lanes ``i``; ``slot_f`` (the frame exposed
or arriving), ``sa`` and ``sb`` (other frames in flight) are frame slots set by the kernel.
The formulas are the CasADi functions of :mod:`wmr_opt.control.estimator`.
"""

from __future__ import annotations

from wmr_opt.control.estimator import (
    N_P,
    clone_camera_later,
    clone_camera_pair,
    clone_camera_update,
    clone_encoder_pair,
    clone_encoder_step,
    clone_take,
    clone_take_pair,
)
from wmr_opt.sim.camera_layout import (
    CLONE_COV,
    CLONE_CROSS,
    CLONE_POSE,
    CLONE_VALID,
    block,
    dense,
    frame,
    frames,
    masked_store,
    pair,
    temps,
    w,
    ws,
)

_GAIN = ws("ga", 7), ws("gk", 10), ws("gs", 3), ws("gn", 2)
_CAM = ws("ck", 15), ws("cs", 6), ws("cn", 3)


def _clone(slot: str) -> tuple[list[str], list[str], list[str], str]:
    """Rows of the clone in frame slot ``slot``: pose, covariance, cross-covariance, valid."""
    return (frames(CLONE_POSE, 3, slot), frames(CLONE_COV, 6, slot),
            frames(CLONE_CROSS, 15, slot), frame(CLONE_VALID, slot))


def take_clone() -> str:
    """C: the clone of the frame exposed now (slot ``slot_f``) from the running filter.

    The pose now; its covariances from ``P`` and the mean's transition since the last
    covariance step (:func:`~wmr_opt.control.estimator.clone_take`).
    """
    pose, cov, cross, valid = _clone("slot_f")
    body = block(dense(clone_take()), [ws("P", N_P), ws("M", 7)], [cov, cross], "cta")
    copies = [f"{t} = {v};" for t, v in zip(pose + [valid], ws("z", 3) + [w("has_est")],
                                            strict=True)]
    return "\n".join([body, *copies])


def take_pair() -> str:
    """C: ``D = Cov(c_a, c_now)`` of an earlier frame in flight (``sa``) and ``slot_f``."""
    return block(dense(clone_take_pair()), [_clone("sa")[2], ws("M", 7)],
                 [pair("sa", "slot_f")], "ctp")


def encoder_pair() -> str:
    """C: ``D(sa, sb)`` through the running filter's encoder update.

    Unmasked: a clone that is not valid (taken before its lane's filter started) has zero
    covariances, which the update keeps at zero, and is never fused.
    """
    d = pair("sa", "sb")
    return block(dense(clone_encoder_pair()), [d, _clone("sa")[2], _clone("sb")[2], _GAIN[2]],
                 [d], "epa")


def encoder_step() -> str:
    """C: the clone of frame slot ``sa`` through the covariance step and encoder update.

    Unmasked, as :func:`encoder_pair`.
    """
    pose, cov, cross, _valid = _clone("sa")
    return block(dense(clone_encoder_step()), [cross, pose, cov, *_GAIN], [cross, pose, cov],
                 "esa")


def camera_update(pos_var: list[str], head_var: str) -> str:
    """C: the running filter corrected with frame ``slot_f`` through its clone.

    Applied where the frame is not lost, its clone is valid and the filter has started;
    the mask and the terms the later clones take are kept in rows ``cm``, ``ck`` ...
    """
    pose, cov, cross, valid = _clone("slot_f")
    zt, pt = temps("cz", 5), temps("cp", N_P)
    mask = (f"({frame(8)} < 0.5 && {valid} > 0.5 && {w('has_est')} > 0.5) ? 1.0 : 0.0")
    body = block(dense(clone_camera_update()),
                 [ws("z", 5), ws("P", N_P), cross, pose, cov, frames(0, 3), pos_var, [head_var],
                  ws("M", 7)],
                 [zt, pt, *_CAM], "cua")
    return "\n".join(["double " + ", ".join(zt + pt) + ";", body, f"{w('cm')} = {mask};",
                      *masked_store(ws("z", 5) + ws("P", N_P), zt + pt, f"{w('cm')} > 0.5")])


def camera_later() -> str:
    """C: the later clone of slot ``sa`` corrected with the frame just fused (``slot_f``)."""
    pose, cov, cross, valid = _clone("sa")
    tp, te, tc = temps("lc", 3), temps("lq", 6), temps("ls", 15)
    body = block(dense(clone_camera_later()),
                 [pose, cov, cross, pair("slot_f", "sa"), *_CAM], [tp, te, tc], "cla")
    mask = f"{w('cm')} > 0.5 && {valid} > 0.5"
    return "\n".join(["double " + ", ".join(tp + te + tc) + ";", body,
                      *masked_store(pose + cov + cross, tp + te + tc, mask)])


def camera_pair() -> str:
    """C: ``D(sa, sb)`` of two later clones after the frame of ``slot_f`` was fused."""
    d = pair("sa", "sb")
    out = temps("cq", 9)
    body = block(dense(clone_camera_pair()),
                 [d, pair("slot_f", "sa"), pair("slot_f", "sb"), _CAM[1]], [out], "cpa")
    mask = f"{w('cm')} > 0.5 && {_clone('sa')[3]} > 0.5 && {_clone('sb')[3]} > 0.5"
    return "\n".join(["double " + ", ".join(out) + ";", body, *masked_store(d, out, mask)])
