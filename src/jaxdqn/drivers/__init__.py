"""Drivers: where the environment steps (``device``: pure JAX, jitted; ``host``: Gymnasium)."""
