"""Seeds sharded over forced host devices give bit-identical per-seed results."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from xla_flags import suite_flags

SCRIPT = r"""
import json, sys
import jax, numpy as np
import jaxdqn
sys.path.insert(0, sys.argv[1])
from mdps import Chain

assert len(jax.devices()) == 2, jax.devices()
config = jaxdqn.DQNConfig(total_timesteps=600, learning_starts=100, train_freq=1,
    target_update_interval=50, learning_rate=1e-3, net_arch=(16,), seed_group_size=1)
runs = {
    "4_on_2": jaxdqn.train(config, Chain(), seeds=4, progress=False),
    "3_on_2": jaxdqn.train(config, Chain(), seeds=3, progress=False),
    "4_on_1": jaxdqn.train(config, Chain(), seeds=4, progress=False, devices=jax.devices()[:1]),
}
out = {name: {"loss": np.nan_to_num(r.loss, nan=-1.0).tolist(),
              "kernel": np.asarray(jax.tree.leaves(r.params)[1]).tolist()}
       for name, r in runs.items()}
print("RESULT" + json.dumps(out))
"""


def test_sharded_seeds_are_bit_identical_across_device_counts():
    env = {**os.environ, "XLA_FLAGS": suite_flags("--xla_force_host_platform_device_count=2")}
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
    assert "padded to 4" in proc.stderr  # 3 seeds padded to 4 over 2 devices, said once
    for key in ("loss", "kernel"):
        assert runs["4_on_2"][key] == runs["4_on_1"][key]
        assert runs["3_on_2"][key] == runs["4_on_1"][key][:3]


def test_the_seed_group_size_is_chosen_per_backend():
    from jaxdqn.run.memory import CPU_GROUP_SIZE, choose_group_size

    mib = 2**20
    # The CPU: the group from the learner's bytes alone, whatever the seeds and memory.
    assert choose_group_size("cpu", 1024, 2, 10 * mib, mib, 2**40) == CPU_GROUP_SIZE == 8
    assert choose_group_size("cpu", 3, 1, 10 * mib, mib, 1, 0.65 * mib) == 8
    for seeds, devices in ((1, 1), (16, 2), (4096, 8)):
        assert choose_group_size("cpu", seeds, devices, 50 * mib, mib, None, 2.02 * mib) == 4
    # The learners of presets.DOPAMINE_MINATAR_RAINBOW and REVISITING_RAINBOW on MinAtar.
    assert choose_group_size("cpu", 16, 2, 50 * mib, mib, None, 7.48 * mib) == 2
    assert choose_group_size("cpu", 16, 2, 50 * mib, mib, None, 17.45 * mib) == 1
    # A GPU with room: all of a device's seeds in one group.
    assert choose_group_size("gpu", 1024, 1, 10 * mib, mib, 80 * 2**30) == 1024
    assert choose_group_size("gpu", 1000, 4, 10 * mib, mib, 80 * 2**30) == 250
    assert choose_group_size("tpu", 16, 1, mib, mib, None) == 16
    # Less room: halved until the state and one group's batches fit (with a quarter free).
    state = 1024 * 10 * mib
    group = choose_group_size(
        "gpu", 1024, 1, 10 * mib, 40 * mib, int((state + 40 * mib * 200) * 1.25)
    )
    assert group == 128
    assert choose_group_size("gpu", 1024, 1, 10 * mib, 40 * mib, 1) == 1


def test_a_config_without_a_group_size_trains_with_the_backends_and_records_it():
    import jaxdqn

    config = jaxdqn.DQNConfig(total_timesteps=200, learning_starts=100, net_arch=(8,))
    assert config.seed_group_size is None
    result = jaxdqn.train(config, "Tank-v0", seeds=3, progress=False)
    assert result.config.seed_group_size == 8  # jax.devices() are CPUs here
    fixed = jaxdqn.train(config.replace(seed_group_size=8), "Tank-v0", seeds=3, progress=False)
    np.testing.assert_array_equal(result.episode_returns, fixed.episode_returns)


def test_the_cpu_group_follows_the_learner_not_the_seed_count():
    """MinAtar's CNN (a 2 MiB learner) is grouped in 4 on the CPU, an MLP in 8, whatever the
    number of seeds: the choice reads the config's shapes, not the run."""
    pytest.importorskip("gymnax")
    import jaxdqn
    from jaxdqn import presets
    from jaxdqn.envs.resolve import resolve
    from jaxdqn.options import RunOptions
    from jaxdqn.run import device

    breakout = resolve(jaxdqn.make("gymnax:Breakout-MinAtar"))
    tank = resolve("Tank-v0")
    mlp = jaxdqn.DQNConfig(total_timesteps=200, learning_starts=100)
    for seeds in (1, 16):
        seeds = np.arange(seeds)
        run = device.prepare(presets.MINATAR, breakout, seeds, None, RunOptions(progress=False))
        assert run.plan.config.seed_group_size == 4
        run = device.prepare(mlp, tank, seeds, None, RunOptions(progress=False))
        assert run.plan.config.seed_group_size == 8


