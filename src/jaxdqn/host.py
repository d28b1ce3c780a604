"""DQN on any Gymnasium environment: environments on the host, everything else jitted.

``train_host`` (reached through ``jaxdqn.train(config, "gymnasium:<id>", seeds=...)``) runs
every seed's copies of a Gymnasium environment in *one* ``gymnasium.vector`` env of
``num_seeds × num_envs`` sub-envs (sub-env ``s * num_envs + j`` is copy ``j`` of seed row
``s``), while acting, the replay buffer, the updates and the target network stay on the
device, vmapped over seeds in groups of ``config.seed_group_size`` exactly as in
``jaxdqn.train`` (the same ``RunnerState``, ``_learn``, buffer and loss).

One vector step ``t`` of the host loop:

1. the host steps the vector env with the actions it holds (``device_get``, one per step);
2. it packs next observations, final observations, rewards and flags of every seed into one
   array per seed group (``pack_transition``) and moves them with one ``device_put``;
3. one jitted call per device stores transition ``t`` in each seed's buffer, maybe learns
   (same schedule as ``train.iteration``: ``learning_starts``, ``train_freq``,
   ``gradient_steps``, ``target_update_interval`` with ``tau``, the divergence freeze), and
   picks the actions of step ``t + 1`` with the updated network.

Autoreset: the vector env uses ``AutoresetMode.SAME_STEP``. The step that ends an episode
returns the *reset* observation of the next episode as its observation and the observation
the episode ended in as ``info["final_obs"]`` (masked by ``info["_final_obs"]``): exactly
``buffer.add(next_obs=<reset obs>, final_obs=<final obs>)``, so a truncated transition
bootstraps from its final observation and no step is wasted on a reset (``NEXT_STEP``, the
Gymnasium 1.x default, would spend one action-ignoring step per episode, which the
per-step buffer rows cannot skip for one copy). Terminated and truncated stay apart
(``truncated & ~terminated``: a ``TimeLimit`` that ends an episode terminating on its last
step reports both).

Seeding: copy ``j`` of seed ``s`` is reset once with ``SeedSequence([s, 1, j])``; later
episodes draw from that sub-env's own Gymnasium RNG. Device keys are ``train.py``'s
(``fold_in(key(s), t)``), and the per-device batch is always whole groups of the same size,
so a seed's run does not depend on which seeds run beside it (tested bit for bit).

Checkpoints are not supported here: a Gymnasium environment's state lives in Python objects
(Box2D worlds) that cannot be saved and restored.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import sys
import time
import types
from collections.abc import Callable, Sequence
from typing import Any, Literal

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv

from jaxdqn.agents.dqn import Hyper
from jaxdqn.agents.networks import QNetwork, q_network
from jaxdqn.config import DQNConfig
from jaxdqn.results import TrainResult
from jaxdqn.train import (
    _STREAM_EVAL,
    _STREAM_STEP,
    Plan,
    RunnerState,
    StepLog,
    _History,
    _Progress,
    act,
    fresh_state,
    make_plan,
    observe,
)

PREFIX = "gymnasium:"
Vectorization = Literal["sync", "async"]
# "sync": no worker processes, and it runs environments registered only in the calling
# process. Measured on the 2-core CPU (benchmarks/host_throughput.py --steps 4000, once the
# transfers were packed), async/sync was 0.43x (LunarLander-v3) and 0.53x (Acrobot-v1) at 10
# seeds, 0.51x and 0.42x at 64: with two cores, worker processes only add IPC.
DEFAULT_VECTORIZATION: Vectorization = "sync"


# --------------------------------------------------------------------------------------------
# Environment specs
# --------------------------------------------------------------------------------------------


def is_gymnasium_spec(env: Any) -> bool:
    """``"gymnasium:<id>"`` (optionally followed by JSON kwargs) or ``("gymnasium:<id>", {...})``."""
    if isinstance(env, str):
        return env.startswith(PREFIX)
    return (
        isinstance(env, tuple)
        and len(env) == 2
        and isinstance(env[0], str)
        and env[0].startswith(PREFIX)
        and isinstance(env[1], dict)
    )


def parse_spec(env: Any) -> tuple[str, dict[str, Any]]:
    """``(gymnasium id, make kwargs)`` of a spec; see ``is_gymnasium_spec``."""
    if not is_gymnasium_spec(env):
        raise ValueError(
            f"env must be 'gymnasium:<id>' or ('gymnasium:<id>', {{kwargs}}), got {env!r}"
        )
    if isinstance(env, tuple):
        name, kwargs = env[0][len(PREFIX) :], dict(env[1])
    else:
        name, _, rest = env[len(PREFIX) :].partition(" ")
        try:
            kwargs = json.loads(rest) if rest.strip() else {}
        except json.JSONDecodeError as error:
            raise ValueError(f"{env!r}: the text after the id must be JSON kwargs") from error
    if not name:
        raise ValueError(f"{env!r}: no Gymnasium id after {PREFIX!r}")
    return name, kwargs


def spec_id(name: str, kwargs: dict[str, Any]) -> str:
    """The ``TrainResult.env_id`` of a spec: the id, then its kwargs as JSON when they have any.

    Kwargs that JSON cannot hold are left out; pass ``env=`` to ``evaluate`` then.
    """
    if not kwargs:
        return PREFIX + name
    try:
        return f"{PREFIX}{name} {json.dumps(kwargs, sort_keys=True)}"
    except TypeError:
        return PREFIX + name


@dataclasses.dataclass(frozen=True)
class HostEnv:
    """What the learner needs to know about a Gymnasium environment, read from one copy."""

    name: str
    kwargs: dict[str, Any]
    obs_shape: tuple[int, ...]
    obs_dtype: Any  # numpy dtype the device stores observations in
    num_actions: int
    action_start: int  # Discrete(n, start): actions sent to the env are start + index
    time_limit: int | None  # spec.max_episode_steps

    @property
    def env_id(self) -> str:
        return spec_id(self.name, self.kwargs)

    # The two methods ``train.make_plan`` reads from an environment.
    def observation_space(self, params: Any = None) -> Any:
        return types.SimpleNamespace(shape=self.obs_shape, dtype=self.obs_dtype)

    @property
    def params(self) -> Any:
        """Stand-in env params: ``make_plan`` reads the time limit from them."""
        if self.time_limit is None:
            return types.SimpleNamespace()
        return types.SimpleNamespace(max_steps_in_episode=self.time_limit)

    def factory(self) -> Callable[[], gymnasium.Env]:
        return functools.partial(gymnasium.make, self.name, **self.kwargs)

    def vector(self, count: int, vectorization: Vectorization) -> gymnasium.vector.VectorEnv:
        fns = [self.factory()] * count
        if vectorization == "async":
            # "spawn": forking a process that runs JAX's threads can deadlock. Spawned workers
            # re-import the environment, so its id must be registered by an importable module.
            return AsyncVectorEnv(fns, context="spawn", autoreset_mode=AutoresetMode.SAME_STEP)
        return SyncVectorEnv(fns, autoreset_mode=AutoresetMode.SAME_STEP)


def inspect_env(env: Any) -> HostEnv:
    """Make one copy, check its spaces, close it. Refuses (``ValueError``) what DQN cannot run."""
    name, kwargs = parse_spec(env)
    try:
        probe = gymnasium.make(name, **kwargs)
    except gymnasium.error.Error as error:
        raise ValueError(f"gymnasium.make({name!r}) failed: {error}") from error
    try:
        action_space, obs_space = probe.action_space, probe.observation_space
        limit = probe.spec.max_episode_steps if probe.spec is not None else None
    finally:
        probe.close()
    if not isinstance(action_space, spaces.Discrete):
        raise ValueError(
            f"{name}: DQN needs a Discrete action space, got {action_space!r} "
            f"({type(action_space).__name__})"
        )
    if not isinstance(obs_space, spaces.Box) or len(obs_space.shape) != 1:
        raise ValueError(
            f"{name}: the host trainer needs a flat Box observation space (shape [D]), got "
            f"{obs_space!r} ({type(obs_space).__name__})"
        )
    dtype = np.dtype(np.uint8) if obs_space.dtype == np.uint8 else np.dtype(np.float32)
    return HostEnv(
        name=name,
        kwargs=kwargs,
        obs_shape=tuple(int(d) for d in obs_space.shape),
        obs_dtype=dtype,
        num_actions=int(action_space.n),
        action_start=int(action_space.start),
        time_limit=int(limit) if limit else None,
    )


def _reset_seed(*parts: int) -> int:
    """A 32-bit reset seed that depends on ``parts`` alone."""
    return int(np.random.SeedSequence([int(p) for p in parts]).generate_state(1, np.uint32)[0])


def _final_observations(next_obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
    """The observation each sub-env's step reached (``SAME_STEP``: before its reset)."""
    final = np.array(next_obs, copy=True)
    mask = info.get("_final_obs")
    if mask is not None and mask.any():
        final[mask] = np.stack([info["final_obs"][i] for i in np.flatnonzero(mask)])
    return final


