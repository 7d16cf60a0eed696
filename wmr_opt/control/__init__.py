"""The corrected two-surface sliding-mode controller (docs/equations.md §2)."""

from wmr_opt.control.smc import SMCConfig, control_law, guidance_signals

__all__ = ["SMCConfig", "control_law", "guidance_signals"]
