"""The CLI trains whatever the API trains, teaches its options, and leaves files to look at."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

import jaxdqn
from jaxdqn.cli import build_parser, main

SMALL = ["--learning-starts", "100", "--net-arch", "16", "--eval-episodes-final", "2", "--quiet"]
RUN_FILES = ("learning_curve.png", "metrics.csv", "episodes.csv", "summary.md")


def _check_run_files(out, seeds):
    for name in RUN_FILES:
        assert (out / name).is_file(), name
    metrics = pd.read_csv(out / "metrics.csv")
    assert list(metrics.columns) == ["seed", "step", "loss", "q_mean", "epsilon", "episode_return"]
    assert sorted(metrics["seed"].unique()) == list(range(seeds))
    assert metrics["loss"].notna().any()
    assert (out / "learning_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    manifest = json.loads((out / "manifest.json").read_text())
    assert set(RUN_FILES) <= set(manifest)


def test_train_a_gymnasium_environment(tmp_path):
    out = tmp_path / "cartpole"
    argv = ["train", "--env", "gymnasium:CartPole-v1", "--seeds", "4", "--total-timesteps", "3000"]
    assert main([*argv, "--out", str(out), "--seed_group_size", "4", *SMALL]) == 0
    _check_run_files(out, 4)
    assert jaxdqn.TrainResult.load(out).env_id == "gymnasium:CartPole-v1"


def test_train_with_env_kwargs_and_a_config_file(tmp_path, capsys):
    config = tmp_path / "cfg.toml"
    config.write_text("total_timesteps = 1000\nlearning_rate = 0.001\nseed_group_size = 2\n")
    out = tmp_path / "maze"
    argv = ["train", "--env", "Maze-v0", "--env-kwargs", '{"random_goal": true}']
    argv += ["--config", str(config), "--seeds", "2", "--out", str(out), *SMALL]
    assert main(argv) == 0
    _check_run_files(out, 2)
    result = jaxdqn.TrainResult.load(out)
    assert result.config.learning_rate == 0.001 and result.config.total_timesteps == 1000
    env, params = jaxdqn.trained_env(result)
    assert bool(np.asarray(params.random_goal))
    # A flag beats the file; --print-config shows what would run.
    capsys.readouterr()
    assert (
        main(["train", "--config", str(config), "--learning-rate", "0.01", "--print-config"]) == 0
    )
    printed = json.loads(capsys.readouterr().out)
    assert printed["learning_rate"] == 0.01 and printed["total_timesteps"] == 1000


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--env", "LunarLander-v3"], "gymnasium:LunarLander-v3"),
        (["--env", "Tank-v1"], "Did you mean Tank-v0"),
        (["--env-kwargs", "[1]"], "--env-kwargs"),
        (["--env-arg", "novalue"], "--env-arg"),
        (["--env", "Maze-v0", "--env-arg", "random_goal=maybe"], "random_goal"),
        (["--config", "missing.toml"], "--config"),
    ],
)
def test_bad_environment_or_config_options_are_named(argv, message, tmp_path, capsys):
    assert main(["train", *argv, "--out", str(tmp_path / "run"), "--quiet"]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_config_file_with_an_unknown_field_is_refused(tmp_path, capsys):
    config = tmp_path / "cfg.yaml"
    config.write_text("learning_rat: 0.1\n")
    assert main(["train", "--config", str(config), "--print-config"]) == 2
    assert "learning_rat" in capsys.readouterr().err


def test_help_teaches_every_field_every_env_and_every_experiment():
    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices
    train_help = commands["train"].format_help()
    for field in jaxdqn.DQNConfig.__dataclass_fields__:
        assert f"--{field}" in train_help
    assert "(default 1.0)" in train_help and "hard copy" in train_help  # --tau
    for env_id in jaxdqn.ENV_IDS:
        assert env_id in train_help
    experiment_help = commands["experiment"].format_help()
    from jaxdqn.experiments import EXPERIMENTS

    for name in EXPERIMENTS:
        assert name in experiment_help


def test_plot_overlays_runs(tmp_path):
    from jaxdqn.cli import main as cli

    runs = []
    for seed_count in (1, 2):
        out = tmp_path / f"run{seed_count}"
        argv = ["train", "--seeds", str(seed_count), "--total-timesteps", "400"]
        assert cli([*argv, "--seed_group_size", "2", "--out", str(out), *SMALL]) == 0
        runs.append(str(out))
    figure = tmp_path / "both.png"
    assert cli(["plot", *runs, "--out", str(figure)]) == 0
    assert figure.read_bytes()[:4] == b"\x89PNG"