# --------------------------------------------------------------------------------------------
# The device side: one seed's functions, then groups
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Transition:
    """One vector step of every seed row, as the host sends it (leaves ``[..., E, ...]``)."""

    next_obs: np.ndarray  # [E, D] observation the next action is taken in (after a reset)
    final_obs: np.ndarray  # [E, D] observation the step reached (before a reset)
    reward: np.ndarray  # [E] float32
    terminated: np.ndarray  # [E] bool
    truncated: np.ndarray  # [E] bool


def pack_transition(step: Transition) -> np.ndarray:
    """Every field of ``step`` as columns of one array ``[..., E, 2D + 3]`` (next obs, final
    obs, reward, terminated, truncated): one host-to-device transfer per group and step
    instead of five (with the step counter as a NumPy scalar, 1.7x the env-steps/s of 10
    LunarLander seeds: 2,380 against 1,400, measured side by side on the shared 2-core CPU)."""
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


jax.tree_util.register_dataclass(
    Transition,
    data_fields=["next_obs", "final_obs", "reward", "terminated", "truncated"],
    meta_fields=[],
)


def init_seed(plan: Plan, seed: jax.Array, hyper: Hyper, first_obs: jax.Array) -> RunnerState:
    """``train.init_seed`` with the first observations ``[E, D]`` from the host's reset:
    the same network and optimizer; the environments and their evaluation live on the host."""
    return fresh_state(plan, seed, hyper, first_obs, None, None, num_evals=0)


