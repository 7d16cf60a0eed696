"""The deployment check's section: the firmware header, and HIL against simulation.

Reads the deploy stage's data and its files in OUT (``wmr_gains.h``); draws nothing (the
stage drew its figure).
"""

from __future__ import annotations

import logging
from typing import Any

from wmr_opt.report.run_sections.common import RunView, missing_section, table

logger = logging.getLogger(__name__)

TITLE = "Deployment check"

#: Lines of the header shown in the page (the rest is behind the link).
EXCERPT_LINES = 18

#: Tracking rows: (key of the stage's run numbers, label, unit).
TRACKING_ROWS = (("max_error_run_mm", "max error over the run", "mm"),
                 ("max_error_mm", "max error after settling", "mm"),
                 ("rms_error_mm", "RMS error after settling", "mm"),
                 ("final_error_mm", "final error", "mm"),
                 ("peak_torque_Nm", "peak wheel torque", "N m"))

#: What each of the stage's checks says, in the page's words.
CHECK_LABELS = {
    "gain_hash_of_header_is_tuned": "wmr_gains.h carries the tuned gains' hash",
    "gain_hash_of_hil_run_is_header": "the HIL run's gains have the header's hash",
    "header_compiles_with_firmware": "wmr_gains.h compiles with the firmware (strict C99)",
    "handshake_ok": "HELLO handshake matched (protocol version, gain hash)",
    "no_watchdog_trip": "no watchdog trip",
    "no_frame_lost": "no torque command or request lost",
    "corrupted_frames_counted": "every corrupted frame dropped and counted by the board",
    "not_diverged": "the HIL run did not diverge",
    "within_tolerance": "HIL-vs-simulation position difference within the tolerance",
}


def _excerpt(view: RunView, rel: str) -> str:
    """The header's first lines, as the file in OUT holds them."""
    path = view.out / rel
    if not path.is_file():
        return f"({rel} is missing from the run's folder)"
    lines = path.read_text().splitlines()
    more = len(lines) - EXCERPT_LINES
    return "\n".join(lines[:EXCERPT_LINES] + ([f"/* ... {more} more lines */"] if more > 0
                                               else []))


def _gain_table(header: dict[str, Any]) -> dict[str, list]:
    rows = [[g["name"], f"{g['value']:.10g}", f"int{g['bits']} Q{g['frac_bits']}", g["raw"],
             f"{g['fixed_value']:.10g}", g["abs_error"], 1e6 * g["rel_error"]]
            for g in header["gains"]]
    return table(["gain", "float (SI)", "format", "stored integer", "fixed-point value (SI)",
                  "fixed - float (SI)", "relative error [ppm]"], rows)


def _limits_table(header: dict[str, Any]) -> dict[str, list]:
    lim = header["limits"]
    rows = [["WMR_GAIN_HASH", "", header["gain_hash"]],
            ["WMR_CONTROL_PERIOD_US", "us", lim["control_period_us"]],
            ["WMR_WATCHDOG_MS", "ms", lim["watchdog_ms"]],
            ["WMR_TORQUE_LIMIT_Q", "N m (Q5.10)", f"{lim['torque_limit_Nm']:g} "
                                                  f"({lim['torque_limit_q']})"],
            ["WMR_SLEW_LIMIT_Q", "N m/ms (Q5.10)", f"{lim['slew_Nm_per_ms']:g} "
                                                   f"({lim['slew_q']})"],
            ["WMR_GAINS_PROTOCOL_VERSION", "", lim["protocol_version"]]]
    return table(["macro", "unit", "value"], rows)


def _tracking_table(tracking: dict[str, Any], hil_period_s: float) -> dict[str, list]:
    hil, sim, tuned = tracking["hil"], tracking["sim"], tracking["sim_tuned_period"]
    rows = [[label, unit, hil[key], sim[key], hil[key] - sim[key], tuned[key]]
            for key, label, unit in TRACKING_ROWS]
    rows.append(["commands stepping beyond the slew limit", "periods",
                 hil["slew_limited_periods"], sim["slew_limited_periods"],
                 hil["slew_limited_periods"] - sim["slew_limited_periods"],
                 tuned["slew_limited_periods"]])
    for key, label in (("max_position_difference_mm", "max |position HIL - simulation|"),
                       ("max_position_difference_settled_mm",
                        "max |position HIL - simulation| after settling"),
                       ("final_position_difference_mm", "final |position HIL - simulation|")):
        rows.append([label, "mm", "", "", tracking[key], ""])
    return table(["quantity", "unit", f"HIL ({1e3 * hil_period_s:g} ms)",
                  f"simulation ({1e3 * hil_period_s:g} ms)", "HIL - simulation",
                  f"simulation at the tuned {1e3 * tracking['tuned_period_s']:g} ms"], rows)


