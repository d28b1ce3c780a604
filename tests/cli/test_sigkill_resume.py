"""A CLI run killed with SIGKILL at random points resumes to the same run, bit for bit."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest

import jaxdqn
from cli_args import TINY_LEARNER

ARGV = [
    "train",
    "--env",
    "Tank-v0",
    "--seeds",
    "2",
    "--total-timesteps",
    "3000",
    "--chunk-steps",
    "250",
    *TINY_LEARNER,
    "--eval-episodes-final",
    "2",
    "--quiet",
]


def _cli(out, *extra) -> subprocess.Popen:
    # SIGINT at its default, as in a terminal: a suite started in the background inherits it
    # ignored, and a Ctrl-C would then not reach the run at all.
    return subprocess.Popen(
        [sys.executable, "-m", "jaxdqn.cli", *ARGV, "--out", str(out), *extra],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env={**os.environ, "JAXDQN_CPU_DEVICES": "1"},
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def _kill_after_a_checkpoint(out, delay: float) -> bool:
    """Start (or resume) the run, SIGKILL it ``delay`` s after a checkpoint exists; whether
    it was still running when killed."""
    resume = ["--resume"] if (out / "checkpoint" / "latest.json").exists() else []
    process = _cli(out, *resume)
    deadline = time.monotonic() + 120
    while not (out / "checkpoint" / "latest.json").exists() and process.poll() is None:
        if time.monotonic() > deadline:
            process.kill()
            pytest.fail("no checkpoint within 120 s")
        time.sleep(0.02)
    time.sleep(delay)
    running = process.poll() is None
    if running:
        process.send_signal(signal.SIGKILL)
    process.wait()
    return running


# Five CLI processes, three killed: in the slow part of the suite, which CI runs.
@pytest.mark.slow
def test_sigkill_at_random_points_then_resume_is_bit_identical(tmp_path):
    reference = tmp_path / "reference"
    assert _cli(reference).wait() == 0
    out = tmp_path / "killed"
    rng = random.Random(7)
    delays = [rng.uniform(0.0, 0.6) for _ in range(3)]
    kills = []
    for delay in delays:
        if (out / "manifest.json").exists():
            break  # a late kill found the run finished
        kills.append(_kill_after_a_checkpoint(out, delay))
    assert any(kills), f"no kill landed while running (delays {delays})"
    if not (out / "manifest.json").exists():
        finish = _cli(out, "--resume")
        _, err = finish.communicate()
        assert finish.returncode == 0, err.decode()
        assert not (out / "checkpoint").exists()
    a, b = jaxdqn.TrainResult.load(reference), jaxdqn.TrainResult.load(out)
    for name in ("episode_returns", "episode_end_steps", "loss", "q_mean", "epsilon"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for x, y in zip(jax.tree.leaves(a.params), jax.tree.leaves(b.params), strict=True):
        np.testing.assert_array_equal(x, y)
    assert (out / "episodes.csv").read_bytes() == (reference / "episodes.csv").read_bytes()


def _interrupt(out, when) -> tuple[int, str]:
    """Start the run, send SIGINT once ``when(out)`` holds; its exit status and stderr."""
    process = _cli(out)
    deadline = time.monotonic() + 120
    while not when(out) and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=120)
    return process.returncode, err.decode()


def test_a_ctrl_c_anywhere_ends_with_status_130_and_no_traceback(tmp_path):
    """D23: While compiling (the output directory exists, the first chunk does not) and while a
    checkpoint is being written: exit status 130 (not a crash, not 0), one line, and the run
    continues with --resume."""
    compiling = lambda out: out.exists()  # noqa: E731
    saving = lambda out: any((out / "checkpoint").glob("step_*"))  # noqa: E731
    for name, when in (("compiling", compiling), ("saving", saving)):
        out = tmp_path / name
        status, err = _interrupt(out, when)
        assert status == 130, (name, status, err)
        assert "Traceback" not in err and "jaxdqn: interrupted" in err, (name, err)
    finish = _cli(tmp_path / "saving", "--resume")
    _, err = finish.communicate()
    assert finish.returncode == 0, err.decode()
