"""The trainer: known optimal Q on tiny MDPs for every option, determinism, divergence,
chunking, interrupt-and-resume, memory refusal."""

from __future__ import annotations

import json
import shutil

import jax
import numpy as np
import pytest

import jaxdqn
from compare import assert_same_run
from jaxdqn.dqn.agent import init_seed, make_plan
from jaxdqn.dqn.update import Hyper
from mdps import Bandit, Chain, Treadmill

# Small and fast: a 32-unit MLP, a few thousand steps, two seeds in one group.
BASE = jaxdqn.DQNConfig(
    total_timesteps=4000,
    learning_starts=200,
    train_freq=1,
    target_update_interval=50,
    learning_rate=1e-3,
    net_arch=(32,),
    exploration_fraction=0.3,
    exploration_final_eps=0.2,
    gamma=0.9,
    seed_group_size=2,
    buffer_size=4000,
)


def q_error(config: jaxdqn.DQNConfig, env, seeds=2, values_only=False) -> np.ndarray:
    """Max |Q - Q*| per seed; ``values_only`` compares ``max_a Q`` with ``V*`` instead."""
    result = jaxdqn.train(config, env, seeds=seeds, progress=False)
    q = jaxdqn.q_values(result, env.all_observations(), env)
    optimal = env.optimal_q(config.gamma)
    assert q.shape == (seeds, *optimal.shape)
    assert not result.diverged.any()
    if values_only:
        return np.abs(q.max(-1) - optimal.max(-1)[None]).max(axis=1)
    return np.abs(q - optimal[None]).max(axis=(1, 2))


@pytest.mark.parametrize(
    ("env", "changes", "tolerance"),
    [
        (Bandit(), {}, 1e-3),
        (Chain(), {}, 0.02),
        (Chain(), {"double_dqn": True, "dueling": True}, 0.02),
        (Chain(), {"loss": "mse", "exploration": "boltzmann", "temperature": 0.5}, 0.02),
        (Chain(), {"exploration": "episode_decay", "epsilon_decay": 0.99}, 0.02),
        (Chain(), {"replay": False, "target_network": False}, 0.05),
        # Truncation is not termination: Q*(0) = 1/(1-γ) = 10 only when targets bootstrap
        # from the final observation of each time-limited episode (as termination, ≤ 4.1).
        (Treadmill(), {}, 0.1),
        (Treadmill(), {"tau": 0.05, "target_update_interval": 1, "double_dqn": True}, 0.1),
    ],
    ids=[
        "bandit",
        "chain",
        "chain-double-dueling",
        "chain-mse-boltzmann",
        "chain-episode-decay",
        "chain-no-replay-no-target",
        "treadmill-hard-target",
        "treadmill-soft-target",
    ],
)
def test_learns_known_optimal_q(env, changes, tolerance):
    error = q_error(BASE.replace(**changes), env)
    assert (error < tolerance).all(), error


def test_n_step_returns_learn_optimal_values():
    # Uncorrected n-step returns are on-policy: exact for the greedy policy once exploration
    # has stopped and the buffer (500) holds only greedy experience. The non-greedy actions
    # are no longer taken then, so only V* = max_a Q* is checked.
    config = BASE.replace(n_steps=3, exploration_final_eps=0.0, buffer_size=500)
    error = q_error(config, Chain(), values_only=True)
    assert (error < 0.02).all(), error


# --------------------------------------------------------------------------------------------
# Determinism: one compilation per shape, shared by the tests below.
# --------------------------------------------------------------------------------------------

DET = BASE.replace(total_timesteps=1200, seed_group_size=8, learning_starts=100)


@pytest.fixture(scope="module")
def batch16():
    return jaxdqn.train(DET, Chain(), seeds=16, progress=False)


def test_seed_alone_equals_seed_in_batch(batch16):
    alone = jaxdqn.train(DET, Chain(), seeds=[5], progress=False)
    assert_same_run(batch16, 5, alone, 0)
    again = jaxdqn.train(DET, Chain(), seeds=[5], progress=False)
    assert_same_run(alone, 0, again, 0)


def test_different_seeds_differ(batch16):
    plan = make_plan(DET, Chain(), Chain().default_params)
    hyper = Hyper.from_config(DET)
    init0 = init_seed(plan, 0, hyper, Chain().default_params).params
    init1 = init_seed(plan, 1, hyper, Chain().default_params).params
    assert any(
        not np.array_equal(x, y)
        for x, y in zip(jax.tree.leaves(init0), jax.tree.leaves(init1), strict=True)
    )
    kernels = jax.tree.leaves(batch16.params)[1]
    assert len({kernels[i].tobytes() for i in range(16)}) == 16
    lengths = {tuple(batch16.episode_lengths[i, :20]) for i in range(16)}
    assert len(lengths) > 1


