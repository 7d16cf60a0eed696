"""Verification studies.

Gain sweeps, Monte Carlo, worst-case search, region of attraction and tuning;
resumable (SQLite store), run locally or on Dask.
"""
