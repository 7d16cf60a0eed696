"""Vectorised fixed-step closed-loop simulation of N robots at once.

The controller is sampled with a zero-order hold every ``control_period_s``; the plant is
integrated with classical RK4 at ``step_s``, which must divide the control period. Every
sample has its own plant parameters, constant and sinusoidal disturbance, controller
parameters and initial state (batch dimension first). ``N = 1`` and ``N = 10 000`` run
through the same code; memory does not grow with the duration unless ``record=True``.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from wmr_opt.control.smc import CONTROLLER_PARAM_NAMES, REFERENCE_NAMES
from wmr_opt.errors import SimulationError
from wmr_opt.model.params import PlantBatch
from wmr_opt.sim import camera_kernel as cam
from wmr_opt.sim import kernel as kern
from wmr_opt.sim.accumulators import SIGNAL_NAMES, updated
from wmr_opt.sim.camera import CameraLoop, camera_options, filter_ticks, frame_schedule
from wmr_opt.sim.camera_reference import run_camera_reference
from wmr_opt.sim.metrics import finalize
from wmr_opt.trajectory import ReferenceSample, Trajectory

logger = logging.getLogger(__name__)

BACKENDS = ("auto", "c", "numpy")


@dataclass(frozen=True)
class Trace:
    """Time histories of a run, recorded at every control instant.

    Attributes
    ----------
    t_s : numpy.ndarray
        Control instants, shape ``(K,)`` [s].
    channels : dict of str to numpy.ndarray
        :data:`wmr_opt.sim.kernel.TRACE_NAMES` -> arrays of shape ``(K, N)`` (units in the
        names; ``tau*`` are the applied wheel torques held over the following period).
    reference : ReferenceSample
        The reference at ``t_s``.
    """

    t_s: np.ndarray
    channels: dict[str, np.ndarray]
    reference: ReferenceSample


@dataclass(frozen=True)
class BatchResult:
    """Outcome of :func:`simulate_batch`.

    Attributes
    ----------
    metrics : dict of str to numpy.ndarray
        :data:`wmr_opt.sim.metrics.METRIC_NAMES` -> arrays of shape ``(N,)``.
    final_state : numpy.ndarray
        Shape ``(N, 5)``: state at the end (or at divergence) [m, m, rad, m/s, rad/s].
    elapsed_s : float
        Wall-clock time spent simulating [s] (excludes building and compiling the kernel).
    backend : str
        ``"c"`` or ``"numpy"``.
    trace : Trace or None
        Time histories, when recorded.
    """

    metrics: dict[str, np.ndarray]
    final_state: np.ndarray
    elapsed_s: float
    backend: str
    trace: Trace | None = None

    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(self.final_state.shape[0])


@dataclass(frozen=True)
class RunSettings:
    """What every sample of a batch run shares.

    Attributes
    ----------
    duration_s : float
        Simulated time [s].
    step_s : float
        RK4 step of the plant [s]; must divide ``control_period_s``.
    control_period_s : float
        Zero-order-hold period of the controller [s].
    rms_after_s : float
        Start of the window for the RMS and maximum error [s].
    error_bound_m : float
        A sample whose position error exceeds this [m] is marked diverged and stopped.
    accel_estimate : str
        Acceleration estimate inside ``Psi''`` (see :class:`~wmr_opt.control.SMCConfig`).
    disturbance_frequency_hz : float
        Frequency f of the sinusoidal disturbance [Hz].
    camera : CameraLoop or None
        The camera loop (:mod:`wmr_opt.sim.camera`); None, or a camera rate of 0, for the
        ideal loop (the law sees the true state every control period).
    """

    duration_s: float = 20.0
    step_s: float = 1e-3
    control_period_s: float = 1e-3
    rms_after_s: float = 5.0
    error_bound_m: float = 5.0
    accel_estimate: str = "nominal"
    disturbance_frequency_hz: float = 0.0
    camera: CameraLoop | None = None

    @property
    def camera_loop(self) -> bool:
        """True when the run simulates the camera loop."""
        return self.camera is not None and self.camera.measurement.camera


@dataclass(frozen=True)
class BatchInputs:
    """The per-sample inputs of a batch run (batch dimension first).

    Attributes
    ----------
    plants : PlantBatch
        True plant parameters ``(N, 5)`` and constant disturbances ``(N, 2)`` [N m].
    controller_params : numpy.ndarray
        Shape ``(N, 19)`` or ``(19,)``: see
        :data:`wmr_opt.control.smc.CONTROLLER_PARAM_NAMES` and
        :meth:`wmr_opt.control.smc.SMCConfig.parameter_vector`.
    initial_state : numpy.ndarray
        Shape ``(N, 5)`` or ``(5,)``: ``[x_m, y_m, phi_rad, v_mps, w_radps]``.
    disturbance_amplitude_Nm : numpy.ndarray or None
        Shape ``(N, 2)`` or ``(2,)``: amplitude of ``a sin(2 pi f t)`` added to the constant
        disturbance [N m]; None for none.
    noise_seed : numpy.ndarray or None
        Shape ``(N,)``: each sample's seed of the measurement noise (integers below 2^53),
        combined with ``[measurement] seed``; None: the sample's index.
    """

    plants: PlantBatch
    controller_params: np.ndarray
    initial_state: np.ndarray
    disturbance_amplitude_Nm: np.ndarray | None = None
    noise_seed: np.ndarray | None = None


@dataclass(frozen=True)
class _KernelArrays:
    """Everything the kernel reads, as C-contiguous float64 arrays."""

    n_periods: int
    n_sub: int
    step_s: float
    table: np.ndarray
    wave: np.ndarray
    params: np.ndarray
    dconst: np.ndarray
    damp: np.ndarray
    cpar: np.ndarray
    q0: np.ndarray
    opts: np.ndarray
    camera: _CameraArrays | None = None


@dataclass(frozen=True)
class _CameraArrays:
    """What the camera kernel reads beyond the ideal loop's arrays."""

    seeds: np.ndarray
    schedule: np.ndarray
    grid: np.ndarray
    work_rows: int


