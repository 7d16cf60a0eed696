"""The camera loop of a batch run: its settings, frame schedule and kernel arguments.

:class:`CameraLoop` gathers what the camera kernel (:mod:`.camera_kernel`) needs beyond
the ideal loop: the measurement model, the estimator, the camera's noise over the floor and
the nominal wheel geometry the encoders are read with. :func:`frame_schedule` lays the
frames on the kernel's ticks (control periods): exposure ``round(t_k / T)`` and arrival
``exposure + round(latency / T)``, ``T`` the control period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wmr_opt.control.estimator import EstimatorConfig, encoder_speed_variances
from wmr_opt.errors import SimulationError
from wmr_opt.sim.camera_kernel import OPTION_NAMES
from wmr_opt.sim.measurement import MeasurementModel, NoiseGrid

#: Floors of the EKF's assumed camera noise: a noiseless camera still gives a proper filter.
_MIN_POSITION_STD_M = 1e-5
_MIN_HEADING_STD_RAD = 1e-4
#: Floor of the assumed position noise when the EKF fuses late frames through clones: their
#: covariances after a frame are differences of the prior's size that leave one of the
#: camera's; below about 0.03 mm that cancellation makes the gains go astray
#: (docs/camera_loop.md, "Where the clones need a floor").
_MIN_CLONE_POSITION_STD_M = 1e-4


@dataclass(frozen=True)
class CameraLoop:
    """What a batch run needs to simulate the camera loop.

    Attributes
    ----------
    measurement : MeasurementModel
        Camera rate, latency, noise, losses and encoders.
    estimator : EstimatorConfig
        The estimator the law sees.
    grid : NoiseGrid
        The camera's position noise over the floor.
    r_hat_m, b_hat_m : float
        Nominal wheel radius and half-track the encoder speeds are computed with [m].
    """

    measurement: MeasurementModel
    estimator: EstimatorConfig
    grid: NoiseGrid
    r_hat_m: float
    b_hat_m: float

    def description(self) -> dict[str, object]:
        """The loop in a few JSON-ready fields (for reports and verification records)."""
        m, e = self.measurement, self.estimator
        return {"camera_rate_hz": m.camera_rate_hz, "latency_s": m.latency_s,
                "position_noise_mm": m.position_noise_mm,
                "position_noise_rms_mm": self.grid.typical_std_m() * 1e3,
                "noise_map_in_view": self.grid.in_view,
                "heading_noise_deg": m.heading_noise_deg,
                "frame_drop_probability": m.frame_drop_probability,
                "encoder_counts_per_rev": m.encoder_counts_per_rev,
                "estimator": e.kind, "predict": e.predict}


@dataclass(frozen=True)
class FrameSchedule:
    """Frames on the kernel's ticks.

    Attributes
    ----------
    table : numpy.ndarray
        Shape ``(K, 3)``: per tick, the index of the frame exposed (-1: none), of the frame
        arriving (-1: none) and the arriving frame's exposure tick.
    frame_slots : int
        Frames in flight at most, plus one (the ring of frames).
    tick_slots : int
        Ticks the replay may reach back, plus two (the ring of tick inputs).
    latency_ticks : int
        The latency in ticks.
    """

    table: np.ndarray
    frame_slots: int
    tick_slots: int
    latency_ticks: int


def frame_schedule(n_periods: int, control_period_s: float, camera_rate_hz: float,
                   latency_s: float, filter_ticks: int = 1) -> FrameSchedule:
    """Exposure and arrival ticks of the frames of a run.

    Parameters
    ----------
    n_periods : int
        Control periods of the run.
    control_period_s : float
        The tick [s].
    camera_rate_hz : float
        Frames per second (at most one per tick).
    latency_s : float
        Exposure to torque [s], rounded to the tick.
    filter_ticks : int
        The EKF's filter period in ticks (its encoder update reaches that far back).
    """
    ticks_per_frame = 1.0 / (camera_rate_hz * control_period_s)
    if ticks_per_frame < 1.0 - 1e-9:
        raise SimulationError(
            f"measurement.camera_rate_hz = {camera_rate_hz:g} Hz is faster than the control "
            f"rate 1 / controller.control_period_s = {1.0 / control_period_s:g} Hz: the law "
            f"can take at most one frame per control period")
    lat = int(round(latency_s / control_period_s))
    n_frames = int(math.floor((n_periods - 1) / ticks_per_frame + 1e-9)) + 1
    exposure = np.round(np.arange(n_frames) * ticks_per_frame).astype(np.int64)
    exposure = exposure[exposure < n_periods]
    table = np.full((n_periods, 3), -1.0)
    table[exposure, 0] = np.arange(len(exposure))
    arrival = exposure + lat
    ok = arrival < n_periods
    table[arrival[ok], 1] = np.arange(len(exposure))[ok]
    table[arrival[ok], 2] = exposure[ok]
    in_flight = np.searchsorted(exposure, arrival, side="right") - np.arange(len(exposure))
    gaps = np.diff(exposure) if len(exposure) > 1 else np.array([1])
    return FrameSchedule(np.ascontiguousarray(table), int(in_flight.max()) + 1,
                         int(gaps.max()) + lat + 2 + filter_ticks, lat)


def filter_ticks(estimator: EstimatorConfig, control_period_s: float) -> int:
    """The EKF's filter period in control periods (at least 1)."""
    return max(1, int(round(estimator.ekf_period_s / control_period_s)))