def _link_table(link: dict[str, Any]) -> dict[str, list]:
    rows = [["frames sent by the PC (requests + corrupted)", "", link["frames_sent"]],
            ["corrupted frames sent (disarmed)", "", link["corrupted_sent"]],
            ["board: frames received good", "", link["board_frames_good"]],
            ["board: CRC errors (dropped, counted)", "", link["board_bad_crc"]],
            ["board: framing/length errors (dropped, counted)", "",
             link["board_bad_length"]],
            ["PC: frames received good", "", link["frames_received_good"]],
            ["PC: CRC errors", "", link["pc_bad_crc"]],
            ["PC: framing/length errors", "", link["pc_bad_length"]],
            ["requests unanswered (lost)", "", link["lost"]],
            ["late or duplicate replies", "", link["stale"]],
            ["round-trip time, median", "ms", link["rtt_median_ms"]],
            ["round-trip time, p99", "ms", link["rtt_p99_ms"]],
            ["round-trip time, max", "ms", link["rtt_max_ms"]],
            ["watchdog trips", "", link["watchdog_trips"]],
            ["gain hash: board (from wmr_gains.h) / PC's gains", "",
             f"{link['board_gain_hash']} / {link['expected_gain_hash']}"],
            ["handshake OK (protocol and gain hash)", "", link["handshake_ok"]]]
    return table(["quantity", "unit", "value"], rows)


def _summary(data: dict[str, Any]) -> list[str]:
    header, tr, link, loop = data["header"], data["tracking"], data["link"], data["loop"]
    worst = max(header["gains"], key=lambda g: g["rel_error"])
    failed = [k for k, ok in data["checks"].items() if not ok]
    return [
        f"- wmr_gains.h: gain hash {header['gain_hash']} (the tuned gains' "
        f"{header['tuned_gain_hash']}), SHA-256 {header['sha256'][:16]}..., compiles with "
        f"the firmware: {'yes' if header['compile']['ok'] else 'no'}; largest quantisation "
        f"error {1e6 * worst['rel_error']:.3g} ppm ({worst['name']})",
        f"- HIL (lockstep emulator, ideal loop with encoder feedback, "
        f"{1e3 * loop['hil_control_period_s']:g} ms, {loop['hil_duration_s']:g} s) vs "
        f"simulation: max position difference {tr['max_position_difference_mm']:.3g} mm "
        f"(tolerance {data['tolerance_mm']:g} mm; "
        f"{tr['max_position_difference_settled_mm']:.3g} mm after settling); "
        f"max error after {loop['rms_after_s']:g} s: "
        f"HIL {tr['hil']['max_error_mm']:.3g} mm, simulation {tr['sim']['max_error_mm']:.3g} "
        f"mm; peak torque: HIL {tr['hil']['peak_torque_Nm']:.3g} N m, simulation "
        f"{tr['sim']['peak_torque_Nm']:.3g} N m (simulated at the tuned "
        f"{1e3 * tr['tuned_period_s']:g} ms: {tr['sim_tuned_period']['peak_torque_Nm']:.3g} "
        f"N m)",
        f"- link: {link['frames_sent']} frames sent, {link['frames_received_good']} "
        f"received, {link['lost']} lost; {link['corrupted_sent']} corrupted frames dropped "
        f"and counted by the board ({link['board_bad_crc']} CRC, {link['board_bad_length']} "
        f"length); RTT median {link['rtt_median_ms']:.3g} ms, p99 {link['rtt_p99_ms']:.3g} "
        f"ms, max {link['rtt_max_ms']:.3g} ms; watchdog trips {link['watchdog_trips']}; "
        f"handshake {'OK' if link['handshake_ok'] else 'FAILED'}",
        "- deployment check: " + ("all checks passed" if not failed else
                                  "FAILED: " + "; ".join(CHECK_LABELS.get(k, k)
                                                         for k in failed)),
    ]


def section(view: RunView) -> dict[str, Any]:
    """The deployment check: header, gains, HIL vs simulation, link statistics.

    Parameters
    ----------
    view : RunView
        The run.

    Returns
    -------
    dict
        ``title``, ``anchor``, ``template``, ``summary`` and what the template prints:
        ``data`` (the stage's), ``excerpt``, ``gains``, ``limits``, ``tracking``, ``link``
        and ``checks`` tables.
    """
    data = view.data("deploy")
    if data is None:
        return missing_section(view, "deploy", TITLE)
    header = data["header"]
    checks = table(["check", "passed"], [[CHECK_LABELS.get(k, k.replace("_", " ")), v]
                                         for k, v in data["checks"].items()])
    return {"title": TITLE, "anchor": "deploy", "template": "run/deploy.html",
            "data": data, "excerpt": _excerpt(view, header["file"]),
            "gains": _gain_table(header), "limits": _limits_table(header),
            "tracking": _tracking_table(data["tracking"], data["loop"]["hil_control_period_s"]),
            "link": _link_table(data["link"]),
            "checks": checks, "summary": _summary(data)}
