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
from collections.abc import Callable
from typing import Any, NamedTuple

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np

from jaxdqn.config import DQNConfig
from jaxdqn.devices import pad_index
from jaxdqn.dqn.agent import (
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
from jaxdqn.dqn.networks import QNetwork
from jaxdqn.dqn.update import Hyper
from jaxdqn.envs import record as env_record
from jaxdqn.envs.core import truncated_only
from jaxdqn.envs.from_gymnasium import HostEnv, final_observations, reset_seed
from jaxdqn.envs.resolve import ResolvedEnv
from jaxdqn.inputs import check_count
from jaxdqn.io.results import TrainResult
from jaxdqn.options import RunOptions
from jaxdqn.run import common, loop, memory


def gymnasium_reset_seed(seed: int, env_index: int = 0) -> int:
    """The seed a host-driver run of ``seed`` gives Gymnasium sub-env ``env_index`` at its
    first reset; each later reset continues that env's generator. With it, a host run's
    episodes can be replayed outside the run."""
    check_count("seed", seed, minimum=0, allow_none=False)
    check_count("env_index", env_index, minimum=0, allow_none=False)
    return reset_seed(seed, STREAM_STEP, env_index)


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


class StepStats(NamedTuple):
    """What the host reads back after a group's step: the next actions ``[..., E]`` and the
    step's ε, loss and mean Q ``[...]``, packed as one float32 row ``[..., E + 3]`` so that a
    group's step costs one device-to-host read (an action index is exact in float32)."""

    next_action: Any
    epsilon: Any
    loss: Any
    q_mean: Any

    def pack(self) -> jax.Array:
        scalars = jnp.stack([self.epsilon, self.loss, self.q_mean], axis=-1)
        return jnp.concatenate([self.next_action.astype(jnp.float32), scalars], axis=-1)

    @classmethod
    def unpack(cls, packed: np.ndarray) -> StepStats:
        num_envs = packed.shape[-1] - 3
        return cls(
            next_action=packed[..., :num_envs].astype(np.int32),
            epsilon=packed[..., num_envs],
            loss=packed[..., num_envs + 1],
            q_mean=packed[..., num_envs + 2],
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
            return s, (next_action, StepStats(next_action, eps, loss, q_mean).pack())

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
        index = pad_index(count, group)
        params = jax.tree.map(lambda x: np.asarray(x)[index], params)
        obs = np.asarray(obs)[index]
        out = [
            program(jax.tree.map(lambda x, g=g: x[g : g + group], params), obs[g : g + group])
            for g in range(0, len(index), group)
        ]
        return np.concatenate([np.asarray(o) for o in out])[:count]

    return run


def host_episode_returns(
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


def evaluate(
    result: TrainResult,
    env: ResolvedEnv,
    plan: Plan,
    episodes: int,
    seed_offset: int,
    epsilon: float = 0.0,
) -> np.ndarray:
    """Greedy returns ``[seeds, episodes]`` of every seed's final network, on host envs.

    Episode ``k`` of seed ``s`` starts from a reset seeded by ``(s, eval stream, 2**30 +
    seed_offset, k)`` and runs to the end of its first episode (at most the time limit).
    """
    host_env = env.host
    if host_env.time_limit is None:
        raise ValueError(f"{host_env.name}: evaluation needs a time limit (max_episode_steps)")
    seeds = np.asarray(result.seeds)
    group = result.config.seed_group_size
    param_bytes = sum(np.asarray(x).nbytes for x in jax.tree.leaves(result.params))
    memory.check_padding(len(seeds), group, param_bytes // max(1, len(seeds)), jax.devices()[0])
    greedy = greedy_fn(plan.network, group)
    reset_seeds = np.asarray(
        [
            [reset_seed(s, STREAM_EVAL, 2**30 + seed_offset, k) for k in range(episodes)]
            for s in seeds
        ]
    )
    venv = host_env.vector(len(seeds) * episodes)
    try:
        return host_episode_returns(
            host_env, venv, greedy, result.params, reset_seeds, host_env.time_limit, epsilon
        )
    finally:
        venv.close()


# --------------------------------------------------------------------------------------------
# The run
# --------------------------------------------------------------------------------------------


def host_plan(config: DQNConfig, host_env: HostEnv) -> Plan:
    """The plan of a run on ``host_env``. The device programs never touch the environment:
    a plan without it is their cache key."""
    return dataclasses.replace(make_plan(config, host_env, host_env.params), env=None)


def train(
    config: DQNConfig,
    env: ResolvedEnv,
    seeds: np.ndarray,
    hyper_overrides: dict[str, np.ndarray] | None,
    options: RunOptions,
) -> TrainResult:
    """Train one DQN per row of ``seeds`` on the Gymnasium environment ``env``."""
    if options.checkpoint_dir is not None or options.resume:
        raise ValueError(
            "checkpoint_dir/resume are not supported for host-stepped Gymnasium "
            "environments: their state lives in Gymnasium's Python objects"
        )
    plan = host_plan(config, env.host)
    devices = list(jax.devices() if options.devices is None else options.devices)
    state_bytes = memory.seed_state_bytes(plan, None)
    plan = memory.with_group_size(plan, len(seeds), state_bytes, devices)
    memory.check_memory(
        plan, len(seeds), None, devices[0], 1, plan.config.seed_group_size, state_bytes=state_bytes
    )
    hyper_values = common.hyper_rows(config, len(seeds), hyper_overrides)
    return loop.run(HostRun(plan, env, seeds, hyper_values, devices), options)


class HostRun:
    """The chunk loop's driver (``loop.Driver``) for a Gymnasium environment: one vector env
    on the host holds every seed's copies, and the learners run jitted, one call per group."""

    overlaps = False  # each step needs the host: nothing to overlap
    checkpoints = False  # a Gymnasium environment's state lives in Python objects

    def __init__(
        self,
        plan: Plan,
        env: ResolvedEnv,
        seeds: np.ndarray,
        hyper_values: dict[str, np.ndarray],
        devices: list[jax.Device],
    ):
        config, host_env = plan.config, env.host
        self.plan, self.config, self.host_env, self.seeds = plan, config, host_env, seeds
        self.env_id = host_env.env_id
        record = env_record.describe_gymnasium(host_env.name, host_env.kwargs)
        self.result_env = {"env": record, "env_params": None, "env_object": env.argument}
        num_seeds, group = len(seeds), config.seed_group_size
        self.index = pad_index(num_seeds, group)
        common.say_padding(num_seeds, len(self.index), f"groups of {group}")
        self.hyper_values = hyper_values
        self.learners = GroupLearners(self.plan, devices, group, len(self.index) // group)
        self.eval_returns = np.full(
            (num_seeds, self.plan.num_evals, config.eval_episodes), np.nan, np.float32
        )
        self.episode_return = np.zeros((num_seeds, config.num_envs), np.float32)
        self.episode_length = np.zeros((num_seeds, config.num_envs), np.int64)
        self.logs = self._empty_logs()
        self.venv = None
        self.eval_venv = None

    @staticmethod
    def _empty_logs() -> dict[str, list[np.ndarray]]:
        return {k: [] for k in StepLog.__dataclass_fields__}

    def per_seed(self, x: np.ndarray) -> np.ndarray:
        """Sub-env arrays ``[S * E, ...]`` as padded seed rows ``[S_pad, E, ...]``."""
        shape = (len(self.seeds), self.config.num_envs, *np.shape(x)[1:])
        return np.asarray(x).reshape(shape)[self.index]

    def start(self, history: common.History) -> int:
        """Reset every sub-env, initialise the learners, pick the first actions."""
        num_envs = self.config.num_envs
        self.venv = self.host_env.vector(len(self.seeds) * num_envs)
        seeds = [gymnasium_reset_seed(s, j) for s in self.seeds for j in range(num_envs)]
        obs, _ = self.venv.reset(seed=seeds)
        hyper = Hyper(**{k: v[self.index] for k, v in self.hyper_values.items()})
        self.blocks = self.learners.init(
            self.seeds[self.index].astype(np.int32),
            hyper,
            self.per_seed(obs.astype(self.host_env.obs_dtype)),
        )
        outs = self.learners.first_actions(self.blocks)
        self.actions_on_device = [o[0] for o in outs]
        self.action, self.eps = self.learners.join(jax.device_get(outs), len(self.seeds))
        return 0

    def submit(self, t0: int, t1: int) -> None:
        """Steps ``t0 .. t1 - 1``, with the in-loop evaluations that fall among them."""
        for t in range(t0, t1):
            self.step(t)
            if self.plan.eval_every and (t + 1) % self.plan.eval_every == 0:
                self.evaluate(t)

    def step(self, t: int) -> None:
        """Vector step ``t``: the environments on the host, then the learners."""
        num_seeds, num_envs = len(self.seeds), self.config.num_envs
        next_obs, reward, terminated, truncated, info = self.venv.step(
            self.action.reshape(-1) + self.host_env.action_start
        )
        next_obs = np.asarray(next_obs, self.host_env.obs_dtype)
        reward = np.asarray(reward, np.float32)
        terminated = np.asarray(terminated, bool)
        truncated = truncated_only(terminated, np.asarray(truncated, bool))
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
        stats = StepStats.unpack(
            self.learners.join(jax.device_get([o[1] for o in outs]), num_seeds)
        )
        self.logs["done"].append(done)
        self.logs["episode_return"].append(self.episode_return.copy())
        self.logs["episode_length"].append(self.episode_length.copy())
        self.logs["loss"].append(stats.loss)
        self.logs["q_mean"].append(stats.q_mean)
        self.logs["epsilon"].append(self.eps)
        self.action, self.eps = stats.next_action, stats.epsilon  # the next step's
        self.episode_return[done] = 0.0
        self.episode_length[done] = 0

    def _check_truncation(self, cut: np.ndarray) -> None:
        limit = self.host_env.time_limit
        if limit is not None and (cut & (self.episode_length < limit)).any():
            steps = int(self.episode_length[cut & (self.episode_length < limit)].min())
            raise ValueError(
                f"{self.host_env.name} truncated an episode after {steps} steps, before its "
                f"time limit ({limit} steps): the replay buffer's final-observation ring "
                "holds truncations only at the time limit; give the environment a "
                "max_episode_steps that is its real limit"
            )

    def evaluate(self, t: int) -> None:
        """The in-loop greedy evaluation after step ``t``."""
        c, plan = self.config, self.plan
        if self.eval_venv is None:
            count = len(self.seeds) * c.eval_episodes
            self.eval_venv = self.host_env.vector(count)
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
        self.eval_returns[:, number] = host_episode_returns(
            self.host_env, self.eval_venv, self.greedy, params, reset, plan.eval_steps
        )

    def collect(self) -> tuple[StepLog, int]:
        """The steps since the last collect, and the number of seeds diverged."""
        logs = StepLog(**{k: np.stack(v, axis=1) for k, v in self.logs.items()})
        self.logs = self._empty_logs()
        diverged = self.learners.join(
            jax.device_get([b.diverged for b in self.blocks]), len(self.seeds)
        )
        return logs, int(diverged.sum())

    def finish(self) -> dict[str, Any]:
        final = self.learners.join(
            jax.device_get(
                [
                    {"params": b.params, "diverged": b.diverged, "diverged_step": b.diverged_step}
                    for b in self.blocks
                ]
            ),
            len(self.seeds),
        )
        return final | {"eval_returns": self.eval_returns}

    def close(self) -> None:
        for venv in (self.venv, self.eval_venv):
            if venv is not None:
                venv.close()
