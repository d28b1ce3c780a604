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


def test_each_verdict_carries_students_t_interval_of_the_same_differences():
    from jaxdqn import stats

    score = f"final_{rainbow_minatar.WINDOW}_episodes_mean"
    rainbow = [5.0, 6.0, 5.5, 7.0, 6.2, 4.8]
    no_per = [5.9, 6.1, 6.8, 7.2, 6.0, 5.9]
    rows = [
        {"arm": arm, "seed": seed, score: value}
        for arm, values in (("rainbow", rainbow), ("no_per", no_per), ("no_c51", no_per[:3]))
        for seed, value in enumerate(values)
    ]
    table = rainbow_minatar.verdicts(pd.DataFrame(rows)).set_index("arm")
    expected = stats.t_mean_ci(np.subtract(no_per, rainbow))
    assert (table.loc["no_per", "t95_low"], table.loc["no_per", "t95_high"]) == expected
    assert table.loc["no_per", "t95_low"] < table.loc["no_per", "ci95_low"]  # the wider one
    assert math.isnan(table.loc["no_c51", "t95_low"])  # under 5 seeds: none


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


# --------------------------------------------------------------------------------------------
# Parts of a game (--arms, --first-seed) and combine
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"arms": "rainbow,no_pre"}, "arms: 'no_pre' is not an arm"),
        ({"arms": "dqn,dqn"}, "names an arm twice"),
        ({"arms": ""}, "arms: '' is not an arm"),
        ({"first_seed": -1}, "first_seed must be an int in"),
        ({"first_seed": "3"}, "first_seed must be an int in"),
    ],
)
def test_a_part_s_options_are_checked_before_any_work(tmp_path, options, match):
    with pytest.raises(ValueError, match=match):
        run_experiment("rainbow-minatar", tmp_path / "r", scale="tiny", **options)
    assert not (tmp_path / "r").exists()


def test_the_cli_passes_a_part_s_options(tmp_path, capsys):
    from jaxdqn.cli import main

    code = main(["experiment", "rainbow-minatar", "--scale", "tiny", "--arms", "dqn,bogus",
                 "--first-seed", "2", "--out", str(tmp_path / "r")])  # fmt: skip
    assert code == 2 and "arms: 'bogus' is not an arm" in capsys.readouterr().err


@pytest.fixture(scope="module")
def parts(tiny_game, tmp_path_factory):
    """The tiny game (every arm, seeds 0-1) and two DQN parts trained for real: seeds 1-2
    (seed 1 again) and seeds 2-3; the seed group is 2 at tiny scale, so the tiny game's
    DQN program serves them."""
    out, _, _ = tiny_game
    root = tmp_path_factory.mktemp("parts")
    for first in (1, 2):
        run_experiment(
            "rainbow-minatar", root / f"dqn{first}", seeds=SEEDS, scale="tiny",
            progress=False, arms="dqn", first_seed=first,
        )  # fmt: skip
    return out, root / "dqn1", root / "dqn2"


def test_a_seed_trained_in_another_part_repeats_its_bits(parts):
    game, again, _ = parts
    columns = ["final_100_episodes_mean", "all_episodes_mean", "train_episodes", "diverged"]
    one = pd.read_csv(game / "per_seed.csv").query("arm == 'dqn' and seed == 1")[columns]
    two = pd.read_csv(again / "per_seed.csv").query("seed == 1")[columns]
    assert two.reset_index(drop=True).equals(one.reset_index(drop=True))
    episodes = [pd.read_csv(d / "episodes.csv.gz").query("arm == 'dqn' and seed == 1")
                .reset_index(drop=True) for d in (game, again)]  # fmt: skip
    assert len(episodes[0]) > 0 and episodes[1].equals(episodes[0])
    saved = json.loads((again / "experiment.json").read_text())
    assert saved["arms"] == ["dqn"] and saved["first_seed"] == 1
    text = (again / "summary.md").read_text()
    assert "**A part of the game** (`--arms`): DQN." in text and "Not trained yet" not in text
    assert text == rainbow_minatar.summarize(again)
    assert saved["runs"]["dqn"]["seeds"] == [1, 2] and set(saved["runs"]) == {"dqn"}


def test_combine_joins_parts_and_refuses_a_seed_twice(parts, tmp_path):
    game, again, more = parts
    with pytest.raises(ValueError, match=r"dqn seed 1 is also in parts/"):
        rainbow_minatar.combine(tmp_path / "joined", game, again)
    assert not (tmp_path / "joined").exists()  # refused before anything is written
    with pytest.raises(ValueError, match=r"holds one run .its experiment.json"):
        rainbow_minatar.combine(more, game)
    text = rainbow_minatar.combine(tmp_path / "joined", game, more)
    joined = tmp_path / "joined"
    assert sorted(p.name for p in (joined / "parts").iterdir()) == [
        "all-seeds0-1", "dqn-seeds2-3"
    ]  # fmt: skip
    per_seed = pd.read_csv(joined / "per_seed.csv")
    assert per_seed.query("arm == 'dqn'")["seed"].tolist() == [0, 1, 2, 3]
    assert per_seed.query("arm == 'rainbow'")["seed"].tolist() == [0, 1]
    assert list(per_seed["arm"].unique()) == list(rainbow_minatar.ARMS)
    # the joined curves are the parts' episodes read on the game's grid
    episodes = pd.read_csv(more / "episodes.csv.gz").query("seed == 3")
    frames = pd.read_csv(joined / "curve.csv")["frames"].to_numpy()
    seed3 = rainbow_minatar.minatar.moving_average_curve(
        episodes["end_frame"], episodes["return"], frames
    )
    curves = {a: pd.read_csv(d / "curve.csv") for a, d in (("game", game), ("joined", joined))}
    assert np.isfinite(seed3).any()
    assert curves["joined"]["rainbow_mean"].equals(curves["game"]["rainbow_mean"])
    assert not curves["joined"]["dqn_mean"].equals(curves["game"]["dqn_mean"])
    assert "**Fewer than 8 seeds yet:** DQN (4), Rainbow (2)" in text
    assert "| `dqn-seeds2-3` | dqn | 2–3 |" in text
    assert text == (joined / "summary.md").read_text() == rainbow_minatar.summarize(joined)
    combined = json.loads((joined / "combined.json").read_text())
    assert combined["arms"]["dqn"]["seeds"] == [0, 1, 2, 3]
    # adding the same part again changes nothing; one of other bits is refused
    assert rainbow_minatar.combine(joined, more) == text
    altered = tmp_path / "altered"
    altered.mkdir()
    for name in rainbow_minatar.PART_FILES:
        (altered / name).write_bytes((more / name).read_bytes())
    table = pd.read_csv(altered / "per_seed.csv")
    table.loc[0, "final_100_episodes_mean"] += 1.0
    table.to_csv(altered / "per_seed.csv", index=False)
    with pytest.raises(ValueError, match="parts/dqn-seeds2-3 holds another run"):
        rainbow_minatar.combine(joined, altered)


