"""The deploy stage's first half: ``wmr_gains.h`` from the tuned config, and its checks.

What ``wmr-opt deploy export`` does (:mod:`wmr_opt.deploy.codegen`): the config is exported
only for the control period and the measurement model it was verified under; every gain
becomes a fixed-point integer. The stage also records the header's SHA-256, the gain-set
hash it carries (and that it is the tuned gains' hash), each gain's quantisation error,
and compiles the firmware's sources with the header under the firmware's strict flags.
"""

from __future__ import annotations

import hashlib
import logging
import re
import subprocess
import tempfile
from pathlib import Path
from typing import Any

from wmr_opt.cbuild import find_compiler
from wmr_opt.config import write_text_atomic
from wmr_opt.control.smc import CONTROLLER_PARAM_NAMES
from wmr_opt.control.tuned import TunedConfig
from wmr_opt.deploy import protocol as p
from wmr_opt.deploy.codegen import check_exportable, gain_header, to_fixed
from wmr_opt.deploy.emulator import gain_set_hash
from wmr_opt.deploy.host_firmware import FIRMWARE_DIR, FIRMWARE_SOURCES, STRICT_FLAGS
from wmr_opt.errors import ConfigError
from wmr_opt.pipeline.context import StageContext

logger = logging.getLogger(__name__)

#: The header's file name (what the firmware includes).
HEADER_NAME = "wmr_gains.h"
#: Per-wheel torque limit exported when the tuned config has none [N m] (the firmware's).
DEFAULT_TORQUE_LIMIT_NM = 8.0


def header_gain_hash(text: str) -> int:
    """The ``WMR_GAIN_HASH`` a header defines.

    Parameters
    ----------
    text : str
        The header's text.

    Returns
    -------
    int
        The u32 hash.

    Raises
    ------
    ConfigError
        When the header defines none.
    """
    match = re.search(r"#define WMR_GAIN_HASH 0x([0-9A-Fa-f]{8})u", text)
    if match is None:
        raise ConfigError(f"{HEADER_NAME}: expected a '#define WMR_GAIN_HASH 0x........u'")
    return int(match.group(1), 16)


def compile_with_firmware(folder: Path) -> dict[str, Any]:
    """Compile the firmware's sources with ``folder/wmr_gains.h`` (strict C99 flags).

    Parameters
    ----------
    folder : pathlib.Path
        The folder holding the header.

    Returns
    -------
    dict
        ``ok`` (bool, None without a compiler), ``compiler``, ``flags`` and ``error``
        (the compiler's first lines when it failed).
    """
    compiler = find_compiler()
    flags = [*STRICT_FLAGS, "-DWMR_HAVE_GAINS_H", f"-I{folder}"]
    shown = " ".join([*flags[:-1], "-I<folder of wmr_gains.h>"])
    if compiler is None:
        return {"ok": None, "compiler": None, "flags": shown,
                "error": "no C compiler"}
    with tempfile.TemporaryDirectory() as tmp:
        for source in FIRMWARE_SOURCES:
            cmd = [compiler, *flags, "-c", str(FIRMWARE_DIR / source), "-o",
                   str(Path(tmp) / "x.o")]
            done = subprocess.run(cmd, capture_output=True, text=True)
            if done.returncode != 0:
                return {"ok": False, "compiler": compiler, "flags": shown,
                        "error": f"{source}: {done.stderr.strip()[:400]}"}
    return {"ok": True, "compiler": compiler, "flags": shown, "error": ""}


def _gain_rows(values: list[float]) -> list[dict[str, Any]]:
    """Each gain in float and fixed point, with its quantisation error."""
    rows = []
    for name, value in zip(CONTROLLER_PARAM_NAMES, values, strict=True):
        fx = to_fixed(name, value)
        rel = abs(fx.approx - value) / abs(value) if value else 0.0
        rows.append({"name": name, "value": value, "raw": fx.raw, "bits": fx.bits,
                     "frac_bits": fx.frac_bits, "fixed_value": fx.approx,
                     "abs_error": fx.approx - value, "rel_error": rel})
    return rows


def export_header(ctx: StageContext, tuned: TunedConfig, tuned_rel: str) -> dict[str, Any]:
    """Write ``ctx.folder/wmr_gains.h`` for the tuned config and record what it holds.

    Parameters
    ----------
    ctx : StageContext
        The deploy stage (``slew_Nm_per_ms``).
    tuned : TunedConfig
        The verified tuned config.
    tuned_rel : str
        Its path relative to OUT (named in the header's first line).

    Returns
    -------
    dict
        ``file`` (relative to OUT), ``sha256``, ``gain_hash`` (hex), ``tuned_gain_hash``,
        ``hash_matches``, ``tuned_sha256``, ``control_period_s``, ``measurement``, ``limits``,
        ``gains`` (one row per gain) and ``compile`` (:func:`compile_with_firmware`).

    Raises
    ------
    ConfigError
        When the config is not exportable, or the header's hash is not the tuned gains'.
    """
    controller = tuned.controller
    period = controller.control_period_s
    model = tuned.verified_under.get("measurement", {}).get("model", "ideal")
    check_exportable(tuned.document, tuned_rel, period, model)
    values = [float(v) for v in controller.parameter_vector(tuned.nominal, tuned.uncertainty)]
    limit = controller.wheel_torque_limit_Nm or DEFAULT_TORQUE_LIMIT_NM
    slew = float(ctx.settings["slew_Nm_per_ms"])
    tuned_hash = gain_set_hash(values)
    try:
        text = gain_header(CONTROLLER_PARAM_NAMES, values, gain_hash=tuned_hash,
                           control_period_s=period, torque_limit_Nm=limit,
                           slew_Nm_per_ms=slew, source=f"{tuned_rel} (sha256 {tuned.hash})")
    except ConfigError as err:
        raise ConfigError(f"run.deploy.slew_Nm_per_ms: {err}") from None
    path = ctx.folder / HEADER_NAME
    write_text_atomic(path, text)
    written = path.read_text()
    header_hash = header_gain_hash(written)
    if header_hash != tuned_hash:
        raise ConfigError(f"{ctx.rel(path)}: WMR_GAIN_HASH 0x{header_hash:08X} is not the "
                          f"tuned gains' 0x{tuned_hash:08X}")
    limits = {"torque_limit_Nm": limit, "torque_limit_q": p.torque_to_q(limit),
              "slew_Nm_per_ms": slew, "slew_q": p.torque_to_q(slew),
              "watchdog_ms": p.WATCHDOG_MS, "control_period_us": round(period * 1e6),
              "protocol_version": p.PROTOCOL_VERSION}
    compiled = compile_with_firmware(ctx.folder)
    ctx.say(f"{HEADER_NAME}: gain hash 0x{header_hash:08X} (the tuned gains'), "
            f"compiles with the firmware: {compiled['ok']}")
    return {"file": ctx.rel(path), "sha256": hashlib.sha256(written.encode()).hexdigest(),
            "gain_hash": f"0x{header_hash:08X}", "tuned_gain_hash": f"0x{tuned_hash:08X}",
            "hash_matches": header_hash == tuned_hash, "tuned_sha256": tuned.hash,
            "control_period_s": period, "measurement": model, "limits": limits,
            "gains": _gain_rows(values), "compile": compiled}
