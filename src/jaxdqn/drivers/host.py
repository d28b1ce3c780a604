"""The host driver: Gymnasium environments stepped on the host, everything else jitted.

Every seed's copies run in one ``gymnasium.vector`` env of ``num_seeds × num_envs`` sub-envs
(sub-env ``s * num_envs + j`` is copy ``j`` of seed row ``s``). Per vector step the host
steps the env, sends every group's transition as one packed array, and one jitted call per
group runs the learner's ``train_step`` and picks the next actions. Copy ``j`` of seed ``s``
is reset once with ``SeedSequence([s, 1, j])``; device keys are the learner's, and each group
is its own call of one program, so a seed's run does not depend on the seeds beside it.
Checkpoints are not supported: a Gymnasium environment's state lives in Python objects.
"""

from __future__ import annotations

import dataclasses
import functools
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np

from jaxdqn.agents.dqn import Hyper
from jaxdqn.agents.networks import QNetwork, q_network
from jaxdqn.config import DQNConfig
from jaxdqn.drivers import common
from jaxdqn.envs.gymnasium_host import (
    DEFAULT_VECTORIZATION,
    HostEnv,
    Vectorization,
    final_observations,
    reset_seed,
)
from jaxdqn.learner import (
    STREAM_EVAL,
    STREAM_STEP,
    Plan,
    StepLog,
    Transition,
    act,
    init_state,
    make_plan,
    train_step,
)
from jaxdqn.results import TrainResult


def pack_transition(step: Transition) -> np.ndarray:
    """Every field of ``step`` as columns of one array ``[..., E, 2D + 3]`` (next obs, final
    obs, reward, terminated, truncated): one host-to-device transfer per group and step
    instead of five (``benchmarks/host_throughput.py``)."""
    dtype = np.result_type(step.next_obs.dtype, np.float32)
    return np.concatenate(
        [
            step.next_obs.astype(dtype, copy=False),
            step.final_obs.astype(dtype, copy=False),
            step.reward[..., None].astype(dtype),
            step.terminated[..., None].astype(dtype),
            step.truncated[..., None].astype(dtype),
        ],
        axis=-1,
    )


def unpack_transition(packed: jax.Array, obs_dtype: Any) -> Transition:
    """The inverse of ``pack_transition`` (inside the jitted step)."""
    dim = (packed.shape[-1] - 3) // 2
    return Transition(
        next_obs=packed[..., :dim].astype(obs_dtype),
        final_obs=packed[..., dim : 2 * dim].astype(obs_dtype),
        reward=packed[..., 2 * dim].astype(jnp.float32),
        terminated=packed[..., 2 * dim + 1] > 0.5,
        truncated=packed[..., 2 * dim + 2] > 0.5,
    )


# --------------------------------------------------------------------------------------------
# The device side: one program per group of seeds
# --------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=16)
def _group_programs(plan: Plan) -> tuple[Callable, Callable, Callable]:
    """Jitted ``(init, act, step)`` of one group of ``G`` seeds (vmapped), cached per plan so
    runs with the same shapes and schedule compile once."""

    def init_group(seeds, hyper, first_obs):
        def one(s, h, o):
            return init_state(plan, s, h, o, None, None, num_evals=0)

        return jax.vmap(one)(seeds, hyper, first_obs)

    def act_group(group, t):
        return jax.vmap(lambda s: act(plan, s, t))(group)

    def step_group(group, t, action, packed):
        def one(s, a, row):
            s, loss, q_mean = train_step(plan, s, t, a, unpack_transition(row, s.obs.dtype))
            next_action, eps = act(plan, s, t + 1)
            # One host read per group and step: [next actions (E), ε, loss, mean Q] as
            # floats (an action index is exact in float32).
            stats = jnp.concatenate(
                [next_action.astype(jnp.float32), jnp.stack([eps, loss, q_mean])]
            )
            return s, (next_action, stats)

        return jax.vmap(one)(group, action, packed)

    return jax.jit(init_group), jax.jit(act_group), jax.jit(step_group, donate_argnums=0)