def _broadcast(name: str, value: np.ndarray | None, n: int, width: int,
               default: float = 0.0) -> np.ndarray:
    if value is None:
        return np.broadcast_to(np.full(width, default), (n, width))
    arr = np.asarray(value, dtype=float)
    shared = arr.ndim == 1
    if shared:  # one row for every sample: a read-only view of a copy, no N x width array
        arr = np.broadcast_to(np.array(arr, copy=True), (n, arr.shape[0]))
    if arr.shape != (n, width):
        raise SimulationError(f"{name}: expected shape ({n}, {width}) or ({width},), "
                              f"got {np.shape(value)}")
    if not np.all(np.isfinite(arr[:1] if shared else arr)):
        raise SimulationError(f"{name}: expected finite values")
    return arr if shared else np.array(arr, order="C", copy=True)  # never alias the caller


def substeps(control_period_s: float, step_s: float) -> int:
    """Number of RK4 steps per control period; raises if ``step_s`` does not divide it."""
    if not (step_s > 0 and control_period_s > 0):
        raise SimulationError("step_s and control_period_s must be > 0")
    ratio = control_period_s / step_s
    n_sub = round(ratio)
    if n_sub < 1 or abs(ratio - n_sub) > 1e-9 * max(1.0, ratio):
        raise SimulationError(f"step_s = {step_s} s does not divide control_period_s = "
                              f"{control_period_s} s")
    return int(n_sub)


def reference_table(trajectory: Trajectory, t_s: np.ndarray) -> tuple[np.ndarray,
                                                                       ReferenceSample]:
    """The reference at ``t_s`` as the kernel's table and as a sample.

    Parameters
    ----------
    trajectory : Trajectory
        The reference.
    t_s : numpy.ndarray
        Control instants, shape ``(K,)`` [s].

    Returns
    -------
    table : numpy.ndarray
        Shape ``(K, 12)``, columns :data:`wmr_opt.control.smc.REFERENCE_NAMES`: ``x_r``,
        ``y_r`` with 1st-3rd derivatives [m, m/s, m/s^2, m/s^3], ``phi_r`` with 1st-2nd
        [rad, rad/s, rad/s^2], and 1 where the reference holds its position
        (:meth:`~wmr_opt.trajectory.Trajectory.holds`: from ``t_s >= duration_s`` on,
        and during a turn on the spot between legs until the next leg is under way),
        else 0.
    ref : ReferenceSample
        The reference at ``t_s``.
    """
    ref = trajectory.evaluate(t_s)
    stopped = trajectory.holds(np.asarray(t_s, dtype=float)).astype(float)
    table = np.concatenate([ref.x.T, ref.y.T, ref.phi[:3].T, stopped[:, None]], axis=1)
    return np.ascontiguousarray(table), ref


