"""The camera kernel's work array: its rows, and C expressions that address them.

Shared by the kernel's generator (:mod:`.camera_kernel`) and the generator of the EKF's
clones (:mod:`.camera_clones`). The work array holds, per sample (SIMD lane ``i`` of
``n``), the rows of :data:`STATE_ROWS`, then a ring of frames in flight
(:data:`FRAME_WIDTH` rows per slot, from row ``FR``), a ring of tick inputs
(:data:`TICK_WIDTH` per slot, from ``TR``) and the covariances between the clones of two
frames in flight (9 rows per ordered pair of frame slots, from ``DR``).
"""

from __future__ import annotations

import casadi as ca

from wmr_opt.control.estimator import N_P
from wmr_opt.sim.codegen import emit

#: Per-sample rows of the work array before the rings: the EKF (``z``, ``P``), the
#: replay of a first frame (``zr``, ``Pr``, ``rinit``), their mean's transitions since the
#: last covariance step (``M``, ``Mr``), the terms of the last encoder update
#: the clones take (``ga`` .. ``gn``), the terms of the last frame fused through its clone
#: (``ck`` .. ``cm``), the other estimators' state and the kernel's scratch rows.
STATE_ROWS = (*(f"z{j}" for j in range(5)), *(f"P{j}" for j in range(N_P)),
              *(f"zr{j}" for j in range(5)), *(f"Pr{j}" for j in range(N_P)), "rinit",
              *(f"M{j}" for j in range(7)), *(f"Mr{j}" for j in range(7)),
              *(f"ga{j}" for j in range(7)), *(f"gk{j}" for j in range(10)),
              *(f"gs{j}" for j in range(3)), *(f"gn{j}" for j in range(2)),
              *(f"ck{j}" for j in range(15)), *(f"cs{j}" for j in range(6)),
              *(f"cn{j}" for j in range(3)), "cm",
              "lag_init", "has_est", "est_row", *(f"et{j}" for j in range(5)),
              "pv0", "pv1", "pv2", "pv_tick", "has_prev", "thR", "thL", "wheel_k",
              "v_last", "w_last", "err", "has", "zero")
#: Entries per frame slot: measured pose (3), true state (5), lost flag, then the EKF's
#: clone of the frame (with ``predict``): the pose at the exposure (3), its covariance (6),
#: its cross-covariance with the running state (15) and whether it is valid (the filter
#: had started at the exposure).
FRAME_WIDTH = 9 + 3 + 6 + 15 + 1
#: Offsets of the clone's parts in a frame slot.
CLONE_POSE, CLONE_COV, CLONE_CROSS, CLONE_VALID = 9, 12, 18, 33
#: Entries per tick slot: u1, u2 applied over the tick, the encoders' counts at its end.
TICK_WIDTH = 4
#: Entries per pair of frame slots: ``D = Cov(c_f, c_g)``, 3 x 3 row-major.
PAIR_WIDTH = 9


def work_rows(frame_slots: int, tick_slots: int) -> int:
    """Rows of the per-sample work array for the given ring sizes.

    Parameters
    ----------
    frame_slots : int
        Slots of the ring of frames in flight.
    tick_slots : int
        Slots of the ring of tick inputs.
    """
    return (len(STATE_ROWS) + FRAME_WIDTH * frame_slots + TICK_WIDTH * tick_slots
            + PAIR_WIDTH * frame_slots * frame_slots)


def w(name: str) -> str:
    """C: state row ``name`` of lane ``i``."""
    return f"work[{STATE_ROWS.index(name)} * n + i]"


def ws(prefix: str, count: int) -> list[str]:
    """C: state rows ``prefix0`` .. ``prefix{count-1}`` of lane ``i``."""
    return [w(f"{prefix}{j}") for j in range(count)]


def frame(c: int, slot: str = "slot_f") -> str:
    """C: entry ``c`` of frame slot ``slot`` (a C expression) of lane ``i``."""
    return f"work[(FR + ({slot}) * {FRAME_WIDTH} + {c}) * n + i]"


def frames(start: int, count: int, slot: str = "slot_f") -> list[str]:
    """C: entries ``start`` .. ``start + count - 1`` of frame slot ``slot``."""
    return [frame(start + j, slot) for j in range(count)]


def tick(c: int, slot: str) -> str:
    """C: entry ``c`` of tick slot ``slot`` (a C expression) of lane ``i``."""
    return f"work[(TR + ({slot}) * {TICK_WIDTH} + {c}) * n + i]"


def pair(first: str, second: str) -> list[str]:
    """C: the 9 entries of ``D = Cov(c_first, c_second)`` (frame slots, C expressions)."""
    return [f"work[(DR + (({first}) * frame_slots + ({second})) * {PAIR_WIDTH} + {j})"
            " * n + i]" for j in range(PAIR_WIDTH)]


def block(fn: ca.Function, inputs: list[list[str]], outputs: list[list[str]], prefix: str
          ) -> str:
    """One CasADi function as a braced C block (its temporaries stay local).

    Parameters
    ----------
    fn : casadi.Function
        An SX function with dense outputs (:func:`dense`).
    inputs, outputs : list of list of str
        C expressions per nonzero (:func:`wmr_opt.sim.codegen.emit`).
    prefix : str
        Prefix of the block's temporaries.
    """
    body = "\n".join(emit(fn, inputs, outputs, "c", prefix, ssa=True))
    return "{\n" + body + "\n}"


def dense(fn: ca.Function) -> ca.Function:
    """The function with dense outputs (the emitter maps one target per nonzero)."""
    ins = [ca.SX.sym(fn.name_in(k), fn.sparsity_in(k)) for k in range(fn.n_in())]
    outs = [ca.densify(o) for o in fn.call(ins)]
    return ca.Function(fn.name(), ins, outs)


def temps(prefix: str, count: int) -> list[str]:
    """Names of ``count`` C temporaries ``prefix0`` ..."""
    return [f"{prefix}{j}" for j in range(count)]


def masked_store(targets: list[str], values: list[str], mask: str) -> list[str]:
    """C: ``target = mask ? value : target`` for each pair."""
    return [f"{t} = ({mask}) ? {v} : {t};" for t, v in zip(targets, values, strict=True)]