@functools.lru_cache(maxsize=16)
def _group_programs(plan: Plan) -> tuple[Callable, Callable, Callable]:
    """Jitted ``(init, act, step)`` of one group of ``G`` seeds (vmapped), cached per plan so
    runs with the same shapes and schedule compile once."""

    def init_group(seeds, hyper, first_obs):
        return jax.vmap(lambda s, h, o: init_seed(plan, s, h, o))(seeds, hyper, first_obs)

    def act_group(group, t):
        return jax.vmap(lambda s: act(plan, s, t))(group)

    def step_group(group, t, action, packed):
        def one(s, a, row):
            step = unpack_transition(row, s.obs.dtype)
            s, loss, q_mean = observe(
                plan,
                s,
                t,
                a,
                step.next_obs,
                step.final_obs,
                step.reward,
                step.terminated,
                step.truncated,
            )
            next_action, eps = act(plan, s, t + 1)
            # One host read per group and step: [next actions (E), ε, loss, mean Q] as
            # floats (an action index is exact in float32).
            stats = jnp.concatenate(
                [next_action.astype(jnp.float32), jnp.stack([eps, loss, q_mean])]
            )
            return s, (next_action, stats)

        return jax.vmap(one)(group, action, packed)

    return jax.jit(init_group), jax.jit(act_group), jax.jit(step_group, donate_argnums=0)


class _GroupLearners:
    """Every seed's device state as one pytree per group of ``G`` seeds (leaves ``[G, ...]``).

    Each group is its own call of one compiled program, on device ``g % D``: a seed's
    numbers depend neither on how many groups run nor on the device count, and a group's
    replay buffer is updated in place (a ``lax.map`` over groups inside one call would copy
    every buffer at every step). Calls go to every group before any result is read, so the
    devices work at once.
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


def _greedy_fn(network: QNetwork, group: int) -> Callable:
    """``(params [S, ...], obs [S, K, D]) -> actions [S, K]``, one compiled call per group of
    ``group`` seeds (padded), so a seed's actions do not depend on the seeds beside it."""
    program = _greedy_program(network)

    def run(params, obs):
        count = obs.shape[0]
        index = _pad_index(count, group)
        params = jax.tree.map(lambda x: np.asarray(x)[index], params)
        obs = np.asarray(obs)[index]
        out = [
            program(jax.tree.map(lambda x, g=g: x[g : g + group], params), obs[g : g + group])
            for g in range(0, len(index), group)
        ]
        return np.concatenate([np.asarray(o) for o in out])[:count]

    return run


