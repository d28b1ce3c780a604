"""The learner's pure functions, one at a time: the schedule, the target update, one
gradient step against a hand-computed loss, and the freeze of a diverging seed."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import jaxdqn
from jaxdqn.dqn import agent as learner
from jaxdqn.dqn import buffer as replay
from jaxdqn.dqn.update import Hyper

CONFIG = jaxdqn.DQNConfig(
    total_timesteps=200,
    learning_starts=10,
    train_freq=4,
    target_update_interval=8,
    buffer_size=64,
    batch_size=4,
    net_arch=(8,),
    seed_group_size=1,
    loss="mse",
)


@pytest.fixture(scope="module")
def plan():
    env, params = jaxdqn.make("Tank-v0")
    return learner.make_plan(CONFIG, env, params)


def _state(plan, tau: float = 1.0):
    obs = jnp.zeros((CONFIG.num_envs, *plan.obs_shape), plan.obs_dtype)
    hyper = Hyper.from_config(CONFIG, tau=tau)
    return learner.init_state(plan, jnp.int32(3), hyper, obs, None, None, num_evals=0)


def test_the_schedule_depends_on_the_step_alone(plan):
    learns = [bool(learner.should_learn(plan, jnp.int32(t))) for t in range(40)]
    expected = [(t + 1) > CONFIG.learning_starts and (t + 1) % 4 == 0 for t in range(40)]
    assert learns == expected
    targets = [bool(learner.should_update_target(plan, jnp.int32(t))) for t in range(40)]
    assert targets == [(t + 1) % 8 == 0 for t in range(40)]


@pytest.mark.parametrize("tau", [1.0, 0.25])
def test_the_target_moves_by_tau(plan, tau):
    state = _state(plan, tau)
    moved = jax.tree.map(lambda p: p + 1.0, state.params)
    updated = learner.update_target(state.replace(params=moved))
    for new, online, old in zip(
        jax.tree.leaves(updated.target_params),
        jax.tree.leaves(moved),
        jax.tree.leaves(state.target_params),
        strict=True,
    ):
        np.testing.assert_allclose(new, tau * online + (1 - tau) * old, rtol=1e-6)


def _batch(plan, key):
    k_obs, k_next, k_ret = jax.random.split(key, 3)
    size = CONFIG.batch_size
    shape = (size, *plan.obs_shape)
    return replay.Batch(
        obs=jax.random.uniform(k_obs, shape),
        action=jnp.arange(size, dtype=jnp.int32) % plan.num_actions,
        returns=jax.random.normal(k_ret, (size,)),
        discount=jnp.array([0.99, 0.0, 0.99**2, 0.99]),
        next_obs=jax.random.uniform(k_next, shape),
    )


def test_one_gradient_step_is_adam_on_the_hand_computed_mse(plan):
    state = _state(plan)
    batch = _batch(plan, jax.random.key(0))
    apply = plan.network.apply

    def loss_by_hand(params):
        q = apply(params, batch.obs)[jnp.arange(CONFIG.batch_size), batch.action]
        next_value = apply(state.target_params, batch.next_obs).max(-1)
        target = batch.returns + batch.discount * next_value
        return jnp.mean((q - jax.lax.stop_gradient(target)) ** 2)

    new_params, _, loss, _ = learner.gradient_update(
        plan, state.params, state.target_params, state.opt_state, batch
    )
    np.testing.assert_allclose(loss, loss_by_hand(state.params), rtol=1e-6)
    grads = jax.grad(loss_by_hand)(state.params)
    adam = optax.chain(
        optax.clip_by_global_norm(CONFIG.max_grad_norm),
        optax.adam(CONFIG.learning_rate, eps=CONFIG.adam_eps),
    )
    updates, _ = adam.update(grads, adam.init(state.params), state.params)
    expected = optax.apply_updates(state.params, updates)
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, atol=1e-7), new_params, expected)


def test_a_non_finite_update_freezes_the_seed_and_marks_it(plan):
    state = _state(plan)
    # Fill the buffer with one transition whose reward is infinite: every update is nan.
    action = jnp.zeros((CONFIG.num_envs,), jnp.int32)
    obs = jnp.ones((CONFIG.num_envs, *plan.obs_shape), plan.obs_dtype)
    step = learner.Transition(
        obs, obs, jnp.full((CONFIG.num_envs,), jnp.inf), jnp.array([False]), jnp.array([False])
    )
    finite = step.replace(reward=jnp.zeros((CONFIG.num_envs,)))
    calm = _state(plan)
    for t in range(12):
        state = learner.store(plan, state, jnp.int32(t), action, step)
        calm = learner.store(plan, calm, jnp.int32(t), action, finite)
    frozen, loss, _ = learner.learn(plan, state, jax.random.key(1), jnp.int32(11))
    assert not np.isfinite(loss)
    assert bool(frozen.diverged) and int(frozen.diverged_step) == 12 * CONFIG.num_envs
    jax.tree.map(np.testing.assert_array_equal, frozen.params, state.params)
    # Frozen for good: a later finite update is not applied, whatever optimizer state the
    # non-finite one left.
    later, loss, _ = learner.learn(
        plan, frozen.replace(buffer=calm.buffer), jax.random.key(2), jnp.int32(12)
    )
    assert np.isfinite(loss)
    assert bool(later.diverged) and int(later.diverged_step) == 12 * CONFIG.num_envs
    jax.tree.map(np.testing.assert_array_equal, later.params, state.params)


def test_random_warmup_acts_uniformly_until_learning_starts(plan):
    config = CONFIG.replace(
        exploration_initial_eps=0.0, exploration_final_eps=0.0, random_warmup=True
    )
    warm = dataclasses.replace(plan, config=config)
    state = _state(warm).replace(hyper=Hyper.from_config(config))
    greedy = int(warm.network.apply(state.params, state.obs).argmax(-1)[0])
    seeds = jnp.arange(64, dtype=jnp.int32)

    def actions(t):
        return jax.vmap(lambda s: learner.act(warm, state.replace(seed=s), jnp.int32(t)))(seeds)

    before, eps_before = actions(CONFIG.learning_starts - 1)
    after, eps_after = actions(CONFIG.learning_starts)
    assert set(np.asarray(before).ravel().tolist()) == set(range(warm.num_actions))
    assert (np.asarray(eps_before) == 1.0).all()
    assert (np.asarray(after) == greedy).all() and (np.asarray(eps_after) == 0.0).all()


def test_exploration_after_warmup_starts_the_decay_at_learning_starts(plan):
    from jaxdqn.dqn.update import epsilon

    config = CONFIG.replace(exploration_after_warmup=True, exploration_fraction=0.25)
    hyper = Hyper.from_config(config)
    decay_end = config.learning_starts + 0.25 * config.total_timesteps
    at = [0, config.learning_starts, (config.learning_starts + decay_end) / 2, decay_end]
    eps = [float(epsilon(config, hyper, jnp.int32(t), jnp.int32(0))) for t in at]
    np.testing.assert_allclose(eps, [1.0, 1.0, 0.525, 0.05], rtol=1e-6)


@pytest.mark.parametrize("as_terminal", [False, True])
def test_a_time_limit_is_bootstrapped_unless_it_counts_as_terminal(plan, as_terminal):
    config = CONFIG.replace(time_limit_as_terminal=as_terminal)
    cut = dataclasses.replace(plan, config=config)
    state = _state(cut)
    obs = jnp.ones((CONFIG.num_envs, *plan.obs_shape), plan.obs_dtype)
    action = jnp.zeros((CONFIG.num_envs,), jnp.int32)
    for t in range(CONFIG.batch_size):
        truncated = jnp.array([t == CONFIG.batch_size - 1])
        step = learner.Transition(obs * t, obs * t, jnp.ones(1), jnp.array([False]), truncated)
        state = learner.store(cut, state, jnp.int32(t), action, step)
    batch = replay.latest(state.buffer, jnp.int32(CONFIG.batch_size - 1), 1, CONFIG.gamma)
    # One stored step ended its episode at the time limit: it bootstraps unless terminal.
    discounts = np.asarray(batch.discount)
    assert int((discounts == 0).sum()) == (1 if as_terminal else 0)
    np.testing.assert_allclose(discounts[discounts > 0], CONFIG.gamma)
    assert int(state.episodes_done) == 1


def test_the_default_warm_up_is_sb3s_uniform_random_actions():
    assert jaxdqn.DQNConfig().random_warmup
    saved = jaxdqn.DQNConfig().to_dict()
    del saved["random_warmup"]  # a run saved before the field existed trained without it
    assert not jaxdqn.DQNConfig.from_dict(saved).random_warmup


def test_a_schedule_branch_runs_only_when_its_unbatched_predicate_holds():
    """``agent._when`` under ``vmap`` (the seeds batched, the predicate not): the branch runs
    for every seed when it holds and not at all when it does not (a ``select`` would run it
    every step), and each seed gets its own result."""
    calls = []

    def branch(x):
        jax.debug.callback(lambda: calls.append(1))
        return x * 2.0 + 1.0

    def step(x, t):
        return learner._when(t % 3 == 0, branch, x)

    run = jax.jit(jax.vmap(step, in_axes=(0, None)))
    seeds = jnp.arange(4.0)
    np.testing.assert_array_equal(run(seeds, jnp.int32(1)), seeds)
    jax.effects_barrier()
    assert calls == []
    np.testing.assert_array_equal(run(seeds, jnp.int32(3)), seeds * 2.0 + 1.0)
    jax.effects_barrier()
    assert calls  # ran (once per call or per seed, as vmap of the callback lays it out)
