"""Names the dead-code check (vulture) cannot see used, each reviewed, with the reason.

Run as in .ci/run: ``vulture wmr_opt tests benchmarks .ci/vulture_whitelist.py
--min-confidence 60``. A name that becomes dead for real must be removed from the code,
not added here.
"""
# ruff: noqa: B018, F821
# The package root's lazy exports (PEP 562): Python calls them on attribute access.
__getattr__
__dir__
# click sub-commands: registered by their decorators, never called by name.
emulate_command
ping_command
hil_command
export_command
status_command
# An enum member the C kernel's enum is generated from (control.estimator.EstimatorKind).
IDEAL
# Decoded fields of wire messages (ACK's acknowledged type, FAULT's request type): part of
# the message's value and its equality, read by tests and by whoever logs a message.
acked_type
request_type
# OpenCV reads the detector parameters' attributes that we set.
_.cornerRefinementMethod
# pytest reads these by name: module marks, fixtures used as arguments.
pytestmark
paper_problem_fixture
paper_motion
# html.parser.HTMLParser calls its handlers by name (tests/report/test_report_html.py).
_.handle_starttag
_.handle_endtag
_.handle_data
# A declared field of the demo key table in tests/test_config.py.
mode
# The rivals' interfaces the benchmarks implement or patch (toppra's constraint
# interface in bench_timing.py; pyvisgraph's tqdm in bench_planner.py).
_.tqdm
_.path_interval
_.discretization_type
_.compute_constraint_params
# Study spec tables declared with key(): the stages read them by name from the table's
# values (kind_params["refine_evaluations"], ...), which vulture cannot follow.
directions
torque_limits_Nm
sinusoid_amplitude_Nm
sinusoid_frequency_hz
max_peak_torque_Nm
max_torque_variation_Nm_per_s
refine_evaluations
tune_boundary_layer
# Pipeline stage settings declared with key() (pipeline/registry.py): the stages read them
# by name from their settings (ctx.settings["border_points"], ...).
envelope_samples
border_latency_max_s
border_points
settle_s
hil_duration_s
hil_control_period_s
