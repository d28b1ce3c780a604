"""Seeds sharded over forced host devices give bit-identical per-seed results."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

SCRIPT = r"""
import json, sys
import jax, numpy as np
import jaxdqn
sys.path.insert(0, sys.argv[1])
from mdps import Chain

assert len(jax.devices()) == 4, jax.devices()
config = jaxdqn.DQNConfig(total_timesteps=600, learning_starts=100, train_freq=1,
    target_update_interval=50, learning_rate=1e-3, net_arch=(16,), seed_group_size=1)
runs = {
    "8_on_4": jaxdqn.train(config, Chain(), seeds=8, progress=False),
    "6_on_4": jaxdqn.train(config, Chain(), seeds=6, progress=False),
    "8_on_1": jaxdqn.train(config, Chain(), seeds=8, progress=False, devices=jax.devices()[:1]),
}
out = {name: {"loss": np.nan_to_num(r.loss, nan=-1.0).tolist(),
              "kernel": np.asarray(jax.tree.leaves(r.params)[1]).tolist()}
       for name, r in runs.items()}
print("RESULT" + json.dumps(out))
"""


def test_sharded_seeds_are_bit_identical_across_device_counts():
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=4"}
    env.pop("JAXDQN_CPU_DEVICES", None)
    tests_dir = str(Path(__file__).parents[1])  # the shared helpers (mdps.py)
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, tests_dir],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = next(x for x in proc.stdout.splitlines() if x.startswith("RESULT"))
    runs = json.loads(line[len("RESULT") :])
    assert "padded to 8" in proc.stderr  # 6 seeds padded to 8 over 4 devices, said once
    for key in ("loss", "kernel"):
        assert runs["8_on_4"][key] == runs["8_on_1"][key]
        assert runs["6_on_4"][key] == runs["8_on_1"][key][:6]
