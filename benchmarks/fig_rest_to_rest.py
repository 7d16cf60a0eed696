"""Wheel torques before and after issue 10 on studies/plan_tracking.toml, as a figure.

*Before*: the planned path timed at the map's cruise speed with ramps, no low-speed
heading blend (``heading_blend_speed_mps = 0``) and no arrival mode
(``arrival_position_tol_m = 0``). *After*: the time-optimal profile under the wheel
limits (``[reference.timing] method = "optimal"``, feed-forward within 70 % of +-20 N m
over the box), with the blend and arrival mode at their defaults. Neither saturates its
torques (``wheel_torque_limit_Nm = 0``), so the figure shows what the law demands; its
torque axis is linear within +-20 N m and logarithmic beyond.

Writes ``FOLDER/rest_to_rest_torques.png`` and prints the peak torques, overall and after
the first second, the arrival time and the largest tracking error.

    python benchmarks/fig_rest_to_rest.py FOLDER
"""

from __future__ import annotations

import argparse
import copy
from pathlib import Path

import numpy as np

from wmr_opt.config import load_toml
from wmr_opt.sim.scenario import Scenario, scenario_from_dict

STUDIES = Path(__file__).resolve().parents[1] / "studies"


def variants() -> dict[str, Scenario]:
    """The scenario before and after issue 10."""
    doc = load_toml(STUDIES / "plan_tracking.toml", "scenario")
    doc.setdefault("controller", {})["wheel_torque_limit_Nm"] = 0.0  # what the law demands
    before = copy.deepcopy(doc)
    before["reference"]["timing"] = {"method": "cruise"}
    before.setdefault("controller", {}).update(heading_blend_speed_mps=0.0,
                                               arrival_position_tol_m=0.0)
    after = copy.deepcopy(doc)
    after["reference"]["timing"] = {"method": "optimal", "wheel_torque_limit_Nm": 20.0}
    return {"before (cruise, no blend, no arrival)": scenario_from_dict(before, STUDIES),
            "after (optimal, blend, arrival)": scenario_from_dict(after, STUDIES)}


def main() -> None:
    """Simulate both variants, print their peaks and draw their torques against time."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="folder of the figure")
    args = parser.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = {name: sc.run(record=True) for name, sc in variants().items()}
    peak = max(np.abs(np.asarray(r.trace.channels[k])).max()
               for r in runs.values() for k in ("tau1_Nm", "tau2_Nm"))
    fig, axes = plt.subplots(len(runs), 1, figsize=(9, 7), sharex=True)
    for ax, (name, run) in zip(axes, runs.items(), strict=True):
        t = np.asarray(run.trace.t_s)
        tau = np.column_stack([np.asarray(run.trace.channels[k])[:, 0]
                               for k in ("tau1_Nm", "tau2_Nm")])
        late = t >= 1.0
        m = run.metrics
        print(f"{name}: peak |tau| {np.abs(tau).max():.2f} N m (after 1 s "
              f"{np.abs(tau[late]).max():.2f} N m), max error "
              f"{np.asarray(run.trace.channels['error_m']).max() * 1000:.3f} mm, arrived at "
              f"{m['arrived_at_s'][0]:.2f} s, torque variation "
              f"{m['torque_variation_Nm_per_s'][0]:.1f} N m/s")
        ax.plot(t, tau[:, 0], color="tab:red", lw=0.8, label=r"$\tau_R$ (right)")
        ax.plot(t, tau[:, 1], color="tab:green", lw=0.8, label=r"$\tau_L$ (left)")
        for sign in (1.0, -1.0):
            ax.axhline(sign * 20.0, color="k", ls="--", lw=0.8,
                       label="±20 N m wheel limit" if sign > 0 else None)
        ax.set_yscale("symlog", linthresh=20.0)  # linear within the limit, log beyond
        ax.set_ylim(-1.5 * peak, 1.5 * peak)
        ax.set_ylabel("wheel torque [N m] (symlog)")
        ax.set_title(f"{name}: peak {np.abs(tau).max():.1f} N m")
        ax.legend(loc="upper right", fontsize=8, ncol=3)
    axes[-1].set_xlabel("time t [s]")
    fig.suptitle("studies/plan_tracking.toml: demanded wheel torques before and after "
                 "issue 10")
    fig.tight_layout()
    args.folder.mkdir(parents=True, exist_ok=True)
    out = args.folder / "rest_to_rest_torques.png"
    fig.savefig(out, dpi=150)
    plt.close(fig)
    print(f"figure: {out}")


if __name__ == "__main__":
    main()
