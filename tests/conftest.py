"""Shared test configuration."""

import os

# The suite compiles far more than it runs (tiny budgets, many programs): ask XLA's backend
# for less optimised code, which compiles faster (the whole default suite, cold, on a 2-core
# AMD EPYC: 17 min 7 s without, 13 min 43 s with). XLA reads XLA_FLAGS when JAX starts, so
# this comes before any test module imports jax; subprocesses inherit it. A level already
# in XLA_FLAGS is kept.
if "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=0"
    ).strip()