def camera_options(loop: CameraLoop, schedule: FrameSchedule, control_period_s: float,
                   rms_after_s: float, error_bound_m: float) -> np.ndarray:
    """The camera kernel's shared options, in :data:`OPTION_NAMES` order."""
    m, e = loop.measurement, loop.estimator
    pos_std = (e.camera_position_std_mm * 1e-3 if e.camera_position_std_mm > 0
               else loop.grid.typical_std_m())
    head_std = (math.radians(e.camera_heading_std_deg) if e.camera_heading_std_deg > 0
                else m.heading_noise_rad)
    clones = e.kind == "ekf" and e.predict and schedule.latency_ticks > 0
    pos_std = max(pos_std, _MIN_CLONE_POSITION_STD_M if clones else _MIN_POSITION_STD_M)
    head_std = max(head_std, _MIN_HEADING_STD_RAD)
    ticks = filter_ticks(e, control_period_s)
    if m.encoder_counts_per_rev > 0:
        enc_v, enc_w = encoder_speed_variances(m.encoder_counts_per_rev, loop.r_hat_m,
                                               loop.b_hat_m, ticks * control_period_s)
    else:
        enc_v = enc_w = 1.0
    values = {
        "dt_s": control_period_s, "rms_after_s": rms_after_s, "error_bound_m": error_bound_m,
        "t0_s": 0.0, "kind": float(e.code),
        # the EKF has nothing to predict over without latency: it fuses each frame now
        "predict": float(e.predict and not (e.kind == "ekf" and schedule.latency_ticks == 0)),
        "counts_per_rev": float(m.encoder_counts_per_rev),
        "drop_probability": m.frame_drop_probability, "heading_std_rad": m.heading_noise_rad,
        "seed": float(m.seed), "r_hat_m": loop.r_hat_m, "b_hat_m": loop.b_hat_m,
        "ekf_pos_var_m2": pos_std ** 2, "ekf_head_var_rad2": head_std ** 2,
        "accel_noise": e.accel_noise_mps2, "yaw_accel_noise": e.yaw_accel_noise_radps2,
        "prior_v_mps": e.initial_speed_std_mps, "prior_w_radps": e.initial_yaw_rate_std_radps,
        "enc_var_v": enc_v, "enc_var_w": enc_w,
        **dict(zip(("grid_x0_m", "grid_y0_m", "grid_dx_m", "grid_dy_m", "grid_nx", "grid_ny"),
                   loop.grid.header(), strict=True)),
        "frame_slots": float(schedule.frame_slots), "tick_slots": float(schedule.tick_slots),
        "filter_period": float(ticks),
    }
    return np.array([values[name] for name in OPTION_NAMES], dtype=float)
