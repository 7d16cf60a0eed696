"""Figures and reports, drawn from results (never recomputing them)."""