def simulate_batch(
    trajectory: Trajectory,
    inputs: BatchInputs,
    settings: RunSettings,
    *,
    record: bool = False,
    backend: str = "auto",
    threads: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    block: int | None = None,
) -> BatchResult:
    """Simulate N closed loops in one vectorised run.

    Parameters
    ----------
    trajectory : Trajectory
        The reference (the same for all samples).
    inputs : BatchInputs
        Plants, controller parameters, initial states and disturbance amplitudes per
        sample.
    settings : RunSettings
        Duration, steps, metric window and options shared by all samples.
    record : bool
        Keep time histories (memory grows as ``K x N x 16`` doubles).
    backend : {"auto", "c", "numpy"}
        ``"auto"`` uses the compiled C kernel where a C compiler exists. ``"numpy"`` runs
        the NumPy twin of the ideal loop, or the NumPy reference of the camera loop
        (:mod:`.camera_reference`: for reading and testing; about 450 times slower than
        the kernel at 64 samples).
    threads : int, optional
        Threads for the C backend (default: CPU count, at most one per 64 samples).
    progress : callable, optional
        Called as ``progress(done, total)`` in control periods (the C backend reports
        each finished block, as the share of the samples done).
    block : int, optional
        Samples per block of the C kernel (a multiple of 8; default
        :func:`block_samples`). Results do not depend on it, nor on ``threads``.

    Returns
    -------
    BatchResult
        Per-sample metrics, final states, timing and (optionally) the trace.
    """
    if backend not in BACKENDS:
        raise SimulationError(f"backend: expected one of {BACKENDS}, got {backend!r}")
    arrays, ref, t_ctrl = _prepare(trajectory, inputs, settings, record)
    variant = kernel_variant(arrays.cpar, arrays.table)
    kernel = None
    if arrays.camera is not None and backend in ("auto", "c"):
        kernel = cam.compiled_camera_kernel(settings.accel_estimate, *variant)
        if kernel is None and backend == "c":
            raise SimulationError("backend 'c' asked for, but no C compiler could build the "
                                  "camera kernel (see the log); use backend='numpy'")
    elif arrays.camera is None and backend in ("auto", "c"):
        kernel = kern.compiled_kernel(settings.accel_estimate, kern.ACCUMULATORS, *variant)
        if kernel is None and backend == "c":
            raise SimulationError("backend 'c' asked for, but no C compiler could build the "
                                  "kernel (see the log); use backend='numpy'")
    start = time.perf_counter()
    if kernel is not None:
        used = "c"
        metrics, q_end, trace_arr = _run_c(kernel, arrays, record, threads, block, progress,
                                           settings.control_period_s)
    else:
        used = "numpy"
        run = _run_numpy if arrays.camera is None else run_camera_reference
        acc, q_end, trace_arr = run(settings.accel_estimate, arrays, record, progress, variant)
        metrics = finalize(acc, settings.control_period_s)
    elapsed = time.perf_counter() - start
    trace = None
    if record:
        channels = {name: trace_arr[:, j, :] for j, name in enumerate(kern.TRACE_NAMES)}
        trace = Trace(t_ctrl, channels, ref)
    logger.info("simulated %d samples x %d steps in %.3f s (%s)", len(inputs.plants),
                arrays.n_periods * arrays.n_sub, elapsed, used)
    return BatchResult(metrics, q_end, elapsed, used, trace)


def law_variant(controller_params: np.ndarray, table: np.ndarray) -> tuple[bool, bool]:
    """Which parts of the law a batch needs: ``(blend, arrival)``.

    The heading blend where a sample has ``heading_blend_speed_mps > 0``; the arrival mode
    where a sample has ``arrival_position_tol_m > 0`` and the reference stops within the
    run. A batch that needs neither runs today's law, operation for operation.

    Parameters
    ----------
    controller_params : numpy.ndarray
        Shape ``(N, len(CONTROLLER_PARAM_NAMES))``.
    table : numpy.ndarray
        The reference table, shape ``(K, len(REFERENCE_NAMES))``.

    Returns
    -------
    tuple of bool
        ``(blend, arrival)``.
    """
    cp = np.atleast_2d(controller_params)
    blend = bool(np.any(cp[:, CONTROLLER_PARAM_NAMES.index("heading_blend_speed_mps")] > 0))
    arrival = bool(np.any(cp[:, CONTROLLER_PARAM_NAMES.index("arrival_position_tol_m")] > 0)
                   and np.any(table[:, REFERENCE_NAMES.index("ref_stopped")] > 0.5))
    return blend, arrival