def test_a_resumed_run_keeps_the_group_it_started_with(tmp_path, monkeypatch):
    """A run that leaves ``seed_group_size`` to the trainer, checkpointed in groups of 8 and
    resumed where the trainer would choose 1 (a GPU with less memory, say), resumes in 8: the
    checkpoint's identity and the state's padded layout stay those it was written with."""
    import json

    import jaxdqn
    from jaxdqn.envs.resolve import resolve
    from jaxdqn.io.checkpoint import saved_group_size
    from jaxdqn.options import RunOptions
    from jaxdqn.run import device, memory

    config = jaxdqn.DQNConfig(total_timesteps=200, learning_starts=100, net_arch=(8,))
    (tmp_path / "latest.json").write_text(json.dumps({"config": {"seed_group_size": 8}}))
    assert saved_group_size(tmp_path) == 8
    assert saved_group_size(tmp_path / "absent") is None
    monkeypatch.setattr(memory, "choose_group_size", lambda *args, **kwargs: 1)
    env = resolve("Tank-v0")
    seeds = np.arange(3)
    fresh = device.prepare(config, env, seeds, None, RunOptions(progress=False))
    assert fresh.plan.config.seed_group_size == 1
    options = RunOptions(progress=False, checkpoint_dir=tmp_path, resume=True)
    resumed = device.prepare(config, env, seeds, None, options)
    assert resumed.plan.config.seed_group_size == 8


def test_a_second_call_of_an_equal_plan_reuses_its_compiled_programs(monkeypatch):
    """``train`` twice on the same id and config traces the step once, and ``evaluate``
    twice traces its episodes once: the run layer keeps a plan's programs and ``resolve``
    gives an id one environment object. Other parameters or another schedule are another
    program."""
    import jaxdqn
    from jaxdqn.dqn.agent import make_plan
    from jaxdqn.envs.resolve import resolve
    from jaxdqn.run import device, programs

    traced = {"step": 0, "episodes": 0}

    def counting(name, original):
        def wrapper(*args, **kwargs):
            traced[name] += 1
            return original(*args, **kwargs)

        return wrapper

    # The plain jit's reuse: a program store (tests/run/test_programs.py) filled by an earlier
    # process would leave nothing to trace at all.
    monkeypatch.setattr(programs, "store_dir", lambda: None)
    monkeypatch.setattr(device, "iteration", counting("step", device.iteration))
    monkeypatch.setattr(device, "greedy_returns", counting("episodes", device.greedy_returns))
    config = jaxdqn.DQNConfig(total_timesteps=200, learning_starts=100, net_arch=(7,))
    first = jaxdqn.train(config, "Tank-v0", seeds=2, progress=False)
    steps = traced["step"]
    assert steps
    again = jaxdqn.train(config, "Tank-v0", seeds=2, progress=False)
    assert traced["step"] == steps
    np.testing.assert_array_equal(first.episode_returns, again.episode_returns)
    returns = jaxdqn.evaluate(first, episodes=3)
    np.testing.assert_array_equal(jaxdqn.evaluate(first, episodes=3), returns)
    assert traced["episodes"] == 1
    setpoint = jaxdqn.make("Tank-v0", set_point=50.0)
    assert not np.array_equal(jaxdqn.evaluate(first, setpoint, episodes=3), returns)
    assert traced["episodes"] == 2
    env = resolve("Tank-v0")
    plan = make_plan(config, env.environment, env.env_params)
    assert make_plan(config, env.environment, env.env_params) == plan
    assert make_plan(config.replace(total_timesteps=300), env.environment, env.env_params) != plan