class GroupLearners:
    """Every seed's device state as one pytree per group of ``G`` seeds (leaves ``[G, ...]``).

    Each group is its own call of one compiled program, on device ``g % D``: a group's replay
    buffer is updated in place (a ``lax.map`` over groups would copy every buffer at every
    step). Calls go to every group before any result is read, so the devices work at once.
    """

    def __init__(self, plan: Plan, devices: list[jax.Device], group: int, num_groups: int):
        self.group = group
        self.devices = [devices[g % len(devices)] for g in range(num_groups)]
        self._init, self._act, self._step = _group_programs(plan)

    def put(self, tree: Any) -> list[Any]:
        """Host arrays ``[S_pad, ...]`` as one tree per group on its device: one transfer."""
        count = len(self.devices)
        shaped = jax.tree.map(
            lambda x: np.asarray(x).reshape((count, self.group, *np.shape(x)[1:])), tree
        )
        groups = [jax.tree.map(lambda x, g=g: x[g], shaped) for g in range(count)]
        return jax.device_put(groups, self.devices)

    @staticmethod
    def join(groups: list[Any], count: int) -> Any:
        """Per-group host trees ``[G, ...]`` back to ``[count, ...]`` (padding dropped)."""
        return jax.tree.map(lambda *xs: np.concatenate(xs)[:count], *groups)

    def init(self, seeds: np.ndarray, hyper: Hyper, first_obs: np.ndarray) -> list[Any]:
        return [self._init(*args) for args in self.put((seeds, hyper, first_obs))]

    def first_actions(self, groups: list[Any]) -> list[Any]:
        return [self._act(g, np.int32(0)) for g in groups]

    def step(
        self, groups: list[Any], t: int, actions: list[Any], transitions: list[Any]
    ) -> tuple[list[Any], list[Any]]:
        outs = [
            self._step(g, np.int32(t), a, tr)
            for g, a, tr in zip(groups, actions, transitions, strict=True)
        ]
        return [o[0] for o in outs], [o[1] for o in outs]


# --------------------------------------------------------------------------------------------
# Greedy evaluation on host environments
# --------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=16)
def _greedy_program(network: QNetwork) -> Callable:
    return jax.jit(jax.vmap(lambda p, o: network.apply(p, o).argmax(-1)))


def greedy_fn(network: QNetwork, group: int) -> Callable:
    """``(params [S, ...], obs [S, K, D]) -> actions [S, K]``, one compiled call per group of
    ``group`` seeds (padded), so a seed's actions do not depend on the seeds beside it."""
    program = _greedy_program(network)

    def run(params, obs):
        count = obs.shape[0]
        index = common.pad_index(count, group)
        params = jax.tree.map(lambda x: np.asarray(x)[index], params)
        obs = np.asarray(obs)[index]
        out = [
            program(jax.tree.map(lambda x, g=g: x[g : g + group], params), obs[g : g + group])
            for g in range(0, len(index), group)
        ]
        return np.concatenate([np.asarray(o) for o in out])[:count]

    return run


def greedy_returns(
    host_env: HostEnv,
    venv: gymnasium.vector.VectorEnv,
    greedy: Callable,
    params: Any,
    reset_seeds: np.ndarray,
    max_steps: int,
    epsilon: float = 0.0,
) -> np.ndarray:
    """Undiscounted return ``[S, K]`` of one greedy (``epsilon``: ε-greedy) episode per
    sub-env of ``venv`` (``S × K`` sub-envs, sub-env ``s * K + k`` reset with
    ``reset_seeds[s, k]``; exploration draws from a generator seeded by them)."""
    num_seeds, episodes = reset_seeds.shape
    explore_rng = np.random.default_rng([int(x) for x in reset_seeds.reshape(-1)])
    obs, _ = venv.reset(seed=[int(x) for x in reset_seeds.reshape(-1)])
    total = np.zeros(num_seeds * episodes, np.float64)
    running = np.ones(num_seeds * episodes, bool)
    for _ in range(max_steps):
        shaped = np.asarray(obs, host_env.obs_dtype).reshape((num_seeds, episodes, -1))
        actions = greedy(params, shaped).reshape(-1)
        if epsilon:
            explore = explore_rng.random(actions.shape) < epsilon
            actions = np.where(
                explore, explore_rng.integers(0, host_env.num_actions, actions.shape), actions
            )
        obs, reward, terminated, truncated, _ = venv.step(actions + host_env.action_start)
        total += np.where(running, reward, 0.0)
        running &= ~(np.asarray(terminated) | np.asarray(truncated))
        if not running.any():
            break
    return total.reshape((num_seeds, episodes)).astype(np.float32)