def _greedy_returns(
    host_env: HostEnv,
    venv: gymnasium.vector.VectorEnv,
    greedy: Callable,
    params: Any,
    reset_seeds: np.ndarray,
    max_steps: int,
) -> np.ndarray:
    """Undiscounted return ``[S, K]`` of one greedy episode per sub-env of ``venv``
    (``S × K`` sub-envs, sub-env ``s * K + k`` reset with ``reset_seeds[s, k]``)."""
    num_seeds, episodes = reset_seeds.shape
    obs, _ = venv.reset(seed=[int(x) for x in reset_seeds.reshape(-1)])
    total = np.zeros(num_seeds * episodes, np.float64)
    running = np.ones(num_seeds * episodes, bool)
    for _ in range(max_steps):
        shaped = np.asarray(obs, host_env.obs_dtype).reshape((num_seeds, episodes, -1))
        actions = greedy(params, shaped).reshape(-1) + host_env.action_start
        obs, reward, terminated, truncated, _ = venv.step(actions)
        total += np.where(running, reward, 0.0)
        running &= ~(np.asarray(terminated) | np.asarray(truncated))
        if not running.any():
            break
    return total.reshape((num_seeds, episodes)).astype(np.float32)


def network_for(config: DQNConfig, host_env: HostEnv) -> QNetwork:
    return q_network(config, host_env.num_actions, image=False)


def evaluate_host(
    result: TrainResult,
    episodes: int = 10,
    *,
    env: Any = None,
    seed_offset: int = 0,
    vectorization: Vectorization = DEFAULT_VECTORIZATION,
) -> np.ndarray:
    """Greedy returns ``[seeds, episodes]`` of every seed's final network, on host envs.

    ``env`` defaults to ``result.env_id``. Episode ``k`` of seed ``s`` starts from a reset
    seeded by ``(s, eval stream, 2**30 + seed_offset, k)`` and runs to the end of its first
    episode (at most the environment's time limit).
    """
    if not isinstance(episodes, int) or isinstance(episodes, bool) or episodes < 1:
        raise ValueError(f"episodes must be a positive int, got {episodes!r}")
    host_env = inspect_env(result.env_id if env is None else env)
    if host_env.time_limit is None:
        raise ValueError(f"{host_env.name}: evaluation needs a time limit (max_episode_steps)")
    greedy = _greedy_fn(network_for(result.config, host_env), result.config.seed_group_size)
    seeds = np.asarray(result.seeds)
    reset_seeds = np.asarray(
        [
            [_reset_seed(s, _STREAM_EVAL, 2**30 + seed_offset, k) for k in range(episodes)]
            for s in seeds
        ]
    )
    venv = host_env.vector(len(seeds) * episodes, vectorization)
    try:
        return _greedy_returns(
            host_env, venv, greedy, result.params, reset_seeds, host_env.time_limit
        )
    finally:
        venv.close()


def q_values_host(result: TrainResult, obs: Any, env: Any = None) -> np.ndarray:
    """Every seed's final ``Q(obs)``: ``obs [..., D] -> [S, ..., num_actions]``."""
    host_env = inspect_env(result.env_id if env is None else env)
    network = network_for(result.config, host_env)
    fn = jax.jit(jax.vmap(network.apply, in_axes=(0, None)))
    return np.asarray(fn(result.params, jnp.asarray(obs, host_env.obs_dtype)))


# --------------------------------------------------------------------------------------------
# The run
# --------------------------------------------------------------------------------------------


def _stack_logs(logs: dict[str, list[np.ndarray]]) -> StepLog:
    """Per-step host records (each ``[S, ...]``) as a ``StepLog`` of ``[S, L, ...]``."""
    return StepLog(**{k: np.stack(v, axis=1) for k, v in logs.items()})


