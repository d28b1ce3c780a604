"""The MinAtar step-size sweep: one tiny Freeway sweep (five α, one seed, one compilation)
gives the promised files and the original's 2,501-frame terminal; a resume loads the kept
α and trains only the missing ones; other --seeds on resume are refused; a sweep the
memory check refuses runs one α per call; more seeds over a finished sweep train only the
new ones, checked against the replaced run bit for bit."""

from __future__ import annotations

import gzip
import json
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest

import jaxdqn
from jaxdqn.experiments import minatar, minatar_sweep, run_experiment
from jaxdqn.io.results import TrainResult, same_bits
from jaxdqn.io.rundir import OutputError

# An experiment (or benchmark) run end to end: in the slow part of the suite, which CI runs.
pytestmark = pytest.mark.slow

ALPHAS = minatar_sweep.LOG2_ALPHAS


@pytest.fixture(scope="module")
def freeway(tmp_path_factory):
    pytest.importorskip("gymnax")
    out = tmp_path_factory.mktemp("sweep") / "freeway"
    run_experiment("minatar-sweep", out, seeds=1, scale="tiny", progress=False, game="freeway")
    return out


def test_the_sweep_writes_every_promised_file(freeway):
    per_seed = pd.read_csv(freeway / "per_seed.csv")
    assert list(per_seed.columns[:4]) == ["alpha", "log2_alpha", "seed", "final_100_episodes_mean"]
    assert sorted(per_seed["log2_alpha"]) == sorted(ALPHAS)
    assert np.allclose(per_seed["alpha"], 2.0 ** per_seed["log2_alpha"])
    for k in ALPHAS:
        curve = pd.read_csv(freeway / "curves" / f"log2_alpha{k}.csv")
        assert curve["frames"].iloc[-1] == 2_600 and "paper_mean" in curve
    assert (freeway / "curve.png").read_bytes()[:4] == b"\x89PNG"
    text = (freeway / "summary.md").read_text()
    for heading in ("Which α matches", "sensitivity curve's shape", "2^-12 beside the committed"):
        assert heading in text
    assert "docs/experiments/minatar-full/freeway/" in text and "5M frames" in text
    record = json.loads((freeway / "experiment.json").read_text())
    assert record["environment"]["max_steps_in_episode"] == 2_501
    assert record["environment"]["sticky_action_prob"] == 0.1
    assert record["environment"]["use_minimal_action_set"] is False
    assert record["environment"]["gymnax"] and record["log2_alphas"] == list(ALPHAS)
    for k in ALPHAS:
        config = record["runs"][f"log2_alpha{k}"]["config"]
        assert config["learning_rate"] == 2.0**k and config["time_limit_as_terminal"] is True
    assert not (freeway / "checkpoint").exists()


def test_freeway_ends_as_the_original_a_terminal_after_2501_frames(freeway):
    # The trained episodes: each seed's first episode lasted exactly 2,501 frames.
    episodes = pd.read_csv(gzip.open(freeway / "episodes.csv.gz"))
    first = episodes[episodes["episode"] == 0]
    assert len(first) == len(ALPHAS)
    assert (first["length"] == 2_501).all() and (first["end_frame"] == 2_501).all()
    # The flag: gymnax truncates on the 2,501st step and never before, never terminates;
    # time_limit_as_terminal (in the recorded config) stores that end as a termination.
    env, params = minatar.make_env("freeway", **minatar_sweep.env_overrides("freeway"))
    _, state = env.reset(jax.random.key(0), params)

    def step(state, key):
        _, state, _, terminated, truncated, _ = env.step(key, state, 0, params)
        return state, (terminated, truncated)

    keys = jax.random.split(jax.random.key(1), 2_502)
    _, (terminated, truncated) = jax.jit(lambda s: jax.lax.scan(step, s, keys))(state)
    assert not bool(jnp.any(terminated))
    assert np.flatnonzero(np.asarray(truncated)).tolist() == [2_500]  # the 2,501st step