def network_for(config: DQNConfig, host_env: HostEnv) -> QNetwork:
    return q_network(config, host_env.num_actions, image=False)


def evaluate_host(
    result: TrainResult,
    host_env: HostEnv,
    episodes: int = 10,
    *,
    seed_offset: int = 0,
    vectorization: Vectorization = DEFAULT_VECTORIZATION,
    epsilon: float = 0.0,
) -> np.ndarray:
    """Greedy returns ``[seeds, episodes]`` of every seed's final network, on host envs.

    Episode ``k`` of seed ``s`` starts from a reset seeded by ``(s, eval stream, 2**30 +
    seed_offset, k)`` and runs to the end of its first episode (at most the time limit).
    """
    if host_env.time_limit is None:
        raise ValueError(f"{host_env.name}: evaluation needs a time limit (max_episode_steps)")
    greedy = greedy_fn(network_for(result.config, host_env), result.config.seed_group_size)
    seeds = np.asarray(result.seeds)
    reset_seeds = np.asarray(
        [
            [reset_seed(s, STREAM_EVAL, 2**30 + seed_offset, k) for k in range(episodes)]
            for s in seeds
        ]
    )
    venv = host_env.vector(len(seeds) * episodes, vectorization)
    try:
        return greedy_returns(
            host_env, venv, greedy, result.params, reset_seeds, host_env.time_limit, epsilon
        )
    finally:
        venv.close()


def q_values_host(result: TrainResult, obs: Any, host_env: HostEnv) -> np.ndarray:
    """Every seed's final ``Q(obs)``: ``obs [..., D] -> [S, ..., num_actions]``."""
    network = network_for(result.config, host_env)
    fn = jax.jit(jax.vmap(network.apply, in_axes=(0, None)))
    return np.asarray(fn(result.params, jnp.asarray(obs, host_env.obs_dtype)))


# --------------------------------------------------------------------------------------------
# The run
# --------------------------------------------------------------------------------------------


