"""Bad input gets a clear error naming the field and the value, before any work starts.

Table-driven: every case asserts the error type and that its message names the field.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import jax
import pytest

import jaxdqn
from jaxdqn.cli import main

CONFIG = jaxdqn.DQNConfig(total_timesteps=200, learning_starts=50, net_arch=(8,))


def _train(**kwargs):
    return lambda: jaxdqn.train(CONFIG, kwargs.pop("env", "Tank-v0"), progress=False, **kwargs)


API_CASES = {
    "seeds float": (_train(seeds=2.0), "seeds"),
    "seeds string": (_train(seeds="4"), "seeds"),
    "seeds too many": (_train(seeds=2**31), "seeds"),
    "devices ints": (_train(devices=[0, 1]), "devices"),
    "devices empty": (_train(devices=[]), "devices"),
    "chunk_steps negative": (_train(chunk_steps=-5), "chunk_steps"),
    "log_interval negative": (_train(log_interval=-7), "log_interval"),
    "config not a config": (lambda: jaxdqn.train({"lr": 1}, "Tank-v0"), "config"),
    "unknown env id": (_train(env="Tank-v9"), "Tank-v9"),
    "make: set_point text": (lambda: jaxdqn.make("Tank-v0", set_point="abc"), "set_point"),
    "make: huge step limit": (
        lambda: jaxdqn.make("Tank-v0", max_steps_in_episode=2**40),
        "max_steps_in_episode",
    ),
    "make: layout not text": (lambda: jaxdqn.make("Maze-v0", layout=5), "layout"),
    "make: unknown option": (lambda: jaxdqn.make("Tank-v0", colour=3), "colour"),
    "sweep: unknown field": (
        lambda: jaxdqn.sweep(CONFIG, "Tank-v0", grid={"lr": [1e-3]}),
        "lr",
    ),
    "sweep: a bad value anywhere": (
        lambda: jaxdqn.sweep(CONFIG, "Tank-v0", grid={"learning_rate": [1e-3, -1.0]}),
        "learning_rate",
    ),
    "sweep: unknown option": (
        lambda: jaxdqn.sweep(CONFIG, "Tank-v0", grid={}, chunks=3),
        "chunks",
    ),
    "config: int beyond int32": (
        lambda: jaxdqn.DQNConfig(total_timesteps=3_000_000_000),
        "total_timesteps",
    ),
}


@pytest.mark.parametrize("case", sorted(API_CASES))
def test_api_refuses_naming_the_field(case):
    call, field = API_CASES[case]
    with pytest.raises(ValueError, match=field):
        call()


def test_evaluate_refuses_bad_counts():
    result = object.__new__(jaxdqn.TrainResult)  # never reached: the counts come first
    for kwargs, field in (({"episodes": 0}, "episodes"), ({"seed_offset": -1}, "seed_offset")):
        with pytest.raises(ValueError, match=field):
            jaxdqn.evaluate(result, **kwargs)


def test_a_run_too_big_for_memory_is_refused_naming_the_setting():
    huge = jaxdqn.DQNConfig(batch_size=10**7, buffer_size=10**7, total_timesteps=10**7)
    with pytest.raises(MemoryError, match="batch_size"):
        jaxdqn.train(huge, "Tank-v0", seeds=64, progress=False)


def test_memory_check_reads_the_address_space_limit():
    import resource

    from jaxdqn.run.memory import available_memory

    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    with open("/proc/self/statm") as handle:
        virtual = int(handle.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    limit = virtual + 2**28  # 256 MiB above what the process maps now: below any free RAM here
    try:
        resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
        available, what = available_memory(jax.devices()[0])
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))
    assert available <= 2**28 and "ulimit -v" in what


@pytest.fixture
def in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("x")
    locked = tmp_path / "locked"
    locked.mkdir()
    os.chmod(locked, 0o500)
    yield tmp_path
    os.chmod(locked, 0o700)


CLI_CASES = {
    "eval episodes 0": (["--eval-episodes-final", "0", "--out", "run"], "--eval-episodes-final"),
    "chunk steps 0": (["--chunk-steps", "0", "--out", "run"], "--chunk-steps"),
    "out is a file": (["--out", "afile"], "afile"),
    "out inside a file": (["--out", "afile/run"], "afile"),
    "tensorboard inside a file": (["--out", "run", "--tensorboard", "afile/tb"], "--tensorboard"),
    "resume with nothing to resume": (["--out", "run", "--resume"], "--resume"),
    "overwrite-resume with nothing staged": (
        ["--out", "run", "--overwrite", "--resume"],
        "no interrupted replacement",
    ),
    "devices 0": (["--devices", "0", "--out", "run"], "--devices"),
    "learning rate": (["--learning-rate", "-1", "--out", "run"], "learning_rate"),
    "total timesteps beyond int32": (
        ["--total-timesteps", "3000000000", "--out", "run"],
        "total_timesteps",
    ),
}


@pytest.mark.parametrize("case", sorted(CLI_CASES))
def test_cli_refuses_before_training_naming_the_option(case, in_tmp, capsys):
    argv, field = CLI_CASES[case]
    if case == "overwrite-resume with nothing staged":
        (in_tmp / "run").mkdir()
        (in_tmp / "run" / "manifest.json").write_text("{}")
        (in_tmp / "run" / ".jaxdqn-files").write_text(json.dumps(["manifest.json", "run.json"]))
    assert main(["train", *argv, "--quiet"]) == 2
    assert field in capsys.readouterr().err
    if case != "overwrite-resume with nothing staged":
        assert not (in_tmp / "run").exists()  # nothing was left behind


def test_tensorboard_in_an_unwritable_folder_is_refused(in_tmp, capsys):
    if os.geteuid() == 0:
        pytest.skip("root writes anywhere")
    assert main(["train", "--out", "run", "--tensorboard", "locked/tb", "--quiet"]) == 2
    assert "--tensorboard" in capsys.readouterr().err


def test_a_manifest_that_is_not_an_object_is_refused(tmp_path):
    (tmp_path / "manifest.json").write_text(json.dumps("run.json"))
    with pytest.raises(ValueError, match=r"manifest\.json: not a manifest"):
        jaxdqn.TrainResult.load(tmp_path)


ENV_CASES = {
    "JAXDQN_CPU_DEVICES": "abc",
    "JAXDQN_UNROLLED_THREEFRY": "banana",
    "JAXDQN_CACHE_MAX_BYTES": "lots",
}


@pytest.mark.parametrize("variable", sorted(ENV_CASES))
def test_bad_environment_variables_are_named_and_help_still_works(variable, tmp_path):
    env = {**os.environ, variable: ENV_CASES[variable]}
    run = lambda *args: subprocess.run(  # noqa: E731
        [sys.executable, "-m", "jaxdqn.cli", *args],
        env=env,
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    shown = run("--help")
    assert shown.returncode == 0, shown.stderr
    refused = run("train", "--out", "never", "--total-timesteps", "100")
    assert refused.returncode == 2
    assert variable in refused.stderr and ENV_CASES[variable] in refused.stderr
    assert not (tmp_path / "never").exists()


def test_a_checkpointed_run_counts_the_checkpoints_host_copies(monkeypatch):
    """A run that fits alone but not with a checkpoint's host copies is refused, naming
    checkpoint_dir, before anything is allocated."""
    from jaxdqn.dqn.agent import make_plan
    from jaxdqn.run import memory

    config = jaxdqn.DQNConfig(total_timesteps=50_000, buffer_size=50_000, seed_group_size=2)
    environment, env_params = jaxdqn.make("Tank-v0")
    plan = make_plan(config, environment, env_params)
    state = 4 * memory.seed_state_bytes(plan, env_params)[0]
    device = jax.devices()[0]
    # Room for the state (and its batches) twice over, not for 2.1 more copies of it.
    monkeypatch.setattr(memory, "available_memory", lambda d: (int(2.5 * state), "free RAM"))
    memory.check_memory(plan, 4, env_params, device, 1, 2)
    with pytest.raises(MemoryError, match="checkpoint_dir") as caught:
        memory.check_memory(plan, 4, env_params, device, 1, 2, checkpoints=True)
    assert "2.1 times the state while a checkpoint is written" in str(caught.value)
