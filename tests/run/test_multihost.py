"""One sweep across two processes (jax.distributed on localhost, CPU collectives) equals a
single-process run of the same seeds."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from xla_flags import suite_flags

WORKER = r"""
import json, sys
import jaxdqn  # fixes the CPU device count (JAXDQN_CPU_DEVICES) before JAX starts
import jax
import numpy as np

port, process_id, num_processes, tests_dir, out = sys.argv[1:6]
if int(num_processes) > 1:
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(
        coordinator_address=f"127.0.0.1:{port}", num_processes=int(num_processes),
        process_id=int(process_id),
    )
sys.path.insert(0, tests_dir)
from mdps import Chain

config = jaxdqn.DQNConfig(total_timesteps=400, learning_starts=100, train_freq=1,
    target_update_interval=50, learning_rate=1e-3, net_arch=(16,), seed_group_size=2)
points = jaxdqn.sweep(config, Chain(), seeds=[0, 1], grid={"learning_rate": [1e-3, 3e-3]},
                      progress=False)
if jax.process_index() == 0:
    payload = [{"setting": s, "loss": np.nan_to_num(r.loss, nan=-1.0).tolist(),
                "kernel": np.asarray(jax.tree.leaves(r.params)[1]).tolist(),
                "devices": len(jax.devices())} for s, r in points]
    open(out, "w").write(json.dumps(payload))
"""


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _launch(num_processes: int, out: Path, devices_per_process: int) -> None:
    env = {**os.environ, "JAXDQN_CPU_DEVICES": str(devices_per_process)}
    env["XLA_FLAGS"] = suite_flags()  # jaxdqn sets the device count from JAXDQN_CPU_DEVICES
    port = str(_free_port())
    tests_dir = str(Path(__file__).parents[1])  # the shared helpers (mdps.py)
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", WORKER, port, str(i), str(num_processes), tests_dir, str(out)],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(num_processes)
    ]
    for proc in procs:
        _, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, err[-3000:]


# Three processes, each compiling: in the slow part of the suite, which CI runs.
@pytest.mark.slow
def test_two_process_sweep_equals_single_process(tmp_path):
    _launch(2, tmp_path / "two.json", devices_per_process=1)
    _launch(1, tmp_path / "one.json", devices_per_process=1)
    two = json.loads((tmp_path / "two.json").read_text())
    one = json.loads((tmp_path / "one.json").read_text())
    assert two[0]["devices"] == 2 and one[0]["devices"] == 1
    assert [p["setting"] for p in two] == [p["setting"] for p in one]
    for a, b in zip(two, one, strict=True):
        assert a["loss"] == b["loss"]
        assert a["kernel"] == b["kernel"]