class _HostRun:
    """One host-driven run: the vector env, the group learners and the host's records."""

    def __init__(self, config, host_env, seeds, hyper_overrides, devices, log_interval):
        self.config, self.host_env, self.seeds = config, host_env, seeds
        num_seeds, group = len(seeds), config.seed_group_size
        self.index = common.pad_index(num_seeds, group)
        common.say_padding(num_seeds, len(self.index), f"groups of {group}")
        self.hyper_values = common.hyper_rows(config, num_seeds, hyper_overrides)
        # The device programs never touch the environment: a plan without it is their key.
        self.plan = dataclasses.replace(make_plan(config, host_env, host_env.params), env=None)
        devices = list(jax.devices() if devices is None else devices)
        if not devices:
            raise ValueError("devices must not be empty")
        common.check_memory(self.plan, len(self.index), None, devices[0], 1)
        self.learners = GroupLearners(self.plan, devices, group, len(self.index) // group)
        self.history = common.History(
            num_seeds,
            config.num_iterations,
            common.log_every(config, log_interval),
            config.num_envs,
        )
        self.eval_returns = np.full(
            (num_seeds, self.plan.num_evals, config.eval_episodes), np.nan, np.float32
        )
        self.episode_return = np.zeros((num_seeds, config.num_envs), np.float32)
        self.episode_length = np.zeros((num_seeds, config.num_envs), np.int64)
        self.logs = self._empty_logs()
        self.eval_venv = None

    @staticmethod
    def _empty_logs() -> dict[str, list[np.ndarray]]:
        return {k: [] for k in StepLog.__dataclass_fields__}

    def per_seed(self, x: np.ndarray) -> np.ndarray:
        """Sub-env arrays ``[S * E, ...]`` as padded seed rows ``[S_pad, E, ...]``."""
        shape = (len(self.seeds), self.config.num_envs, *np.shape(x)[1:])
        return np.asarray(x).reshape(shape)[self.index]

    def start(self, venv) -> None:
        """Reset every sub-env, initialise the learners, pick the first actions."""
        num_envs = self.config.num_envs
        seeds = [reset_seed(s, STREAM_STEP, j) for s in self.seeds for j in range(num_envs)]
        obs, _ = venv.reset(seed=seeds)
        hyper = Hyper(**{k: v[self.index] for k, v in self.hyper_values.items()})
        self.blocks = self.learners.init(
            self.seeds[self.index].astype(np.int32),
            hyper,
            self.per_seed(obs.astype(self.host_env.obs_dtype)),
        )
        outs = self.learners.first_actions(self.blocks)
        self.actions_on_device = [o[0] for o in outs]
        self.action, self.eps = self.learners.join(jax.device_get(outs), len(self.seeds))

    def step(self, venv, t: int) -> None:
        """Vector step ``t``: the environments on the host, then the learners."""
        num_seeds, num_envs = len(self.seeds), self.config.num_envs
        next_obs, reward, terminated, truncated, info = venv.step(
            self.action.reshape(-1) + self.host_env.action_start
        )
        next_obs = np.asarray(next_obs, self.host_env.obs_dtype)
        reward = np.asarray(reward, np.float32)
        terminated = np.asarray(terminated, bool)
        truncated = np.asarray(truncated, bool) & ~terminated
        # Host-side episode records (the device keeps its own counters for ε decay).
        self.episode_return += reward.reshape(num_seeds, num_envs)
        self.episode_length += 1
        done = (terminated | truncated).reshape(num_seeds, num_envs)
        self._check_truncation(truncated.reshape(num_seeds, num_envs))
        step = Transition(
            *map(self.per_seed, (next_obs, final_observations(next_obs, info), reward)),
            self.per_seed(terminated),
            self.per_seed(truncated),
        )
        self.blocks, outs = self.learners.step(
            self.blocks, t, self.actions_on_device, self.learners.put(pack_transition(step))
        )
        self.actions_on_device = [o[0] for o in outs]
        stats = self.learners.join(jax.device_get([o[1] for o in outs]), num_seeds)
        self.logs["done"].append(done)
        self.logs["episode_return"].append(self.episode_return.copy())
        self.logs["episode_length"].append(self.episode_length.copy())
        self.logs["loss"].append(stats[:, num_envs + 1])
        self.logs["q_mean"].append(stats[:, num_envs + 2])
        self.logs["epsilon"].append(self.eps)
        self.action = stats[:, :num_envs].astype(np.int32)  # the next step's actions
        self.eps = stats[:, num_envs]
        self.episode_return[done] = 0.0
        self.episode_length[done] = 0

    def _check_truncation(self, cut: np.ndarray) -> None:
        limit = self.host_env.time_limit
        if limit is not None and (cut & (self.episode_length < limit)).any():
            raise RuntimeError(
                f"{self.host_env.name} truncated an episode before its time limit "
                f"({limit} steps): the replay buffer's final-observation ring "
                "assumes truncations only at the time limit"
            )

    def evaluate(self, t: int, vectorization: Vectorization) -> None:
        """The in-loop greedy evaluation after step ``t``."""
        c, plan = self.config, self.plan
        if self.eval_venv is None:
            count = len(self.seeds) * c.eval_episodes
            self.eval_venv = self.host_env.vector(count, vectorization)
            self.greedy = greedy_fn(plan.network, c.seed_group_size)
        number = (t + 1) // plan.eval_every - 1
        params = self.learners.join(
            jax.device_get([b.params for b in self.blocks]), len(self.seeds)
        )
        reset = np.asarray(
            [
                [reset_seed(s, STREAM_EVAL, number, k) for k in range(c.eval_episodes)]
                for s in self.seeds
            ]
        )
        self.eval_returns[:, number] = greedy_returns(
            self.host_env, self.eval_venv, self.greedy, params, reset, plan.eval_steps
        )

    def flush(self, chunk_start: int) -> int:
        """Move the steps since ``chunk_start`` into the history; the number diverged."""
        logs = StepLog(**{k: np.stack(v, axis=1) for k, v in self.logs.items()})
        self.history.add(logs, chunk_start)
        self.logs = self._empty_logs()
        diverged = self.learners.join(
            jax.device_get([b.diverged for b in self.blocks]), len(self.seeds)
        )
        return int(diverged.sum())

    def final(self) -> dict[str, Any]:
        return self.learners.join(
            jax.device_get(
                [
                    {"params": b.params, "diverged": b.diverged, "diverged_step": b.diverged_step}
                    for b in self.blocks
                ]
            ),
            len(self.seeds),
        )


def train_host(
    config: DQNConfig,
    host_env: HostEnv,
    seeds: np.ndarray,
    hyper_overrides: dict[str, np.ndarray] | None = None,
    *,
    devices: Sequence[jax.Device] | None = None,
    log_interval: int | None = None,
    progress: bool = True,
    callback: Callable[[int], None] | None = None,
    vectorization: Vectorization = DEFAULT_VECTORIZATION,
    tensorboard: Any = None,
) -> TrainResult:
    """Train one DQN per row of ``seeds`` on a host-stepped Gymnasium environment.

    ``vectorization``: ``"sync"`` (``SyncVectorEnv``, the default) or ``"async"``
    (``AsyncVectorEnv``, one worker process per sub-env).
    """
    if vectorization not in ("sync", "async"):
        raise ValueError(f"vectorization must be 'sync' or 'async', got {vectorization!r}")
    run = _HostRun(
        config, host_env, np.asarray(seeds, np.int64), hyper_overrides, devices, log_interval
    )
    iterations, num_envs = config.num_iterations, config.num_envs
    chunk = max(1, iterations // 20)
    venv = host_env.vector(len(seeds) * num_envs, vectorization)
    bar = common.Progress(config.total_timesteps, len(seeds), progress)
    wall_start = time.perf_counter()
    steps_done = 0
    try:
        bar.compiling()
        run.start(venv)
        chunk_start = 0
        for t in range(iterations):
            run.step(venv, t)
            steps_done = (t + 1) * num_envs
            if run.plan.eval_every and (t + 1) % run.plan.eval_every == 0:
                run.evaluate(t, vectorization)
            if t + 1 - chunk_start == chunk or t == iterations - 1:
                num_diverged = run.flush(chunk_start)
                if tensorboard is not None:
                    tensorboard.write(run.history, common.log_steps(run.history, config), t + 1)
                chunk_start = t + 1
                bar.update(steps_done, run.history.recent_return(), num_diverged)
                if callback is not None:
                    callback(steps_done)
    except KeyboardInterrupt:
        bar.close()
        print(f"jaxdqn: interrupted at step {steps_done:,}", file=sys.stderr)
        raise
    finally:
        venv.close()
        if run.eval_venv is not None:
            run.eval_venv.close()
    bar.close()
    if tensorboard is not None:
        eval_steps = (np.arange(run.plan.num_evals) + 1) * run.plan.eval_every * num_envs
        tensorboard.write_evaluations(eval_steps, run.eval_returns.mean(-1))
    return common.make_result(
        env_id=host_env.env_id,
        plan=run.plan,
        seeds=run.seeds,
        history=run.history,
        final=run.final(),
        eval_returns=run.eval_returns,
        hyperparams=run.hyper_values,
        wall_time=time.perf_counter() - wall_start,
    )
