"""The Brax adapter: ``BraxDiscrete``, ``BraxReacher-v0`` and ``BraxReach-v0``.

Brax programs take seconds to compile, so each environment's step is compiled once, in a
module-scoped fixture, and every test reads from it.
"""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("brax")

import jaxdqn
from jaxdqn.envs.brax_adapter import (
    MAX_PRODUCT_ACTIONS,
    BraxDiscrete,
    make_action_table,
)

BINS = (-1.0, 0.0, 1.0)


@pytest.fixture(scope="module")
def reacher():
    return jaxdqn.make("BraxReacher-v0")


# ----------------------------------------------------------------- the action table


def test_product_table_is_every_combination_of_the_bins(reacher):
    env, _ = reacher
    assert env.mode == "product" and env.bins == BINS and env.action_size == 2
    expected = np.asarray(list(itertools.product(BINS, repeat=2)), np.float32)
    assert env.num_actions == len(BINS) ** 2 == env.action_table.shape[0]
    np.testing.assert_array_equal(env.action_table, expected)
    controls = np.asarray(env.continuous_action(jnp.arange(env.num_actions)))
    np.testing.assert_array_equal(controls, expected)
    for a in range(env.num_actions):
        np.testing.assert_array_equal(np.asarray(env.continuous_action(a)), expected[a])


@pytest.mark.parametrize(
    ("bins", "has_noop"), [((-1.0, -0.25, 0.0, 0.25, 1.0), True), ((-1.0, 1.0), False)]
)
def test_one_at_a_time_table_moves_one_dimension_by_one_bin(bins, has_noop):
    table = make_action_table(3, bins, "one_at_a_time")
    moves = [b for b in bins if b != 0.0]
    assert table.shape == (3 * len(moves) + has_noop, 3) and table.dtype == np.float32
    if has_noop:
        np.testing.assert_array_equal(table[0], np.zeros(3))
    seen = []
    for a, row in enumerate(table[int(has_noop) :], start=int(has_noop)):
        (dims,) = np.nonzero(row)
        assert len(dims) == 1, f"action {a} moves {len(dims)} dimensions: {row}"
        dim = int(dims[0])
        # The documented order: dimension-major, bins in the given order.
        assert (dim, float(row[dim])) == (
            (a - has_noop) // len(moves),
            moves[(a - has_noop) % len(moves)],
        )
        seen.append((dim, float(row[dim])))
    assert sorted(seen) == sorted(itertools.product(range(3), moves))


def test_braxreach_defaults_to_the_lectures_joint_times_increment_actions():
    env, _ = jaxdqn.make("BraxReach-v0")
    assert env.mode == "one_at_a_time" and env.num_actions == 2 * 4 + 1
    np.testing.assert_array_equal(
        np.asarray(env.continuous_action(jnp.arange(env.num_actions))), env.action_table
    )


def test_too_many_product_actions_are_refused():
    with pytest.raises(ValueError, match="MAX_PRODUCT_ACTIONS"):
        make_action_table(8, BINS, "product")  # 3**8 = 6561, e.g. Brax's ant
    too_many = int(np.ceil(np.sqrt(MAX_PRODUCT_ACTIONS + 1)))
    with pytest.raises(ValueError, match="one_at_a_time"):
        jaxdqn.make("BraxReacher-v0", bins=tuple(np.linspace(-1, 1, too_many)))


# ----------------------------------------------------------------- stepping against Brax


@pytest.fixture(scope="module")
def reacher_steps(reacher):
    """One batched step of every discrete action from the same reset, adapted and Brax's; and
    the jitted function, which takes the parameters (the time limit) as an argument."""
    env, params = reacher
    num = env.num_actions
    actions = jnp.arange(num, dtype=jnp.int32)

    @jax.jit
    def adapted(reset_keys, step_keys, params):
        obs, state = jax.vmap(env.reset, in_axes=(0, None))(reset_keys, params)
        stepped = jax.vmap(env.step, in_axes=(0, 0, 0, None))(step_keys, state, actions, params)
        return obs, state, stepped

    reset_keys = jax.random.split(jax.random.key(0), num)
    step_keys = jax.random.split(jax.random.key(1), num)
    obs, state, stepped = adapted(reset_keys, step_keys, params)
    brax_step = jax.jit(jax.vmap(env.brax_env.step))
    expected = brax_step(state.brax_state, env.continuous_action(actions))
    return obs, state, stepped, expected, adapted


