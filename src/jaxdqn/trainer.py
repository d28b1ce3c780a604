"""``make_train``: one seed's whole training run as a pure function.

``make_train(config, env)`` returns ``train(seed, hyper=None, env_params=None)``, which a user
can ``jax.jit``, ``jax.vmap`` over seeds and over the sweepable hyperparameters (``Hyper``)
or environment parameters, and nest in their own code. The device driver runs the same
functions (``init_seed``, ``iteration``), in chunks and over groups of seeds, so a
user-written ``jit(vmap(train))`` over one seed group equals ``jaxdqn.train`` bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from jaxdqn.agents.dqn import Hyper, epsilon_greedy
from jaxdqn.config import DQNConfig
from jaxdqn.envs.core import truncated_only
from jaxdqn.learner import (
    STREAM_EVAL,
    Plan,
    SeedState,
    StepLog,
    Transition,
    act,
    init_keys,
    init_state,
    make_plan,
    seed_key,
    step_keys,
    train_step,
)


def make_train(config: DQNConfig, env: Any) -> Callable[..., tuple[SeedState, StepLog]]:
    """``train(seed, hyper=None, env_params=None) -> (state, logs)`` for one seed.

    ``env``: an id, an ``(env, params)`` pair or a gymnax-protocol environment (pure JAX;
    a Gymnasium environment steps on the host and has no pure trainer). ``seed``: an int32
    scalar; ``hyper``: a ``Hyper`` of float32 scalars (default: ``Hyper.from_config``);
    ``env_params``: the environment's parameters (default: those of ``env``). ``state`` is
    the final ``SeedState`` (``state.params``: the network); ``logs`` is a ``StepLog`` with a
    leading axis of ``config.num_iterations`` steps.
    """
    from jaxdqn.inputs import resolve_env

    _, environment, default_env_params = resolve_env(env)
    plan = make_plan(config, environment, default_env_params)

    def train(
        seed: Any, hyper: Hyper | None = None, env_params: Any = None
    ) -> tuple[SeedState, StepLog]:
        hyper = Hyper.from_config(config) if hyper is None else hyper
        env_params = default_env_params if env_params is None else env_params
        state = init_seed(plan, jnp.asarray(seed, jnp.int32), hyper, env_params)

        def body(carry, _):
            t, s = carry
            s, log = iteration(plan, s, t)
            return (t + 1, s), log

        (_, state), logs = jax.lax.scan(
            body, (jnp.int32(0), state), None, length=config.num_iterations
        )
        return state, logs

    return train


def init_seed(plan: Plan, seed: jax.Array, hyper: Hyper, env_params: Any) -> SeedState:
    """A seed's initial state: its network, optimizer, environments and empty buffer."""
    _, key_env = init_keys(plan, seed)
    obs, env_state = jax.vmap(plan.env.reset, in_axes=(0, None))(
        jax.random.split(key_env, plan.config.num_envs), env_params
    )
    return init_state(plan, seed, hyper, obs, env_params, env_state, plan.num_evals)


def greedy_returns(
    plan: Plan,
    params: Any,
    env_params: Any,
    key: jax.Array,
    episodes: int,
    epsilon: float = 0.0,
) -> jax.Array:
    """Undiscounted returns ``[episodes]`` of the greedy policy (ε-greedy with ``epsilon``,
    as SB3's non-deterministic ``predict``), one episode per copy."""
    apply_fn = plan.network.apply
    env = plan.env
    key_reset, key_steps = jax.random.split(key)
    obs, env_state = jax.vmap(env.reset, in_axes=(0, None))(
        jax.random.split(key_reset, episodes), env_params
    )

    def step(carry, step_key):
        obs, env_state, total, running = carry
        q = apply_fn(params, obs)
        if epsilon:  # a Python number: ε = 0 compiles exactly the greedy episode
            action = epsilon_greedy(jax.random.fold_in(step_key, 2**20), q, epsilon)
        else:
            action = q.argmax(axis=-1)
        obs, env_state, reward, terminated, truncated, _ = jax.vmap(
            env.step, in_axes=(0, 0, 0, None)
        )(jax.random.split(step_key, episodes), env_state, action, env_params)
        total = total + jnp.where(running, reward, 0.0)
        running = running & ~(terminated | truncated)
        return (obs, env_state, total, running), None

    init = (obs, env_state, jnp.zeros((episodes,)), jnp.ones((episodes,), bool))
    (_, _, total, _), _ = jax.lax.scan(step, init, jax.random.split(key_steps, plan.eval_steps))
    return total


def iteration(plan: Plan, state: SeedState, t: jax.Array) -> tuple[SeedState, StepLog]:
    """One vector-environment step of one seed; ``t`` is unbatched."""
    c = plan.config
    # ACT
    action, eps = act(plan, state, t)
    # STEP THE ENVIRONMENTS
    next_obs, env_state, reward, terminated, truncated, info = jax.vmap(
        plan.env.step, in_axes=(0, 0, 0, None)
    )(
        jax.random.split(step_keys(plan, state.seed, t).env, c.num_envs),
        state.env_state,
        action,
        state.env_params,
    )
    terminated = jnp.asarray(terminated, bool)
    truncated = truncated_only(terminated, jnp.asarray(truncated, bool))
    log_return = state.episode_return + reward
    log_length = state.episode_length + 1
    # STORE, LEARN, UPDATE THE TARGET
    step = Transition(next_obs, info["final_observation"], reward, terminated, truncated)
    state, loss, q_mean = train_step(plan, state.replace(env_state=env_state), t, action, step)
    log = StepLog(terminated | truncated, log_return, log_length, loss, q_mean, eps)
    # EVALUATE
    if plan.eval_every:

        def evaluate_now(s):
            index = (t + 1) // plan.eval_every - 1
            key_eval = jax.random.fold_in(seed_key(plan, s.seed, STREAM_EVAL), index)
            returns = greedy_returns(plan, s.params, s.env_params, key_eval, c.eval_episodes)
            return s.replace(eval_returns=s.eval_returns.at[index].set(returns))

        state = jax.lax.cond((t + 1) % plan.eval_every == 0, evaluate_now, lambda s: s, state)
    return state, log