def _pad_index(count: int, multiple: int) -> np.ndarray:
    """Row indices ``[padded]``: ``0 .. count-1`` then the last row repeated (train.py's pad)."""
    padded = -(-count // multiple) * multiple
    return np.minimum(np.arange(padded), count - 1)


def train_host(
    config: DQNConfig,
    env: Any,
    seed_values: Sequence[int] | np.ndarray,
    *,
    devices: Sequence[jax.Device] | None = None,
    log_interval: int | None = None,
    progress: bool = True,
    checkpoint_dir: Any = None,
    resume: bool = False,
    callback: Callable[[int], None] | None = None,
    vectorization: Vectorization = DEFAULT_VECTORIZATION,
) -> TrainResult:
    """Train one DQN per seed on a host-stepped Gymnasium environment.

    Args:
      config: the run's hyperparameters (as for ``jaxdqn.train``).
      env: ``"gymnasium:<id>"`` or ``("gymnasium:<id>", {gymnasium.make kwargs})``; the
        environment needs a ``Discrete`` action space and a flat ``Box`` observation.
      seed_values: distinct seeds, one run each.
      devices: devices to spread the seed groups over (default: all local devices).
      log_interval: environment steps per bin of the logged loss / Q / ε curves.
      progress: draw a progress line on stderr.
      checkpoint_dir, resume: not supported for host environments (refused).
      callback: called with the environment step count after every twentieth of the run.
      vectorization: ``"sync"`` (``SyncVectorEnv``, the default: faster here) or
        ``"async"`` (``AsyncVectorEnv``, one worker process per sub-env).
    """
    if not isinstance(config, DQNConfig):
        raise ValueError(f"config must be a DQNConfig, got {type(config).__name__}")
    if vectorization not in ("sync", "async"):
        raise ValueError(f"vectorization must be 'sync' or 'async', got {vectorization!r}")
    if checkpoint_dir is not None or resume:
        raise ValueError(
            "checkpoint_dir/resume are not supported for host-stepped Gymnasium environments: "
            "their state lives in Gymnasium's Python objects and cannot be restored"
        )
    seed_values = np.asarray(seed_values, np.int64)
    host_env = inspect_env(env)
    plan = make_plan(config, host_env, host_env.params)
    num_seeds = len(seed_values)
    num_envs = config.num_envs
    iterations = config.num_iterations
    group = config.seed_group_size

    devices = list(jax.devices() if devices is None else devices)
    if not devices:
        raise ValueError("devices must not be empty")
    num_groups = -(-num_seeds // group)
    index = _pad_index(num_seeds, group)
    num_padded = len(index)
    if num_padded != num_seeds:
        print(
            f"jaxdqn: {num_seeds} seeds padded to {num_padded} "
            f"(groups of {group}); the padding is dropped",
            file=sys.stderr,
        )

    hyper_values = {
        name: np.full(num_seeds, getattr(config, name), np.float32)
        for name in Hyper.__dataclass_fields__
    }
    hyper = Hyper(**{k: v[index] for k, v in hyper_values.items()})
    # The device programs never touch the environment: a plan without it is their cache key.
    plan = dataclasses.replace(plan, env=None)
    learners = _GroupLearners(plan, devices, group, num_groups)
    log_every = max(1, (log_interval // num_envs) if log_interval else iterations // 500)
    history = _History(num_seeds, iterations, log_every, num_envs)
    chunk = max(1, iterations // 20)
    time_limit = host_env.time_limit
    obs_dtype = host_env.obs_dtype
    eval_returns = np.full((num_seeds, plan.num_evals, config.eval_episodes), np.nan, np.float32)

    def per_seed(x: np.ndarray) -> np.ndarray:
        """Sub-env arrays ``[S * E, ...]`` as padded seed rows ``[S_pad, E, ...]``."""
        return np.asarray(x).reshape((num_seeds, num_envs, *np.shape(x)[1:]))[index]

    venv = host_env.vector(num_seeds * num_envs, vectorization)
    steps_done = 0
    eval_venv = None
    greedy = None
    bar = _Progress(config.total_timesteps, num_seeds, progress)
    wall_start = time.perf_counter()
    try:
        reset_seeds = [
            _reset_seed(s, _STREAM_STEP, j) for s in seed_values for j in range(num_envs)
        ]
        obs, _ = venv.reset(seed=reset_seeds)
        blocks = learners.init(
            seed_values[index].astype(np.int32), hyper, per_seed(obs.astype(obs_dtype))
        )
        outs = learners.first_actions(blocks)
        actions_on_device = [o[0] for o in outs]
        step_action, step_eps = learners.join(jax.device_get(outs), num_seeds)
        episode_return = np.zeros((num_seeds, num_envs), np.float32)
        episode_length = np.zeros((num_seeds, num_envs), np.int64)
        logs: dict[str, list[np.ndarray]] = {k: [] for k in StepLog.__dataclass_fields__}
        chunk_start = 0
        for t in range(iterations):
            next_obs, reward, terminated, truncated, info = venv.step(
                step_action.reshape(-1) + host_env.action_start
            )
            next_obs = np.asarray(next_obs, obs_dtype)
            final_obs = _final_observations(next_obs, info)
            reward = np.asarray(reward, np.float32)
            terminated = np.asarray(terminated, bool)
            truncated = np.asarray(truncated, bool) & ~terminated

            # Host-side episode records (the device keeps its own counters for ε decay).
            episode_return += reward.reshape(num_seeds, num_envs)
            episode_length += 1
            done = (terminated | truncated).reshape(num_seeds, num_envs)
            cut = truncated.reshape(num_seeds, num_envs)
            if time_limit is not None and (cut & (episode_length < time_limit)).any():
                raise RuntimeError(
                    f"{host_env.name} truncated an episode before its time limit "
                    f"({time_limit} steps): the replay buffer's final-observation ring "
                    "assumes truncations only at the time limit"
                )

            transition = Transition(
                next_obs=per_seed(next_obs),
                final_obs=per_seed(final_obs),
                reward=per_seed(reward),
                terminated=per_seed(terminated),
                truncated=per_seed(truncated),
            )
            blocks, outs = learners.step(
                blocks, t, actions_on_device, learners.put(pack_transition(transition))
            )
            actions_on_device = [o[0] for o in outs]
            stats = learners.join(jax.device_get([o[1] for o in outs]), num_seeds)
            loss, q_mean = stats[:, num_envs + 1], stats[:, num_envs + 2]

            logs["done"].append(done)
            logs["episode_return"].append(episode_return.copy())
            logs["episode_length"].append(episode_length.copy())
            logs["loss"].append(loss)
            logs["q_mean"].append(q_mean)
            logs["epsilon"].append(step_eps)
            step_action = stats[:, :num_envs].astype(np.int32)  # the next step's actions
            step_eps = stats[:, num_envs]
            episode_return[done] = 0.0
            episode_length[done] = 0
            steps_done = (t + 1) * num_envs

            if plan.eval_every and (t + 1) % plan.eval_every == 0:
                if eval_venv is None:
                    eval_venv = host_env.vector(num_seeds * config.eval_episodes, vectorization)
                    greedy = _greedy_fn(plan.network, group)
                number = (t + 1) // plan.eval_every - 1
                params = learners.join(jax.device_get([b.params for b in blocks]), num_seeds)
                eval_reset = np.asarray(
                    [
                        [
                            _reset_seed(s, _STREAM_EVAL, number, k)
                            for k in range(config.eval_episodes)
                        ]
                        for s in seed_values
                    ]
                )
                eval_returns[:, number] = _greedy_returns(
                    host_env, eval_venv, greedy, params, eval_reset, plan.eval_steps
                )

            if t + 1 - chunk_start == chunk or t == iterations - 1:
                history.add(_stack_logs(logs), chunk_start)
                logs = {k: [] for k in StepLog.__dataclass_fields__}
                chunk_start = t + 1
                diverged = learners.join(jax.device_get([b.diverged for b in blocks]), num_seeds)
                bar.update(steps_done, history.recent_return(), int(diverged.sum()))
                if callback is not None:
                    callback(steps_done)
    except KeyboardInterrupt:
        bar.close()
        print(f"jaxdqn: interrupted at step {steps_done:,}", file=sys.stderr)
        raise
    finally:
        venv.close()
        if eval_venv is not None:
            eval_venv.close()
    bar.close()
    wall_time = time.perf_counter() - wall_start

    final = learners.join(
        jax.device_get(
            [
                {"params": b.params, "diverged": b.diverged, "diverged_step": b.diverged_step}
                for b in blocks
            ]
        ),
        num_seeds,
    )
    return TrainResult(
        env_id=host_env.env_id,
        config=config,
        seeds=seed_values,
        episode_returns=history.padded("returns", np.float32),
        episode_lengths=history.padded("lengths", np.int64),
        episode_end_steps=history.padded("end_steps", np.int64),
        log_steps=(np.arange(history.sums["loss"].shape[1]) + 1) * log_every * num_envs,
        loss=history.means("loss"),
        q_mean=history.means("q_mean"),
        epsilon=history.means("epsilon"),
        eval_steps=(np.arange(plan.num_evals) + 1) * plan.eval_every * num_envs,
        eval_episode_returns=eval_returns,
        diverged=np.asarray(final["diverged"]),
        diverged_step=np.asarray(final["diverged_step"]),
        params=final["params"],
        hyperparams=hyper_values,
        wall_time=wall_time,
    )