def test_network_applies_any_seeds_parameters_as_q_values_does(batch16):
    """``jaxdqn.network``: the module ``q_values`` applies, vmapped over the seed axis."""
    obs = Chain().all_observations()
    module = jaxdqn.network(batch16)
    q = jax.vmap(module.apply, in_axes=(0, None))(batch16.params, obs)
    np.testing.assert_array_equal(np.asarray(q), jaxdqn.q_values(batch16, obs))
    one = module.apply(jaxdqn.seed_params(batch16, 7), obs)
    np.testing.assert_array_equal(np.asarray(one), jaxdqn.q_values(batch16, obs)[7])


def test_chunking_does_not_change_the_result(batch16):
    chunked = jaxdqn.train(DET, Chain(), seeds=16, progress=False, chunk_steps=100)
    for i in (0, 15):
        assert_same_run(batch16, i, chunked, i)


def test_interrupt_then_resume_equals_uninterrupted(batch16, tmp_path):
    def stop_after_two_chunks(step):
        if step >= 200:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        jaxdqn.train(
            DET,
            Chain(),
            seeds=16,
            progress=False,
            chunk_steps=100,
            checkpoint_dir=tmp_path,
            callback=stop_after_two_chunks,
        )
    # The time trained before the interrupt is kept: the resumed result's wall time holds it.
    latest = json.loads((tmp_path / "latest.json").read_text())
    saved = tmp_path / latest["checkpoint"] / "history.npz"
    with np.load(saved) as npz:
        before, history = float(npz["wall_time_s"]), dict(npz)
    unrecorded = tmp_path.parent / f"{tmp_path.name}-unrecorded"
    shutil.copytree(tmp_path, unrecorded)
    np.savez(unrecorded / latest["checkpoint"] / "history.npz",
             **{k: v for k, v in history.items() if k != "wall_time_s"})  # fmt: skip
    resumed = jaxdqn.train(
        DET,
        Chain(),
        seeds=16,
        progress=False,
        chunk_steps=100,
        checkpoint_dir=tmp_path,
        resume=True,
    )
    for i in (0, 7, 15):
        assert_same_run(batch16, i, resumed, i)
    assert 0 < before < resumed.wall_time
    # A checkpoint that did not record it: the run's training time is not known.
    options = {"seeds": 16, "progress": False, "chunk_steps": 100, "resume": True}
    old = jaxdqn.train(DET, Chain(), checkpoint_dir=unrecorded, **options)
    assert_same_run(resumed, 3, old, 3)
    assert np.isnan(old.wall_time)
    with pytest.raises(ValueError, match=r"another run \(DQNConfig gamma: .* there, 0\.5 now\)"):
        jaxdqn.train(
            DET.replace(gamma=0.5),
            Chain(),
            seeds=16,
            progress=False,
            checkpoint_dir=tmp_path,
            resume=True,
        )


def test_diverging_seed_is_flagged_and_others_unchanged(capsys):
    config = DET.replace(seed_group_size=2)
    points = jaxdqn.sweep(
        config, Chain(), seeds=[3, 4], grid={"learning_rate": [1e-3, 1e30]}, progress=True
    )
    last_line = capsys.readouterr().err.strip().splitlines()[-1]
    assert last_line.endswith("| diverged: 2"), last_line  # the progress bar says it too
    (good_setting, good), (bad_setting, bad) = points
    assert good_setting == {"learning_rate": 1e-3} and bad_setting == {"learning_rate": 1e30}
    assert bad.diverged.all() and (bad.diverged_step > 0).all()
    assert not good.diverged.any() and (good.diverged_step == -1).all()
    for leaf in jax.tree.leaves(bad.params):
        assert np.isfinite(leaf).all()  # frozen at the last finite parameters
    alone = jaxdqn.train(config.replace(learning_rate=1e-3), Chain(), seeds=[3, 4], progress=False)
    for i in (0, 1):
        assert_same_run(good, i, alone, i)


def test_memory_estimate_refuses_a_run_that_cannot_fit():
    huge = jaxdqn.DQNConfig(total_timesteps=10**9, buffer_size=10**9)
    with pytest.raises(MemoryError, match="buffer_size"):
        jaxdqn.train(huge, "Tank-v0", seeds=4, progress=False)


def test_bad_arguments_are_refused_before_work():
    with pytest.raises(ValueError, match="seeds"):
        jaxdqn.train(BASE, Chain(), seeds=0)
    with pytest.raises(ValueError, match="distinct"):
        jaxdqn.train(BASE, Chain(), seeds=[1, 1])
    with pytest.raises(ValueError, match="Valid ids"):
        jaxdqn.train(BASE, "NoSuchEnv-v0")
    with pytest.raises(ValueError, match="grid field"):
        jaxdqn.sweep(BASE, Chain(), grid={"nope": [1]})
    with pytest.raises(ValueError, match="gamma"):
        jaxdqn.sweep(BASE, Chain(), grid={"gamma": [0.5, 2.0]})
