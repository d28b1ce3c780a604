"""The rainbow-minatar experiment: each arm is Rainbow with one component off, the rule on
hand cases, and a tiny game end to end, interrupted and resumed.

The eight arms' programs take about a minute each to compile on a 2-core CPU, so the end-to-end
run trains one arm (DQN, for real, checkpointed) and hands its result to the other seven:
it proves the files, the sub-runs and the resume, while the arms' configs are checked field
by field below and the components' training in ``tests/dqn/``."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from jaxdqn.experiments import rainbow_minatar, run_experiment

SEEDS = 2


@pytest.mark.parametrize("game", list(rainbow_minatar.GAMES))
def test_each_ablation_is_rainbow_with_one_component_off(game):
    configs = rainbow_minatar.arm_configs(game, "full")
    rainbow = configs["rainbow"].to_dict()

    def changed(arm):
        return {k for k, v in configs[arm].to_dict().items() if v != rainbow[k]}

    assert changed("no_per") == {"prioritized_replay"}
    assert changed("no_n_step") == {"n_steps"} and configs["no_n_step"].n_steps == 1
    # Revisiting Rainbow's JaxDQNAgentNew: the game's mse_inf loss, priority sqrt(δ²) = |δ|.
    assert changed("no_c51") == {"num_atoms", "loss", "priority_exponent"}
    assert (configs["no_c51"].num_atoms, configs["no_c51"].loss) == (1, "mse")
    assert configs["no_c51"].priority_exponent == 1.0
    # Without noise, the gin's linearly_decaying_epsilon: 1 through the warm-up, then to
    # 0.01 over 250,000 steps.
    no_noisy = configs["no_noisy"]
    assert not no_noisy.noisy and no_noisy.random_warmup and no_noisy.exploration_after_warmup
    assert (no_noisy.exploration_initial_eps, no_noisy.exploration_final_eps) == (1.0, 0.01)
    assert no_noisy.exploration_fraction * no_noisy.total_timesteps == pytest.approx(250_000)
    assert changed("no_dueling") == {"dueling"} and changed("no_double") == {"double_dqn"}
    assert configs["rainbow"].total_timesteps == configs["dqn"].total_timesteps == 1_000_000
    dqn = configs["dqn"]
    assert not (dqn.prioritized_replay or dqn.noisy or dqn.dueling or dqn.double_dqn)
    assert (dqn.num_atoms, dqn.n_steps, dqn.learning_rate) == (1, 1, 2.5e-4)


@pytest.mark.parametrize(
    ("low", "high", "expected"),
    [
        (-3.0, -0.5, "hurts"),
        (0.2, 4.0, "helps"),
        (-1.0, 2.0, "no difference detected"),
        (-1.0, 0.0, "no difference detected"),  # touching 0 does not exclude it
        (math.nan, math.nan, "not compared"),
    ],
)
def test_the_verdict_hand_cases(low, high, expected):
    assert rainbow_minatar.verdict(low, high) == expected


def test_the_difference_pairs_the_same_seeds():
    rainbow = pd.Series([10.0, 12.0, 14.0, 16.0, 18.0, 20.0], index=range(6))
    ablation = pd.Series([5.0, np.nan, 10.0, 13.0, 11.0, 17.0], index=[5, 4, 3, 2, 1, 0])
    mean, low, high, n = rainbow_minatar.paired_difference(ablation, rainbow)
    # Pairs by seed (seed 4 has no score): 17-10, 11-12, 13-14, 10-16, 5-20.
    assert n == 5 and mean == pytest.approx(np.mean([7, -1, -1, -6, -15]))
    assert low <= mean <= high
    _, low, high, n = rainbow_minatar.paired_difference(ablation.iloc[:2], rainbow)
    assert n == 1 and math.isnan(low) and math.isnan(high)  # no interval under 5 seeds


def test_game_is_checked_before_any_work(tmp_path):
    with pytest.raises(ValueError, match="game must be one of breakout, space_invaders"):
        run_experiment("rainbow-minatar", tmp_path / "r", scale="tiny", game="asterix")
    assert not (tmp_path / "r").exists()


@pytest.fixture(scope="module")
def tiny_game(tmp_path_factory):
    """A tiny Breakout interrupted as its fourth arm starts, then resumed: the directory, and
    the arms each of the two runs trained."""
    pytest.importorskip("gymnax")
    out = tmp_path_factory.mktemp("rainbow") / "breakout"
    real_train_arm = rainbow_minatar.train_arm
    trained: dict[str, list[str]] = {"first": [], "resumed": []}
    shared, interrupted = [], {}

    def train_arm(outputs, arm, config, game, seeds, progress, phase):
        if phase == "first" and len(trained["first"]) == 3:
            raise KeyboardInterrupt
        trained[phase].append(arm)
        if not shared:
            shared.append(real_train_arm(outputs, arm, config, game, seeds, progress))
        return shared[0]

    for phase in ("first", "resumed"):
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(rainbow_minatar, "train_arm", lambda *a, p=phase: train_arm(*a, phase=p))
            try:
                run_experiment(
                    "rainbow-minatar", out, seeds=SEEDS, scale="tiny", progress=False,
                    resume=phase == "resumed", game="breakout",
                )  # fmt: skip
            except KeyboardInterrupt:
                assert phase == "first" and not (out / "summary.md").exists()
                interrupted["arms"] = list(pd.read_csv(out / "per_seed.csv")["arm"].unique())
                interrupted["curve"] = list(pd.read_csv(out / "curve.csv").columns)
                interrupted["summary"] = rainbow_minatar.summarize(out)
    return out, trained, interrupted


def test_a_resumed_game_reuses_its_finished_arms(tiny_game):
    _, trained, _ = tiny_game
    assert trained["first"] == ["dqn", "rainbow", "no_per"]
    assert trained["resumed"] == list(rainbow_minatar.ARMS)[3:]


def test_an_interrupted_game_holds_the_tables_of_its_finished_arms(tiny_game):
    _, _, interrupted = tiny_game
    assert interrupted["arms"] == ["dqn", "rainbow", "no_per"]
    assert "no_per_mean" in interrupted["curve"] and "no_c51_mean" not in interrupted["curve"]
    text = interrupted["summary"]
    later = [rainbow_minatar.ARMS[a] for a in list(rainbow_minatar.ARMS)[3:]]
    assert f"**Not trained yet:** {', '.join(later)}." in text
    assert "| Rainbow without prioritized replay | " in text  # its verdict row


def test_a_tiny_game_writes_every_promised_file(tiny_game):
    out, _, _ = tiny_game
    per_seed = pd.read_csv(out / "per_seed.csv")
    assert list(per_seed["arm"].unique()) == list(rainbow_minatar.ARMS)
    assert (per_seed.groupby("arm").size() == SEEDS).all()
    assert per_seed["final_100_episodes_mean"].notna().all()
    curve = pd.read_csv(out / "curve.csv")
    assert curve["frames"].iloc[-1] == rainbow_minatar.FRAMES["tiny"]
    for arm in rainbow_minatar.ARMS:
        assert {f"{arm}_mean", f"{arm}_ci95_low", f"{arm}_ci95_high"} <= set(curve.columns)
    with Image.open(out / "curve.png") as image:
        assert image.format == "PNG"
    saved = json.loads((out / "experiment.json").read_text())
    assert set(saved["runs"]) == set(rainbow_minatar.ARMS)
    assert saved["environment"]["max_steps_in_episode"] == 2**31 - 1
    assert saved["environment"]["sticky_action_prob"] == 0.1
    assert not saved["environment"]["use_minimal_action_set"]
    assert "gymnax" in saved["environment"] and "jax" in saved["versions"]
    assert not (out / "checkpoints").exists()
    text = (out / "summary.md").read_text()
    assert "no interval under 5 seeds" in text
    assert rainbow_minatar.PAPER_FINDINGS["breakout"]["no_n_step"] in text
    assert text == rainbow_minatar.summarize(out)
    assert "Not trained yet" not in text
