"""The Rainbow components in the trainer: C51 learns a known return distribution; with
prioritized replay, C51, noisy nets, dueling, double DQN and n-step all on, a seed alone is
bit-identical to that seed among 16, and a run interrupted and resumed from its checkpoint
(the sum trees inside it) equals the uninterrupted run."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import jaxdqn
from compare import assert_same_run
from jaxdqn.dqn.networks import q_network
from mdps import Bandit, Chain


def test_c51_learns_the_bandits_return_distribution():
    """Action a pays REWARDS[a] = 0.2, 1.0, 0.5 and ends: its return distribution is all on
    the atom at that reward (support 0, 0.1, ..., 1). Uniform-random actions visit each."""
    config = jaxdqn.DQNConfig(
        total_timesteps=1500,
        learning_starts=100,
        train_freq=1,
        target_update_interval=50,
        learning_rate=3e-3,
        net_arch=(16,),
        exploration_initial_eps=1.0,
        exploration_final_eps=1.0,
        num_atoms=11,
        v_min=0.0,
        v_max=1.0,
        seed_group_size=1,
        buffer_size=1500,
    )
    result = jaxdqn.train(config, Bandit(), seeds=1, progress=False)
    params = jax.tree.map(lambda x: x[0], result.params)
    network = q_network(config, Bandit().num_actions, image=False)
    logits = network.apply(params, Bandit().all_observations(), return_logits=True)[0]
    probs = np.asarray(jax.nn.softmax(logits, axis=-1))  # [A, atoms]
    atoms = np.rint(np.asarray(Bandit.REWARDS) * 10).astype(int)
    assert (probs[np.arange(3), atoms] > 0.9).all(), probs.round(2)
    q = jaxdqn.q_values(result, Bandit().all_observations(), Bandit())[0, 0]
    np.testing.assert_allclose(q, Bandit.REWARDS, atol=0.05)


RAINBOW = jaxdqn.DQNConfig(
    total_timesteps=300,
    learning_starts=100,
    train_freq=1,
    target_update_interval=50,
    learning_rate=1e-3,
    net_arch=(16,),
    gamma=0.9,
    buffer_size=300,
    seed_group_size=2,
    prioritized_replay=True,
    n_steps=2,
    num_atoms=11,
    v_min=-1.0,
    v_max=2.0,
    noisy=True,
    exploration_initial_eps=0.1,
    exploration_final_eps=0.1,
    dueling=True,
    double_dqn=True,
)


@pytest.fixture(scope="module")
def rainbow16():
    # In chunks of 100 steps, as the resume test's run: one compilation serves both.
    return jaxdqn.train(RAINBOW, Chain(), seeds=16, progress=False, chunk_steps=100)


def test_seed_alone_equals_seed_among_16_with_every_component_on(rainbow16):
    # On one device: a second would compile its own copy of the program for a padding row.
    alone = jaxdqn.train(RAINBOW, Chain(), seeds=[3], progress=False, devices=jax.devices()[:1])
    assert_same_run(rainbow16, 3, alone, 0)
    assert np.isfinite(rainbow16.loss[3]).any()


def test_interrupt_then_resume_equals_uninterrupted_with_the_sum_trees(rainbow16, tmp_path):
    def stop_after_two_chunks(step):
        if step >= 200:
            raise KeyboardInterrupt

    options = {"progress": False, "chunk_steps": 100, "checkpoint_dir": tmp_path}
    with pytest.raises(KeyboardInterrupt):
        jaxdqn.train(RAINBOW, Chain(), seeds=16, callback=stop_after_two_chunks, **options)
    resumed = jaxdqn.train(RAINBOW, Chain(), seeds=16, resume=True, **options)
    for i in (0, 3, 15):
        assert_same_run(rainbow16, i, resumed, i)


def test_the_update_noise_drawn_ahead_is_the_updates_own():
    """``train_step`` draws a noisy network's update noise ahead, in a loop of its own (drawn
    inside the update, XLA computes it again for each element of every noisy kernel):
    ``learn`` given those draws is ``learn`` drawing its own, over two gradient steps (each
    its own key), to float32 rounding (XLA compiles the draw into other loops, and a last
    bit can differ); each stream in its place."""
    import dataclasses

    import jax.numpy as jnp

    from jaxdqn.dqn import agent as learner
    from jaxdqn.dqn.update import Hyper

    config = dataclasses.replace(RAINBOW, gradient_steps=2)
    env, env_params = Chain(), Chain().default_params
    plan = learner.make_plan(config, env, env_params)
    state = learner.init_seed(plan, jnp.int32(3), Hyper.from_config(config), env_params)

    def fill(t, s):  # random transitions stored: a buffer to learn from, without the act step
        keys = jax.random.split(jax.random.fold_in(jax.random.key(5), t), 3)
        copies = (config.num_envs,)
        obs = jax.random.uniform(keys[0], copies + plan.obs_shape).astype(s.obs.dtype)
        step = learner.Transition(
            next_obs=obs,
            final_obs=obs,
            reward=jax.random.normal(keys[1], copies),
            terminated=jax.random.bernoulli(keys[2], 0.2, copies),
            truncated=jnp.zeros(copies, bool),
        )
        return learner.store(plan, s, t, jnp.full(copies, t % plan.num_actions), step)

    key, t = jax.random.key(9), jnp.int32(120)

    def ways(s):  # one compilation for every way
        drawn = learner.draw_update_noise(plan, s, key)
        own = learner.learn(plan, s, key, t)
        ahead = learner.learn(plan, s, key, t, drawn)
        swapped = learner.learn(plan, s, key, t, drawn[::-1])  # the two streams swapped
        return drawn, own, ahead, swapped

    state = jax.jit(lambda s: jax.lax.fori_loop(0, 120, fill, s))(state)
    drawn, own, ahead, swapped = jax.jit(ways)(state)
    assert jax.tree.leaves(drawn)[0].shape[0] == 2  # one draw per gradient step
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-8), own, ahead)
    assert not np.array_equal(
        own[0].params["params"]["NoisyDense_0"]["kernel_mu"],
        swapped[0].params["params"]["NoisyDense_0"]["kernel_mu"],
    )
