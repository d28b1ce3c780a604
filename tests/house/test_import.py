"""``import jaxdqn`` changes nothing in the process; the first run applies the settings."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from xla_flags import suite_flags

SNAPSHOT = """
import json, os, signal, sys
def snapshot():
    import jax, gymnasium
    values = {name: repr(value) for name, value in sorted(jax.config.values.items())}
    return {
        "XLA_FLAGS": os.environ.get("XLA_FLAGS"),
        "sigint": repr(signal.getsignal(signal.SIGINT)),
        "jax_config": values,
        "gymnasium_ids": sorted(gymnasium.registry),
        "unraisablehook": repr(sys.unraisablehook),
    }
"""

IMPORT_ONLY = (
    SNAPSHOT
    + """
before = snapshot()
import jaxdqn
# Every public name loaded: what each module does when imported counts too.
for name in jaxdqn.__all__:
    getattr(jaxdqn, name)
import jaxdqn.cli, jaxdqn.experiments
after = snapshot()
print(json.dumps({"before": before, "after": after}))
"""
)

FIRST_RUN = (
    SNAPSHOT
    + """
import jaxdqn
before = snapshot()
jaxdqn.train(jaxdqn.DQNConfig(total_timesteps=64, learning_starts=32, batch_size=8,
             buffer_size=64, net_arch=(8,)), "Tank-v0", seeds=2, progress=False)
after = snapshot()
print(json.dumps({"before": before, "after": after, "status": jaxdqn.process.status()}))
"""
)


def run_python(code: str) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAXDQN_", "XLA_FLAGS"))}
    env["JAXDQN_CACHE_DIR"] = "off"
    if suite_flags():  # the suite's optimisation level alone: its compiles are the fast ones
        env["XLA_FLAGS"] = suite_flags()
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_importing_jaxdqn_leaves_flags_handlers_config_and_registries_as_they_were():
    seen = run_python(IMPORT_ONLY)
    for key, value in seen["before"].items():
        assert seen["after"][key] == value, key


def test_the_first_run_applies_the_settings_and_leaves_the_signal_handler_alone():
    seen = run_python(FIRST_RUN)
    before, after = seen["before"], seen["after"]
    assert after["sigint"] == before["sigint"]
    assert after["gymnasium_ids"] == before["gymnasium_ids"]
    cores = len(os.sched_getaffinity(0))
    if cores > 1:
        assert after["jax_config"]["jax_num_cpu_devices"] == repr(cores)
        assert "--xla_cpu_multi_thread_eigen=false" in after["XLA_FLAGS"]
    assert seen["status"]["unrolled_threefry"] is True
    assert seen["status"]["errors"] == []


GYMNAX_FIRST = """
import json, warnings
import gymnax  # starts JAX's backend: jaxdqn can no longer choose the device count
import jax, jaxdqn
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    jaxdqn.train(jaxdqn.DQNConfig(total_timesteps=64, learning_starts=32, batch_size=8,
                 buffer_size=64, net_arch=(8,)), "Tank-v0", seeds=2, progress=False)
print(json.dumps({"devices": len(jax.devices()), "said": [str(w.message) for w in caught]}))
"""

CONFIGURED_FIRST = """
import json, jaxdqn
jaxdqn.configure()  # the settings now, before gymnax starts JAX
import gymnax, jax
print(json.dumps({"devices": len(jax.devices())}))
"""


def test_when_jax_started_first_the_run_says_what_it_costs_and_configure_fixes_it():
    cores = len(os.sched_getaffinity(0))
    late = run_python(GYMNAX_FIRST)
    early = run_python(CONFIGURED_FIRST)
    assert early["devices"] == cores
    if cores > 1:
        assert late["devices"] == 1
        said = [m for m in late["said"] if "JAX started before jaxdqn" in m]
        assert len(said) == 1 and f"runs use 1 of {cores} cores" in said[0]
        assert "jaxdqn.configure()" in said[0]


JAX_ENV_PATH = """
import json, sys
import jaxdqn
jaxdqn.train
from jaxdqn.envs.resolve import resolve
from jaxdqn.run import device, loop  # the driver a pure-JAX environment trains with
resolve("Tank-v0")
print(json.dumps({name: name in sys.modules for name in ("gymnasium", "packaging", "chex")}))
"""


def test_a_train_on_a_jax_environment_imports_neither_gymnasium_nor_packaging_nor_chex():
    # Each took a share of the import a ``train`` needs that such a train never uses (chex's
    # shape checks run while tracing, which a run from the program store skips).
    assert run_python(JAX_ENV_PATH) == {"gymnasium": False, "packaging": False, "chex": False}
