"""``wmr_gains.h``: a verified controller config as a C header for the firmware.

Every gain becomes a fixed-point integer whose Q format is chosen from its magnitude:
int16 with ``f = 14 - floor(log2 |v|)`` fractional bits where that fits (relative error at
most 2^-15), else int32 with ``f = 30 - floor(log2 |v|)``; the float value stays in a
comment. The header also carries the torque limit and slew (Q5.10), the watchdog period,
the control period, the protocol version and the gain-set hash HELLO reports, so that
``wmr_config.h`` picks them up when the firmware is built with ``-DWMR_HAVE_GAINS_H``.

A config is exported only when its verification passed under the control period and the
measurement model it is exported for (:func:`check_exportable`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from wmr_opt.deploy import protocol as p
from wmr_opt.errors import ConfigError

#: Largest relative error a gain's fixed-point value may have.
MAX_RELATIVE_ERROR = 1e-3


@dataclass(frozen=True)
class FixedPoint:
    """One value in fixed point: ``value ~= raw / 2**frac_bits``.

    Attributes
    ----------
    name : str
        The gain's name.
    value : float
        The float value.
    raw : int
        The stored integer.
    frac_bits : int
        Fractional bits of the Q format.
    bits : int
        Width of the integer (16 or 32).
    """

    name: str
    value: float
    raw: int
    frac_bits: int
    bits: int

    @property
    def approx(self) -> float:
        """The value the integer represents."""
        return self.raw / 2.0**self.frac_bits


def to_fixed(name: str, value: float) -> FixedPoint:
    """The narrowest fixed-point form of ``value`` within :data:`MAX_RELATIVE_ERROR`.

    Raises
    ------
    ConfigError
        When the value is not finite or needs more than 62 fractional bits.
    """
    if not math.isfinite(value):
        raise ConfigError(f"controller.{name}: expected a finite gain, got {value!r}")
    if value == 0.0:
        return FixedPoint(name, 0.0, 0, 0, 16)
    exponent = math.floor(math.log2(abs(value)))
    for bits in (16, 32):
        frac = bits - 2 - exponent
        if not 0 <= frac <= 62:
            continue
        raw = round(value * 2.0**frac)
        limit = 2 ** (bits - 1)
        if -limit <= raw < limit and abs(raw / 2.0**frac - value) <= MAX_RELATIVE_ERROR * abs(
                value):
            return FixedPoint(name, float(value), int(raw), frac, bits)
    raise ConfigError(f"controller.{name}: {value!r} has no int16/int32 fixed-point form "
                      f"within {MAX_RELATIVE_ERROR:.1%}")


def check_exportable(document: Mapping[str, Any], source: str, control_period_s: float,
                     measurement: str) -> None:
    """Refuse a tuned document not verified for this deployment.

    Parameters
    ----------
    document : mapping
        The tuned config as read (``verification.passed``,
        ``verification.verified_under.control_period_s`` and ``.measurement.model``).
    source : str
        File name for messages.
    control_period_s : float
        The control period the export is for [s].
    measurement : str
        The measurement model the export is for (e.g. ``"ideal"``).

    Raises
    ------
    ConfigError
        One line naming the file and the key that does not match.
    """
    ver = document.get("verification")
    if not isinstance(ver, Mapping) or ver.get("passed") is not True:
        raise ConfigError(f"{source}: verification.passed: the config's verification did not "
                          "pass (or never ran); only a verified config is exported")
    under = ver.get("verified_under")
    under = under if isinstance(under, Mapping) else {}
    period = under.get("control_period_s")
    if not isinstance(period, (int, float)) or not math.isclose(period, control_period_s,
                                                                rel_tol=1e-9):
        raise ConfigError(f"{source}: verification.verified_under.control_period_s: verified "
                          f"at {period!r} s, exported for {control_period_s!r} s")
    model = under.get("measurement", {})
    model = model.get("model") if isinstance(model, Mapping) else model
    if model != measurement:
        raise ConfigError(f"{source}: verification.verified_under.measurement.model: "
                          f"verified with {model!r}, exported for {measurement!r}")


def gain_header(names: Sequence[str], values: Sequence[float], *, gain_hash: int,
                control_period_s: float, torque_limit_Nm: float, slew_Nm_per_ms: float,
                source: str = "") -> str:
    """The text of ``wmr_gains.h``.

    Parameters
    ----------
    names, values : sequence
        Gain names (:data:`wmr_opt.control.smc.CONTROLLER_PARAM_NAMES`) and values (SI).
    gain_hash : int
        The u32 gain-set hash (:func:`wmr_opt.deploy.emulator.gain_set_hash`).
    control_period_s : float
        Control period [s].
    torque_limit_Nm : float
        Per-wheel torque limit [N m] (at most 31.999).
    slew_Nm_per_ms : float
        Torque slew limit [N m/ms].
    source : str
        The config it was generated from, for the comment at the top.
    """
    limit_q, slew_q = p.torque_to_q(torque_limit_Nm), p.torque_to_q(slew_Nm_per_ms)
    if not 0 < limit_q <= 32767 or not 0 < slew_q <= 32767:
        raise ConfigError(f"torque limit {torque_limit_Nm} N m and slew {slew_Nm_per_ms} "
                          "N m/ms: expected (0, 31.999] in Q5.10")
    lines = [f"/* Generated by 'wmr-opt deploy export' from {source or 'a tuned config'}."
             " Do not edit. */",
             "#ifndef WMR_GAINS_H", "#define WMR_GAINS_H", "",
             f"#define WMR_GAINS_PROTOCOL_VERSION {p.PROTOCOL_VERSION}u",
             f"#define WMR_GAIN_HASH 0x{gain_hash:08X}u",
             f"#define WMR_CONTROL_PERIOD_US {round(control_period_s * 1e6)}u",
             f"#define WMR_WATCHDOG_MS {p.WATCHDOG_MS}u",
             f"#define WMR_TORQUE_LIMIT_Q {limit_q} /* {torque_limit_Nm:g} N m, Q5.10 */",
             f"#define WMR_SLEW_LIMIT_Q {slew_q} /* {slew_Nm_per_ms:g} N m per ms, Q5.10 */",
             ""]
    for name, value in zip(names, values, strict=True):
        fx = to_fixed(name, float(value))
        macro = "WMR_GAIN_" + name.upper()
        lines += [f"/* {name} = {fx.value!r} (int{fx.bits}, Q{fx.frac_bits}) */",
                  f"#define {macro} ({fx.raw}{'L' if fx.bits == 32 else ''})",
                  f"#define {macro}_FRAC {fx.frac_bits}"]
    lines += ["", "#endif", ""]
    return "\n".join(lines)