def _fake_sweep(saved, calls, refuse_several=False):
    """``jaxdqn.sweep`` returning the fixture's saved results for the α it is asked."""

    def sweep(config, env, seeds, grid, **options):
        rates = grid["learning_rate"]
        calls.append([round(np.log2(r)) for r in rates])
        if refuse_several and len(rates) > 1:
            raise MemoryError("this run needs about 9 GiB per device")
        return [
            ({"learning_rate": r}, TrainResult.load(saved / f"log2_alpha{round(np.log2(r))}"))
            for r in rates
        ]

    return sweep


def test_a_resume_loads_the_kept_alphas_and_trains_the_missing_ones(freeway, tmp_path, monkeypatch):
    out = tmp_path / "freeway"
    shutil.copytree(freeway, out)
    saved = tmp_path / "saved"
    shutil.copytree(freeway / "runs", saved)
    (out / "summary.md").unlink()  # interrupted before its summary
    shutil.rmtree(out / "runs" / "log2_alpha-9")
    shutil.rmtree(out / "runs" / "log2_alpha-13")
    calls: list = []
    monkeypatch.setattr(jaxdqn, "sweep", _fake_sweep(saved, calls))
    run_experiment(
        "minatar-sweep", out, seeds=1, scale="tiny", progress=False, game="freeway", resume=True
    )
    assert calls == [[-9, -13]]  # one call for the missing α, the others loaded
    pd.testing.assert_frame_equal(
        pd.read_csv(out / "per_seed.csv"), pd.read_csv(freeway / "per_seed.csv")
    )
    with pytest.raises(OutputError, match="seeds: 1 there, 2 now"):
        (out / "summary.md").unlink()
        run_experiment(
            "minatar-sweep", out, seeds=2, scale="tiny", progress=False, game="freeway",
            resume=True,
        )  # fmt: skip


def test_more_seeds_over_a_finished_sweep_train_only_the_new_ones_checked_bit_for_bit(
    tmp_path, monkeypatch
):
    """``--overwrite --seeds 3`` over a finished 2-seed sweep trains seeds 1 and 2: seed 1
    repeats the replaced run bit for bit, so seed 0 is reused. Where the repeat fails, every
    seed trains again, and seeds trained again equal the reused ones (the premise)."""
    pytest.importorskip("gymnax")
    out = tmp_path / "freeway"
    run = dict(scale="tiny", progress=False, game="freeway")
    run_experiment("minatar-sweep", out, seeds=2, **run)
    two = {k: TrainResult.load(out / "runs" / f"log2_alpha{k}") for k in ALPHAS}
    trained: list = []
    real_sweep = jaxdqn.sweep

    def counted(config, env, seeds, **kwargs):
        trained.append(list(seeds))
        return real_sweep(config, env, seeds, **kwargs)

    monkeypatch.setattr(jaxdqn, "sweep", counted)
    run_experiment("minatar-sweep", out, seeds=3, overwrite=True, **run)
    assert trained == [[1, 2]]
    record = json.loads((out / "experiment.json").read_text())
    assert record["seeds"] == 3
    assert record["reused"]["log2_alpha-12"] == {"seeds": [0], "checked_seed": 1, "repeated": True}
    three = {k: TrainResult.load(out / "runs" / f"log2_alpha{k}") for k in ALPHAS}
    for k in ALPHAS:
        assert three[k].seeds.tolist() == [0, 1, 2]
        assert same_bits(three[k].select(np.array([0, 1])), two[k])
    assert sorted(pd.read_csv(out / "per_seed.csv")["seed"].unique()) == [0, 1, 2]
    assert "Seed 0 is the replaced sweep's, reused: seed 1" in (out / "summary.md").read_text()
    assert minatar_sweep.summarize(out) == (out / "summary.md").read_text()
    assert not (out / "checkpoint").exists()

    trained.clear()  # a repeat that fails: nothing of the replaced sweep is used
    monkeypatch.setattr(minatar_sweep, "_same_seed", lambda old, new: False)
    run_experiment("minatar-sweep", out, seeds=4, overwrite=True, **run)
    assert trained == [[2, 3], [0, 1]]
    record = json.loads((out / "experiment.json").read_text())
    assert record["reused"]["log2_alpha-9"] == {"seeds": [], "checked_seed": 2, "repeated": False}
    assert "Every seed trained here: seed 2 did not repeat" in (out / "summary.md").read_text()
    for k in ALPHAS:
        four = TrainResult.load(out / "runs" / f"log2_alpha{k}")
        assert four.seeds.tolist() == [0, 1, 2, 3]
        assert same_bits(four.select(np.arange(3)), three[k])  # trained again: the same bits