def test_combine_refuses_parts_of_another_setting(parts, tmp_path):
    game, _, more = parts
    other = tmp_path / "other"
    other.mkdir()
    for name in rainbow_minatar.PART_FILES:
        (other / name).write_bytes((more / name).read_bytes())
    saved = json.loads((other / "experiment.json").read_text())
    saved["runs"]["dqn"]["config"]["learning_rate"] = 1.0
    (other / "experiment.json").write_text(json.dumps(saved))
    with pytest.raises(ValueError, match=r"arm dqn.s config differs .*fields learning_rate"):
        rainbow_minatar.combine(tmp_path / "joined", game, other)
    saved["scale"] = "quick"
    (other / "experiment.json").write_text(json.dumps(saved))
    with pytest.raises(ValueError, match="scale 'quick'"):
        rainbow_minatar.combine(tmp_path / "joined", game, other)
    (other / "summary.md").unlink()
    with pytest.raises(ValueError, match=r"not a finished rainbow-minatar run .no summary.md"):
        rainbow_minatar.combine(tmp_path / "joined", other)
    assert not (tmp_path / "joined").exists()


def test_the_committed_games_are_what_their_parts_give(tmp_path):
    """docs/experiments/rainbow-minatar-full: each game's per_seed.csv, curve.csv and
    summary.md, joined again from its committed parts with this version's rule, equal the
    committed ones."""
    import shutil
    from pathlib import Path

    committed = Path(__file__).resolve().parents[2] / "docs/experiments/rainbow-minatar-full"
    games = sorted(p.parent.name for p in committed.glob("*/combined.json"))
    assert games, f"no game joined from parts under {committed}"
    for game in games:
        copy = tmp_path / game
        shutil.copytree(committed / game, copy)
        text = rainbow_minatar.combine(copy)
        assert text == (committed / game / "summary.md").read_text(), game
        per_seed = (copy / "per_seed.csv").read_bytes()
        assert per_seed == (committed / game / "per_seed.csv").read_bytes()
        # The curves are means over seeds: NumPy's sums may round otherwise on another CPU.
        pd.testing.assert_frame_equal(
            pd.read_csv(copy / "curve.csv"), pd.read_csv(committed / game / "curve.csv"), rtol=1e-6
        )


def test_the_docs_quote_the_committed_games():
    """docs/experiments.md's results table per game is the committed per_seed.csv's, row for
    row (no arm's numbers left from an earlier part), and each ablation the rule compared is
    quoted with its paired difference and interval in the README, docs/experiments.md and
    docs/algorithms/rainbow.md."""
    from pathlib import Path

    from jaxdqn.experiments import minatar

    root = Path(__file__).resolve().parents[2]
    experiments = (root / "docs/experiments.md").read_text()
    quoting = {name: (root / name).read_text() for name in
               ("README.md", "docs/experiments.md", "docs/algorithms/rainbow.md")}  # fmt: skip
    score = f"final_{rainbow_minatar.WINDOW}_episodes_mean"
    games = sorted((root / "docs/experiments/rainbow-minatar-full").glob("*/per_seed.csv"))
    assert games
    for path in games:
        game = path.parent.name
        per_seed = pd.read_csv(path)
        link = f"experiments/rainbow-minatar-full/{game}/summary.md"
        assert link in experiments, f"docs/experiments.md does not link {link}"
        after = experiments[experiments.index(link) :].split("\n")
        start = next(i for i, line in enumerate(after) if line.startswith("| arm |"))
        rows = []
        for line in after[start + 2 :]:
            if not line.startswith("|"):
                break
            rows.append(line)
        expected = [
            f"| {label} | {len(r)} | {minatar.spread(r[score].to_numpy())} |"
            for arm, label in rainbow_minatar.ARMS.items()
            if len(r := per_seed[per_seed["arm"] == arm])
        ]
        assert rows == expected, game
        for row in rainbow_minatar.verdicts(per_seed).itertuples():
            if not math.isfinite(row.ci95_low):
                continue
            quote = f"{row.difference:+.2f} [95% CI {row.ci95_low:+.2f}, {row.ci95_high:+.2f}]"
            for name, text in quoting.items():
                assert quote in text, f"{name} does not quote {game}'s {row.arm}: {quote}"
