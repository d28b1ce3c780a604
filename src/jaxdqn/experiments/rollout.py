"""Helpers the experiments share: one episode of a policy (``make_rollout``, one jitted
``lax.scan`` of the environment's ``step_env``, no auto-reset, so the states are the
episode's own and steps after a termination are masked), its frames, the returns of many
episodes, intervals on differences, and the figures and summary lines every experiment draws
alike."""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import jaxdqn
from jaxdqn.config import DQNConfig
from jaxdqn.io.results import TrainResult

#: ``policy(params, obs, key) -> action``: a pure function of one observation.
Policy = Callable[[Any, jax.Array, jax.Array], jax.Array]


@dataclasses.dataclass
class Episode:
    """One episode. ``states`` has leaves ``[T + 1, ...]`` (the reset state, then the state
    after every step); ``actions`` and ``rewards`` are ``[T]``; only the first ``length``
    steps are real (the episode terminated there or reached the time limit)."""

    states: Any
    actions: np.ndarray
    rewards: np.ndarray
    length: int

    @property
    def episode_return(self) -> float:
        return float(self.rewards[: self.length].sum())

    def field(self, name: str) -> np.ndarray:
        """State field ``name`` over the real part of the episode: ``[length + 1, ...]``."""
        return np.asarray(getattr(self.states, name))[: self.length + 1]


def row_params(result: TrainResult, index: int) -> Any:
    """The network parameters of seed row ``index``."""
    return jax.tree.map(lambda x: jnp.asarray(np.asarray(x)[index]), result.params)


def greedy_policy(result: TrainResult, env: Any = None) -> Policy:
    """``argmax_a Q(obs, a)`` of the network of ``result`` (parameters passed at call time)."""
    apply_fn = jaxdqn.network(result, env).apply

    def policy(params: Any, obs: jax.Array, key: jax.Array) -> jax.Array:
        return apply_fn(params, obs[None])[0].argmax().astype(jnp.int32)

    return policy


def random_policy(num_actions: int) -> Policy:
    """Uniformly random actions (the report's untrained controller); ignores the parameters."""

    def policy(params: Any, obs: jax.Array, key: jax.Array) -> jax.Array:
        return jax.random.randint(key, (), 0, num_actions, dtype=jnp.int32)

    return policy


def make_rollout(env: Any, env_params: Any, policy: Policy) -> Callable[[Any, int], Episode]:
    """``run(params, key) -> Episode``: one episode of ``policy`` from a reset drawn with
    ``key``, run to the time limit. Compiled once; every call with other parameters of the
    same network reuses the compilation."""
    num_steps = int(np.max(np.asarray(env_params.max_steps_in_episode)))

    @jax.jit
    def run(params, key):
        key_reset, key_steps = jax.random.split(key)
        obs, state = env.reset_env(key_reset, env_params)

        def step(carry, step_key):
            obs, state, running = carry
            key_act, key_env = jax.random.split(step_key)
            action = policy(params, obs, key_act)
            obs, next_state, reward, terminated, _ = env.step_env(
                key_env, state, action, env_params
            )
            # After the end the state is frozen, so the last frames repeat the final one.
            next_state = jax.tree.map(
                lambda new, old: jnp.where(running, new, old), next_state, state
            )
            reward = jnp.where(running, reward, 0.0)
            still = running & ~jnp.asarray(terminated, bool)
            return (obs, next_state, still), (next_state, action, reward, running)

        init = (obs, state, jnp.bool_(True))
        _, (states, actions, rewards, alive) = jax.lax.scan(
            step, init, jax.random.split(key_steps, num_steps)
        )
        states = jax.tree.map(
            lambda first, rest: jnp.concatenate([first[None], rest]), state, states
        )
        return states, actions, rewards, alive.sum()

    def episode(params: Any, key: int) -> Episode:
        states, actions, rewards, length = jax.device_get(run(params, jax.random.key(key)))
        return Episode(
            states=states,
            actions=np.asarray(actions),
            rewards=np.asarray(rewards, np.float64),
            length=int(length),
        )

    return episode


def _episode_return(
    env: Any, env_params: Any, policy: Policy, params: Any, key: jax.Array, num_steps: int
) -> jax.Array:
    """The undiscounted return of one episode of ``policy`` from a reset drawn with ``key``,
    run for ``num_steps`` steps (rewards after a termination are masked); traceable."""
    key_reset, key_steps = jax.random.split(key)
    obs, state = env.reset_env(key_reset, env_params)

    def step(carry, step_key):
        obs, state, running, total = carry
        key_act, key_env = jax.random.split(step_key)
        action = policy(params, obs, key_act)
        obs, state, reward, terminated, _ = env.step_env(key_env, state, action, env_params)
        total = total + jnp.where(running, reward, 0.0)
        return (obs, state, running & ~jnp.asarray(terminated, bool), total), None

    init = (obs, state, jnp.bool_(True), jnp.float32(0.0))
    (_, _, _, total), _ = jax.lax.scan(step, init, jax.random.split(key_steps, num_steps))
    return total