def test_a_sweep_the_memory_check_refuses_runs_one_alpha_per_call(freeway, tmp_path, monkeypatch):
    calls: list = []
    monkeypatch.setattr(jaxdqn, "sweep", _fake_sweep(freeway / "runs", calls, refuse_several=True))
    out = tmp_path / "freeway"
    run_experiment("minatar-sweep", out, seeds=1, scale="tiny", progress=False, game="freeway")
    assert calls == [list(ALPHAS), *([k] for k in ALPHAS)]
    assert len(pd.read_csv(out / "per_seed.csv")) == len(ALPHAS)


def test_the_committed_sweep_summaries_are_what_their_files_give(tmp_path):
    """docs/experiments/minatar-sweep-full/<game>/summary.md, rewritten from the committed
    per_seed.csv, curves/ and experiment.json with this version's references and rules,
    equals the committed one."""
    from pathlib import Path

    committed = Path(__file__).resolve().parents[2] / "docs/experiments/minatar-sweep-full"
    games = [d for d in sorted(committed.iterdir()) if (d / "per_seed.csv").is_file()]
    assert games
    for game in games:
        copy = tmp_path / game.name
        shutil.copytree(game, copy)
        text = minatar_sweep.summarize(copy)
        assert text == (game / "summary.md").read_text(), game.name
        assert "first version's figure" in text
    # The t check beside the rule: Breakout's 2^-9 agrees with the paper's curve, marginally.
    assert (
        "| 8.44 (+0.16): agrees (t: cannot tell) |"
        in (committed / "breakout/summary.md").read_text()
    )
    # Freeway's orders 2^-10 > 2^-11 > 2^-12 are the normal interval's, not Welch's t.
    freeway = (committed / "freeway/summary.md").read_text()
    assert "| +13.68 [+0.91, +26.44] | > | [-2.91, +30.26]: cannot tell |" in freeway
    # The paired check separates 2^-12 > 2^-13, which the rule's interval cannot tell.
    assert (
        "| +8.53 [-2.04, +19.10] | cannot tell | [-4.38, +21.44]: cannot tell | [+0.72, +16.35]: > |"
        in freeway
    )


def test_the_paired_check_pairs_each_seed_with_itself_across_alpha():
    """Seeds far apart, each α's score its seed's plus a step of about 1: the paired t interval
    (scipy's ttest_rel on the seeds' scores) finds the step where the unpaired ones cannot,
    whatever the rows' order; a seed missing at one α drops out of that pair only."""
    from scipy import stats as scipy_stats

    base = {0: 0.0, 1: 40.0, 2: 15.0, 3: 70.0}

    def score(k, s):
        return base[s] - k + 0.1 * ((s + k) % 3)

    rows = [
        {"log2_alpha": k, "seed": s, "final_100_episodes_mean": score(k, s)}
        for k in ALPHAS
        for s in base
        if not (k == ALPHAS[-1] and s == 3)
    ]
    per_seed = pd.DataFrame(rows).sample(frac=1.0, random_state=0)
    pairs = minatar_sweep.sensitivity_pairs("breakout", per_seed)
    for row in pairs:
        larger, smaller = row["pair"]
        seeds = [s for s in base if not (smaller == ALPHAS[-1] and s == 3)]
        found = scipy_stats.ttest_rel(
            [score(larger, s) for s in seeds], [score(smaller, s) for s in seeds]
        ).confidence_interval(0.95)
        assert row["paired_interval"] == pytest.approx((found.low, found.high))
        assert row["here"] == row["t_here"] == "cannot tell"
        assert row["paired_here"] == "<"
