"""The XLA flags the suite runs under (set in ``conftest.py``), for the tests that start
JAX in a subprocess with ``XLA_FLAGS`` of their own: they keep the suite's optimisation
level, so that their compilations are as fast as the rest of the suite's."""

from __future__ import annotations

import os

LEVEL = "--xla_backend_optimization_level"
SUITE_LEVEL = f"{LEVEL}=0"


def suite_flags(*flags: str) -> str:
    """``flags`` after the optimisation level this process runs under (none if unset)."""
    level = [f for f in os.environ.get("XLA_FLAGS", "").split() if f.startswith(LEVEL)]
    return " ".join((*level[-1:], *flags))