def kernel_variant(controller_params: np.ndarray, table: np.ndarray
                   ) -> tuple[bool, bool, bool]:
    """The law variant a batch's kernel runs: ``(blend, arrival, blend_always)``.

    :func:`law_variant`, and whether every sample has the blend on
    (``heading_blend_speed_mps > 0``, the usual case): the law then leaves out the unblended
    heading its per-sample select would discard
    (:func:`~wmr_opt.control.smc.control_law`), the same formulas in fewer operations.

    Parameters
    ----------
    controller_params : numpy.ndarray
        Shape ``(N, len(CONTROLLER_PARAM_NAMES))``.
    table : numpy.ndarray
        The reference table, shape ``(K, len(REFERENCE_NAMES))``.

    Returns
    -------
    tuple of bool
        ``(blend, arrival, blend_always)``.
    """
    blend, arrival = law_variant(controller_params, table)
    cp = np.atleast_2d(controller_params)
    always = blend and bool(np.all(
        cp[:, CONTROLLER_PARAM_NAMES.index("heading_blend_speed_mps")] > 0))
    return blend, arrival, always


def precompile(trajectory: Trajectory, controller_params: np.ndarray,
               settings: RunSettings) -> None:
    """Build (or load) the kernel a batch of these inputs will run, ahead of the batch.

    The law variant is chosen as :func:`simulate_batch` chooses it, so processes started
    afterwards find the kernel in the cache instead of each compiling it.
    """
    n_periods = max(1, int(round(settings.duration_s / settings.control_period_s)))
    table, _ = reference_table(trajectory, np.arange(n_periods) * settings.control_period_s)
    variant = kernel_variant(controller_params, table)
    if settings.camera_loop:
        cam.compiled_camera_kernel(settings.accel_estimate, *variant)
    else:
        kern.compiled_kernel(settings.accel_estimate, kern.ACCUMULATORS, *variant)