def _close(got, expected, where: str) -> None:
    # Separately compiled programs may fuse multiply-adds differently: float32 rounding.
    np.testing.assert_allclose(
        np.asarray(got), np.asarray(expected), rtol=1e-5, atol=1e-6, err_msg=where
    )


def test_jitted_step_equals_braxs_own_step(reacher, reacher_steps):
    env, _ = reacher
    obs, state, stepped, expected, _ = reacher_steps
    _close(obs, state.brax_state.obs, "reset obs")
    space = env.observation_space()
    assert np.isfinite(space.low).all() and np.isfinite(space.high).all()
    assert all(bool(space.contains(o)) for o in (*obs, *stepped[0]))
    next_obs, next_state, reward, terminated, truncated, info = stepped
    assert not np.any(terminated) and not np.any(truncated)
    assert np.all(np.asarray(next_state.time) == 1)
    _close(next_obs, expected.obs, "obs")
    _close(info["final_observation"], expected.obs, "final_observation")
    _close(reward, expected.reward, "reward")
    assert reward.dtype == jnp.float32 and next_obs.dtype == jnp.float32
    for name in ("reward_dist", "reward_ctrl"):
        _close(info[name], expected.metrics[name], name)
    for path_and_leaf, want in zip(
        jax.tree_util.tree_leaves_with_path(next_state.brax_state),
        jax.tree.leaves(expected),
        strict=True,
    ):
        path, got = path_and_leaf
        assert got.dtype == want.dtype
        _close(got, want, f"brax_state{jax.tree_util.keystr(path)}")


def test_the_step_that_reaches_the_time_limit_resets_from_a_fresh_key(reacher, reacher_steps):
    """The lazy reset's taken branch: every env truncates at a limit of one step."""
    env, params = reacher
    _, state, _, expected, adapted = reacher_steps
    num = env.num_actions
    step_keys = jax.random.split(jax.random.key(1), num)
    _, _, stepped = adapted(
        jax.random.split(jax.random.key(0), num), step_keys, params.replace(max_steps_in_episode=1)
    )
    next_obs, next_state, reward, terminated, truncated, info = stepped
    assert np.all(truncated) and not np.any(terminated)
    assert np.all(np.asarray(next_state.time) == 0)
    _close(info["final_observation"], expected.obs, "final_observation")
    _close(reward, expected.reward, "reward")
    reset_keys = jax.vmap(lambda k: jax.random.split(k)[1])(step_keys)  # as Environment.step
    fresh_obs, _ = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(reset_keys, params)
    _close(next_obs, fresh_obs, "obs after the reset")
    assert not np.allclose(np.asarray(next_obs), np.asarray(state.brax_state.obs))


def test_render_is_an_rgb_frame(reacher, reacher_steps):
    env, params = reacher
    _, state, _, _, _ = reacher_steps
    frame = jax.jit(env.render)(jax.tree.map(lambda x: x[0], state), params)
    assert frame.dtype == jnp.uint8 and frame.shape == (env.render_size, env.render_size, 3)
    assert len(np.unique(np.asarray(frame).reshape(-1, 3), axis=0)) > 3  # not blank


def test_a_state_without_a_pipeline_draws_no_frames_and_says_so(reacher, reacher_steps):
    env, params = reacher
    _, state, _, _, _ = reacher_steps
    one = jax.tree.map(lambda x: x[0], state)
    bodiless = one.replace(brax_state=one.brax_state.replace(pipeline_state=None))
    with pytest.raises(TypeError, match="draws no frames"):
        env.render(bodiless, params)


# ----------------------------------------------------------------- training


def test_dqn_trains_the_discretized_reacher_over_two_seeds(reacher):
    config = jaxdqn.DQNConfig(
        total_timesteps=300,
        learning_starts=64,
        batch_size=16,
        buffer_size=300,
        train_freq=4,
        target_update_interval=100,
        net_arch=(16,),
        seed_group_size=2,
    )
    # One chunk: one compilation of the loop.
    result = jaxdqn.train(config, reacher, seeds=2, progress=False, chunk_steps=300)
    assert result.num_seeds == 2 and not result.diverged.any()
    episodes = 300 // reacher[1].max_steps_in_episode
    assert np.all(result.episode_counts == episodes)
    returns = result.episode_returns[:, :episodes]
    assert np.all(np.isfinite(returns)) and np.all(returns < 0)  # reacher pays -distance
    assert np.all(result.episode_lengths[:, :episodes] == reacher[1].max_steps_in_episode)
    assert np.isfinite(result.loss[~np.isnan(result.loss)]).all()
    assert np.any(~np.isnan(result.loss)), "no update ran"
    for leaf in jax.tree.leaves(result.params):
        assert np.all(np.isfinite(np.asarray(leaf)))
    assert not np.array_equal(returns[0], returns[1])


