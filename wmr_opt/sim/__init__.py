"""The vectorised closed-loop simulator: generated C kernel, batch runs, metrics, scenarios."""