def available_memory_bytes() -> int:
    """Memory this process may still use [bytes]: the machine's available physical memory."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    import os

    return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))


def work_size_bytes(n_periods: int, n_sub: int, n_samples: int, record: bool) -> int:
    """Memory a run allocates [bytes]: reference table, disturbance wave, state and trace."""
    per_step = 3 * 8 * n_periods * n_sub + 8 * kern.N_REF * n_periods
    per_sample = 8 * (5 + 2 + 2 + kern.N_CPAR + 5 + 2 + len(kern.ACC_NAMES)) * n_samples
    trace = 8 * len(kern.TRACE_NAMES) * n_periods * n_samples if record else 0
    return per_step + per_sample + trace


def check_work_size(n_periods: int, n_sub: int, n_samples: int, record: bool) -> None:
    """Raise one clear :class:`SimulationError` when a run would not fit in memory."""
    need = work_size_bytes(n_periods, n_sub, n_samples, record)
    have = available_memory_bytes()
    if need > 0.8 * have:
        raise SimulationError(
            f"the run needs {need / 2**30:.3g} GiB ({n_periods} control periods x {n_sub} "
            f"steps x {n_samples} samples{', recorded' if record else ''}), more than the "
            f"{have / 2**30:.3g} GiB available: shorten simulation.duration_s, lengthen "
            f"simulation.step_s or use fewer samples")


def _prepare(trajectory: Trajectory, inputs: BatchInputs, settings: RunSettings,
             record: bool = False) -> tuple[_KernelArrays, ReferenceSample, np.ndarray]:
    """Check the inputs and lay them out for the kernel."""
    n = len(inputs.plants)
    if n < 1:
        raise SimulationError("plants: expected at least one sample")
    n_sub = substeps(settings.control_period_s, settings.step_s)
    duration_s = settings.duration_s
    if not (duration_s > 0 and math.isfinite(duration_s)):
        raise SimulationError(f"duration_s: expected a positive finite time, got {duration_s}")
    n_periods = int(round(duration_s / settings.control_period_s))
    check_work_size(n_periods, n_sub, n, record)
    plants = inputs.plants
    t_ctrl = np.arange(n_periods) * settings.control_period_s
    table, ref = reference_table(trajectory, t_ctrl)
    t_stage = (t_ctrl[:, None, None] + settings.step_s * (np.arange(n_sub)[None, :, None]
               + np.array([0.0, 0.5, 1.0])[None, None, :]))
    wave = np.ascontiguousarray(
        np.sin(2 * math.pi * settings.disturbance_frequency_hz * t_stage).reshape(-1, 3))
    arrays = _KernelArrays(
        n_periods=n_periods, n_sub=n_sub, step_s=settings.step_s, table=table, wave=wave,
        params=_broadcast("plants.params", plants.params, n, 5),
        dconst=_broadcast("plants.disturbance_Nm", plants.disturbance_Nm, n, 2),
        damp=_broadcast("disturbance_amplitude_Nm", inputs.disturbance_amplitude_Nm, n, 2),
        cpar=_broadcast("controller_params", inputs.controller_params, n,
                        len(CONTROLLER_PARAM_NAMES)),
        q0=_broadcast("initial_state", inputs.initial_state, n, 5),
        opts=np.array([settings.control_period_s, settings.rms_after_s,
                       settings.error_bound_m, 0.0]),
        camera=None)
    if settings.camera_loop:
        arrays = _with_camera(arrays, inputs, settings, n)
    return arrays, ref, t_ctrl


def _with_camera(arrays: _KernelArrays, inputs: BatchInputs, settings: RunSettings,
                 n: int) -> _KernelArrays:
    """The kernel arrays with the camera loop's schedule, options, grid and seeds."""
    import dataclasses

    loop = settings.camera
    schedule = frame_schedule(arrays.n_periods, settings.control_period_s,
                              loop.measurement.camera_rate_hz, loop.measurement.latency_s,
                              filter_ticks(loop.estimator, settings.control_period_s))
    if inputs.noise_seed is None:
        seeds = np.arange(n, dtype=float)
    else:
        seeds = np.asarray(inputs.noise_seed, dtype=float).reshape(-1)
        if seeds.shape != (n,) or not np.all((seeds >= 0) & (seeds < 2.0**53)
                                             & (seeds == np.floor(seeds))):
            raise SimulationError(f"noise_seed: expected {n} integers in [0, 2^53), got "
                                  f"shape {np.shape(inputs.noise_seed)}")
    extra = _CameraArrays(seeds=np.ascontiguousarray(seeds), schedule=schedule.table,
                          grid=np.ascontiguousarray(loop.grid.factors_m, dtype=float),
                          work_rows=cam.work_rows(schedule.frame_slots, schedule.tick_slots))
    opts = camera_options(loop, schedule, settings.control_period_s, settings.rms_after_s,
                          settings.error_bound_m)
    return dataclasses.replace(arrays, opts=opts, camera=extra)


#: Largest working set of one block of the C kernel [bytes]: about half the L2 cache of a
#: core, so a block's state stays in cache over its whole time loop.
BLOCK_BYTES = 1 << 20
#: Samples per block, unless ``BLOCK_BYTES`` allows fewer: 8 SIMD vectors. A block's rows
#: are then 512 bytes long; the ideal loop's state (about 70 rows, 35 KB) stays in the L1
#: cache and the camera loop's (about 570 rows, 290 KB) in L2. Kernel time per sample on
#: a 2-core Xeon VM (48 KB L1d, 2 MB L2; 20 s; best of 2): the ideal loop 0.359 ms at 64
#: samples, 0.37-0.39 ms at 40-152 and the old 1 MB blocks (1896), 0.44-0.49 ms at 256-1024
#: (rows of 2-8 KB, a power of two: their cache sets collide); the camera loop 0.554 ms at
#: 64, 0.563-0.585 at 40-104 and the old 1 MB blocks (224), 0.69 ms at 256.
BLOCK = 64