# ----------------------------------------------------------------- BraxReach-v0


@pytest.fixture(scope="module")
def reach_rollout():
    """A random-action rollout of BraxReach-v0 that crosses episode ends."""
    env, params = jaxdqn.make("BraxReach-v0", max_steps_in_episode=8)
    num_envs, steps = 4, 20

    @jax.jit
    def rollout(key):
        reset_key, scan_key = jax.random.split(key)
        obs, state = jax.vmap(env.reset, in_axes=(0, None))(
            jax.random.split(reset_key, num_envs), params
        )

        def body(state, key):
            action_key, step_key = jax.random.split(key)
            actions = jax.random.randint(action_key, (num_envs,), 0, env.num_actions)
            out = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                jax.random.split(step_key, num_envs), state, actions, params
            )
            return out[1], out

        return obs, jax.lax.scan(body, state, jax.random.split(scan_key, steps))[1]

    return env, params, rollout(jax.random.key(0))


def test_braxreach_observations_stay_inside_the_declared_space(reach_rollout):
    env, params, (reset_obs, (obs, state, reward, terminated, truncated, info)) = reach_rollout
    space = env.observation_space(params)
    assert obs.shape[-1:] == space.shape == (10,) and obs.dtype == jnp.float32
    # Finite bounds: Gymnasium's check_env warns about infinite ones.
    assert np.isfinite(space.low).all() and np.isfinite(space.high).all()
    for name, x in (
        ("reset obs", reset_obs),
        ("obs", obs),
        ("final_observation", info["final_observation"]),
    ):
        rows = np.asarray(x).reshape(-1, *space.shape)
        inside = np.asarray(jax.vmap(space.contains)(rows))
        assert inside.all(), f"{name} leaves the declared space, e.g. {rows[~inside][0]}"
        assert np.isfinite(rows).all()
    assert np.asarray(truncated).any(), "the rollout should cross a time limit"
    # The reward is the selected function of the distance between the observed positions.
    final = np.asarray(info["final_observation"])
    distance = np.linalg.norm(final[..., 6:8] - final[..., 4:6], axis=-1)
    np.testing.assert_allclose(np.asarray(info["distance"]), distance, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(reward), -distance, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize(
    ("override", "named"),
    [
        ({"mode": "zigzag"}, "mode"),
        ({"bins": ()}, "bins"),
        ({"bins": (0.5, 0.5)}, "bins"),
        ({"bins": "abc"}, "bins"),
        ({"backend": "bullet"}, "backend"),
        ({"reward_fn": "bogus"}, "reward_fn"),
        ({"reward_fn": 7}, "reward_fn"),
        ({"success_radius": -1.0}, "success_radius"),
        ({"max_steps_in_episode": 0}, "max_steps_in_episode"),
        ({"no_such_option": 1}, "no_such_option"),
    ],
)
def test_bad_options_raise_value_errors_naming_them(override, named):
    with pytest.raises(ValueError, match=named):
        jaxdqn.make("BraxReach-v0", **override)


def test_brax_envs_the_adapter_refuses():
    with pytest.raises(ValueError, match="brax_env_or_name"):
        BraxDiscrete("no_such_brax_env")
    import brax.envs

    wrapped = brax.envs.create("reacher", backend="spring", episode_length=10)
    with pytest.raises(ValueError, match="Wrapper"):
        BraxDiscrete(wrapped)
    raw = brax.envs.get_environment("reacher", backend="spring")
    with pytest.raises(ValueError, match="backend"):
        BraxDiscrete(raw, backend="mjx")
    adapted = BraxDiscrete(raw, mode="one_at_a_time")
    assert adapted.backend == "spring" and adapted.num_actions == 5
    assert adapted.name == "BraxDiscrete(Reacher)"
