"""The whole job in one command: ``wmr-opt run SPEC``.

A run spec is a scenario file with a ``[run]`` table (``studies/paper.toml``). The
pipeline (:func:`wmr_opt.pipeline.runner.run_pipeline`) runs its stages in order - plan,
simulate, the gain sweep, Monte Carlo, worst-case search, the camera-loop sweep, tuning,
calibration and localisation, deployment - each into its own folder of OUT, and skips a
stage whose inputs have not changed since it finished, so a re-run recomputes nothing. The
study stages run ordinary studies (:mod:`wmr_opt.study`), which resume point by point when
a run is killed. The report (:mod:`wmr_opt.report.run_report`) reads only OUT.
"""