def block_samples(arrays: _KernelArrays) -> int:
    """Samples per block of the C kernel: :data:`BLOCK`, fewer if ``BLOCK_BYTES`` says so.

    The kernel runs each block's whole time loop before the next block, so the cost per
    sample does not grow with the batch (the state of all samples no longer streams
    through memory at every step). Always a multiple of the SIMD width.
    """
    rows = (5 + len(kern.U_ROWS) + len(kern.ACC_NAMES) + arrays.cpar.shape[1] + 5 + 2 + 2)
    if arrays.camera is not None:
        rows += arrays.camera.work_rows + 1
    block = (BLOCK_BYTES // (8 * rows)) // kern.LANES * kern.LANES
    return int(min(BLOCK, max(kern.LANES, block)))


def _run_c(kernel: kern.CompiledKernel, arrays: _KernelArrays, record: bool,
           threads: int | None, block: int | None = None,
           progress: Callable[[int, int], None] | None = None,
           control_period_s: float = 1e-3
           ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray | None]:
    """Run every block; the metrics are finalised per block (memory O(block) beyond them)."""
    import os
    import threading

    a = arrays
    n = a.q0.shape[0]
    auto_block = block is None
    if auto_block:
        block = block_samples(a)
    if block < 1 or block % kern.LANES:
        raise SimulationError(f"block: expected a positive multiple of {kern.LANES} samples, "
                              f"got {block}")
    if threads is None:
        threads = os.cpu_count() or 1
    threads = max(1, min(threads, -(-n // kern.LANES)))
    if auto_block:  # at least one block per thread
        block = min(block, -(-n // (threads * kern.LANES)) * kern.LANES)
    # blocks on whole vectors, so a sample's lane does not depend on block or thread count
    edges = [(lo, min(lo + block, n)) for lo in range(0, n, block)]
    threads = min(threads, len(edges))
    metrics_all: dict[str, np.ndarray] = {}
    q_all = np.empty((n, 5))
    trace_all = np.empty((a.n_periods, len(kern.TRACE_NAMES), n)) if record else None
    done = [0]
    lock = threading.Lock()

    def run_block(lo: int, hi: int) -> None:
        acc = _run_block(kernel, a, lo, hi, q_all, trace_all)
        for name, values in finalize(acc, control_period_s).items():
            with lock:
                if name not in metrics_all:
                    metrics_all[name] = np.empty(n, dtype=values.dtype)
            metrics_all[name][lo:hi] = values
        if progress is not None:
            with lock:
                done[0] += hi - lo
                progress(a.n_periods * done[0] // n, a.n_periods)

    if threads == 1:
        for lo, hi in edges:
            run_block(lo, hi)
    else:
        with ThreadPoolExecutor(max_workers=threads) as pool:  # ctypes releases the GIL
            list(pool.map(lambda e: run_block(*e), edges))
    return metrics_all, q_all, trace_all


def _run_block(kernel: kern.CompiledKernel, a: _KernelArrays, lo: int, hi: int,
               q_all: np.ndarray, trace_all: np.ndarray | None) -> np.ndarray:
    """Run samples ``lo:hi`` through the whole time loop; their accumulators.

    Final states and the trace are written in place.
    """
    m = hi - lo
    # Pad to whole SIMD vectors and align: every sample then runs through the same vector
    # code, so its result does not depend on its position in the batch.
    mp = -(-m // kern.LANES) * kern.LANES
    idx = np.minimum(np.arange(lo, lo + mp), hi - 1)
    soa = {name: kern.aligned_copy(arr[idx].T) for name, arr in
           (("pl", a.params), ("dc", a.dconst), ("da", a.damp), ("cp", a.cpar), ("q", a.q0))}
    u = kern.aligned_copy(np.zeros((len(kern.U_ROWS), mp)))
    acc = kern.aligned_copy(kern.initial_accumulators(mp))
    tr = kern.aligned_copy(np.empty((a.n_periods, len(kern.TRACE_NAMES), mp))) \
        if trace_all is not None else None
    ptr = kern.as_pointer
    args = [mp, a.n_periods, a.n_sub, a.step_s, ptr(a.table), ptr(a.wave), ptr(soa["pl"]),
            ptr(soa["dc"]), ptr(soa["da"]), ptr(soa["cp"]), ptr(soa["q"]), ptr(u),
            ptr(acc), ptr(a.opts), ptr(tr) if tr is not None else None]
    if a.camera is not None:
        c = a.camera
        seeds = kern.aligned_copy(c.seeds[idx])
        work = kern.aligned_copy(np.zeros((c.work_rows, mp)))
        args += [ptr(seeds), ptr(c.schedule), ptr(c.grid), ptr(work)]
    kernel(*args)
    q_all[lo:hi] = soa["q"][:, :m].T
    if trace_all is not None:
        trace_all[:, :, lo:hi] = tr[:, :, :m]
    return acc[:, :m]


def _run_numpy(accel_estimate: str, arrays: _KernelArrays, record: bool,
               progress: Callable | None,
               variant: tuple[bool, bool, bool] = (True, True, False)
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    a = arrays
    n_periods, n_sub, step_s, table, wave = a.n_periods, a.n_sub, a.step_s, a.table, a.wave
    params, dconst, damp, cpar, q0, opts = a.params, a.dconst, a.damp, a.cpar, a.q0, a.opts
    law, step = kern.numpy_functions(accel_estimate, *variant)
    n = q0.shape[0]
    dt, rms_after, bound, t0 = opts
    q = [q0[:, j].copy() for j in range(5)]
    pl = [params[:, j] for j in range(5)]
    cp = [cpar[:, j] for j in range(cpar.shape[1])]
    update = kern.numpy_accumulator_update()
    A = dict(zip(kern.ACC_NAMES, kern.initial_accumulators(n), strict=True))
    rows = [kern.ACC_NAMES[j] for j in updated(kern.ACCUMULATORS)]
    tr = np.empty((n_periods, len(kern.TRACE_NAMES), n)) if record else None
    report_every = max(1, n_periods // 100)
    for k in range(n_periods):
        t = t0 + k * dt
        r = table[k]
        wv = wave[k * n_sub]
        dnow = [dconst[:, 0] + damp[:, 0] * wv[0], dconst[:, 1] + damp[:, 1] * wv[0]]
        with np.errstate(all="ignore"):
            out = law(q, r, cp, pl, dnow)
        u1, u2, tau1, tau2, s1, s2, pn, sat, arr = (np.broadcast_to(np.asarray(x, float), (n,))
                                               for x in out)
        err = np.hypot(q[0] - r[0], q[1] - r[4])
        live = kern.numpy_tick_checks(A, t, q, u1, u2, err, arr, bound)
        lv = live.astype(float)
        u1, u2, tau1, tau2 = lv * u1, lv * u2, lv * tau1, lv * tau2
        if tr is not None:
            for j, val in enumerate((q[0], q[1], q[2], q[3], q[4], tau1, tau2, s1, s2, pn,
                                     err, q[0], q[1], q[2], q[3], q[4])):
                tr[k, j] = val
        after = lv if t >= rms_after - 1e-12 else np.zeros(n)
        sig = dict(t=t, err=err, tau1=tau1, tau2=tau2, s1=s1, s2=s2, pn=pn, sat=sat, live=lv,
                   after=after, est_pos2=0.0, est_head2=0.0, est_speed2=0.0, est_after=after,
                   dropped=0.0)
        with np.errstate(all="ignore"):
            new = update(list(A.values()), [sig[name] for name in SIGNAL_NAMES])
        A.update(zip(rows, new, strict=True))  # a constant update stays a scalar
        u = [u1, u2]
        for j in range(n_sub):
            w3 = wave[k * n_sub + j]
            d0 = [dconst[:, 0] + damp[:, 0] * w3[0], dconst[:, 1] + damp[:, 1] * w3[0]]
            dm = [dconst[:, 0] + damp[:, 0] * w3[1], dconst[:, 1] + damp[:, 1] * w3[1]]
            d1 = [dconst[:, 0] + damp[:, 0] * w3[2], dconst[:, 1] + damp[:, 1] * w3[2]]
            with np.errstate(all="ignore"):
                qn = step(q, u, d0, dm, d1, pl, step_s)
            q = [np.where(live, qn[i], q[i]) for i in range(5)]
        if progress is not None and (k % report_every == 0 or k == n_periods - 1):
            progress(k + 1, n_periods)
    acc = np.stack([np.broadcast_to(A[name], (n,)) for name in kern.ACC_NAMES])
    return acc, np.stack(q, axis=1), tr