def rollout_returns(
    env: Any, env_params: Any, policy: Policy, episodes: int, seed: int = 0
) -> np.ndarray:
    """Undiscounted returns ``[episodes]`` of a parameter-free ``policy`` (vmapped)."""
    num_steps = int(np.max(np.asarray(env_params.max_steps_in_episode)))

    @jax.jit
    def run(keys):
        return jax.vmap(lambda key: _episode_return(env, env_params, policy, None, key, num_steps))(
            keys
        )

    keys = jax.random.split(jax.random.key(seed), episodes)
    return np.asarray(run(keys), np.float64)


def make_renderer(env: Any, env_params: Any) -> Callable[[Episode, int], np.ndarray]:
    """``frames(episode, every)``: uint8 ``[F, H, W, 3]`` of every ``every``-th state of the
    episode and its last (one compilation per number of frames)."""
    render = jax.jit(jax.vmap(lambda s: env.render(s, env_params)))

    def frames(episode: Episode, every: int = 1) -> np.ndarray:
        indices = list(range(0, episode.length + 1, max(1, every)))
        if indices[-1] != episode.length:
            indices.append(episode.length)
        states = jax.tree.map(lambda x: jnp.asarray(np.asarray(x)[indices]), episode.states)
        return np.asarray(render(states), np.uint8)

    return frames


def mean_difference_ci(
    a: np.ndarray, b: np.ndarray, *, resamples: int = 2000, seed: int = 0
) -> tuple[float, float, float]:
    """``mean(a) - mean(b)`` and its 95% bootstrap interval, seeds resampled independently."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    difference = float(a.mean() - b.mean())
    if a.size < 2 or b.size < 2:
        return difference, float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    boots = a[rng.integers(0, a.size, (resamples, a.size))].mean(axis=1) - b[
        rng.integers(0, b.size, (resamples, b.size))
    ].mean(axis=1)
    low, high = np.quantile(boots, [0.025, 0.975])
    return difference, float(low), float(high)


def plot_seed_curves(ax, x: np.ndarray, curves: dict[str, np.ndarray], **labels: str) -> None:
    """``plots.plot_curves`` without the warnings of points that some seeds lack (nan)."""
    from jaxdqn import plots

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        plots.plot_curves(ax, x, curves, **labels)


def plot_step_curves(
    ax, grid: dict[str, tuple[np.ndarray, np.ndarray]], labels: dict[str, str], ylabel: str
) -> None:
    """Each run's return against environment steps, mean over seeds with its interval.

    ``grid``: ``{name: plots.returns_on_grid(result, ...)}`` of runs of the same length (so
    they share the steps); ``labels``: the legend entry of each name.
    """
    steps = next(iter(grid.values()))[0]
    curves = {labels[name]: values for name, (_, values) in grid.items()}
    plot_seed_curves(ax, steps, curves, xlabel="environment steps", ylabel=ylabel)


def plot_seed_bars(ax, seeds: np.ndarray, bars: dict[str, np.ndarray], ylabel: str) -> None:
    """Two bars per seed, ``bars`` ``{label: [S]}`` (nan: not solved, drawn as no bar)."""
    x = np.arange(len(seeds))
    for offset, (label, values) in zip((-0.2, 0.2), bars.items(), strict=True):
        ax.bar(x + offset, np.nan_to_num(values, nan=0.0), width=0.4, label=label)
    ax.set_xticks(x, [str(int(s)) for s in seeds])
    ax.set_xlabel("seed (no bar: not solved within the run)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)


#: Named in every summary's config line, default or not: a default that can change between
#: versions, so that a summary says on its own what trained it.
ALWAYS_NAMED = ("net_init",)


def config_changes(config: DQNConfig) -> str:
    """The fields of ``config`` that differ from ``DQNConfig()``, then ``ALWAYS_NAMED``, as
    ``"name=value, ..."``."""
    default = DQNConfig().to_dict()
    values = config.to_dict()
    changed = {k: v for k, v in values.items() if v != default[k] and k not in ALWAYS_NAMED}
    changed.update({k: values[k] for k in ALWAYS_NAMED})
    return ", ".join(f"{k}={v}" for k, v in changed.items())


def format_ci(summary: dict, key: str = "mean", digits: int = 1) -> str:
    """``"m [lo, hi]"`` from a ``stats.summarize`` dict."""
    low, high = summary[f"{key}_ci"]
    return f"{summary[key]:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"
