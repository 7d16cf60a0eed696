"""Loop analysis: where the sampled, delayed camera loop loses stability (python-control).

The closed loop (plant, sliding-mode law with its boundary layer, camera sampling and
latency, zero-order hold) is linearised about steady motion on a circle or a line in the
path frame (:mod:`~wmr_opt.analysis.linearize`), sampled at the update period with the
latency as a pure delay (:mod:`~wmr_opt.analysis.discrete`), and its poles and margins
(:mod:`~wmr_opt.analysis.margins`) give the stability borders over latency, boundary layer
and gains at the worst vertex of the uncertainty box (:mod:`~wmr_opt.analysis.border`).
:mod:`~wmr_opt.analysis.loopsim` is a plain nonlinear simulation to check the prediction.
See docs/equations.md §9.
"""
