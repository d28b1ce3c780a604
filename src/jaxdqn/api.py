"""The front door: ``train``, ``sweep``, ``evaluate`` and ``q_values``.

Each resolves the environment and the seeds once and hands the run to a driver: the device
driver for pure-JAX environments (``drivers/device.py``), the host driver for Gymnasium ones
(``drivers/host.py``). Nothing below imports this module.
"""

from __future__ import annotations

import dataclasses
import itertools
import os
import sys
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import jax
import numpy as np

from jaxdqn import process
from jaxdqn.config import SWEEPABLE_FIELDS, DQNConfig
from jaxdqn.drivers import device, host
from jaxdqn.envs import record as env_record
from jaxdqn.envs.gymnasium_host import inspect_env, is_gymnasium_spec, parse_spec
from jaxdqn.inputs import check_count, check_devices, resolve_env, resolve_seeds
from jaxdqn.learner import make_plan
from jaxdqn.results import TrainResult

DEFAULT_SEEDS = 16


def train(
    config: DQNConfig,
    env: Any,
    seeds: int | Sequence[int] = DEFAULT_SEEDS,
    *,
    devices: Sequence[jax.Device] | None = None,
    chunk_steps: int | None = None,
    log_interval: int | None = None,
    progress: bool = True,
    checkpoint_dir: str | os.PathLike | None = None,
    resume: bool = False,
    callback: Callable[[int], None] | None = None,
    tensorboard: str | os.PathLike | None = None,
    tensorboard_per_seed: bool = False,
) -> TrainResult:
    """Train one DQN per seed, all seeds in one jitted computation.

    Args:
      config: the run's hyperparameters.
      env: an id (``"Tank-v0"``), an ``(env, params)`` pair from ``jaxdqn.make``, any
        gymnax-protocol environment (its ``default_params`` are used), or a Gymnasium spec
        ``"gymnasium:<id>"`` / ``("gymnasium:<id>", {kwargs})`` stepped on the host.
      seeds: a count (seeds ``0 .. n-1``) or an explicit list of distinct ints.
      devices: devices to shard the seeds over (default: all local devices).
      chunk_steps: environment steps per jitted chunk between host updates (default: about
        a twentieth of the run). It never changes the result.
      log_interval: environment steps per bin of the logged loss / Q / ε curves.
      progress: draw a progress line on stderr.
      checkpoint_dir: save an orbax checkpoint after every chunk there; with ``resume``,
        continue from the latest one (bit-identical to an uninterrupted run).
      callback: called with the environment step count after every chunk.
      tensorboard: write live TensorBoard scalars into a new run folder ``DQN_<n>`` there
        (``tblog.py``); ``tensorboard_per_seed`` adds every seed's own.
    """
    return _train_rows(
        config,
        env,
        resolve_seeds(seeds),
        None,
        devices=devices,
        chunk_steps=chunk_steps,
        log_interval=log_interval,
        progress=progress,
        checkpoint_dir=checkpoint_dir,
        resume=resume,
        callback=callback,
        tensorboard=tensorboard,
        tensorboard_per_seed=tensorboard_per_seed,
    )


def _train_rows(
    config: DQNConfig,
    env: Any,
    seed_values: np.ndarray,
    hyper_overrides: dict[str, np.ndarray] | None,
    *,
    devices: Sequence[jax.Device] | None,
    chunk_steps: int | None,
    log_interval: int | None,
    progress: bool,
    checkpoint_dir: str | os.PathLike | None,
    resume: bool,
    callback: Callable[[int], None] | None,
    tensorboard: str | os.PathLike | None = None,
    tensorboard_per_seed: bool = False,
) -> TrainResult:
    """``train`` for rows ``seed_values`` (a sweep repeats seeds across grid points) with
    per-row hyperparameters ``hyper_overrides``."""
    process.check()
    if not isinstance(config, DQNConfig):
        raise ValueError(f"config must be a DQNConfig, got {type(config).__name__}")
    devices = check_devices(devices)
    check_count("chunk_steps", chunk_steps)
    check_count("log_interval", log_interval)
    log = None
    if tensorboard is not None:
        from jaxdqn.tblog import TensorBoardLog

        log = TensorBoardLog(tensorboard, per_seed=tensorboard_per_seed)
    try:
        return _train_with(
            config,
            env,
            seed_values,
            hyper_overrides,
            log,
            devices=devices,
            chunk_steps=chunk_steps,
            log_interval=log_interval,
            progress=progress,
            checkpoint_dir=checkpoint_dir,
            resume=resume,
            callback=callback,
        )
    finally:
        if log is not None:
            log.close()


def _train_with(
    config,
    env,
    seed_values,
    hyper_overrides,
    log,
    *,
    devices,
    chunk_steps,
    log_interval,
    progress,
    checkpoint_dir,
    resume,
    callback,
) -> TrainResult:
    """Hand the run to the driver for ``env``; record the environment in the result."""
    if is_gymnasium_spec(env):
        if checkpoint_dir is not None or resume:
            raise ValueError(
                "checkpoint_dir/resume are not supported for host-stepped Gymnasium "
                "environments: their state lives in Gymnasium's Python objects"
            )
        host_env = inspect_env(env)
        result = host.train_host(
            config,
            host_env,
            seed_values,
            hyper_overrides,
            devices=devices,
            log_interval=log_interval,
            progress=progress,
            callback=callback,
            tensorboard=log,
        )
        record = env_record.describe_gymnasium(host_env.name, host_env.kwargs)
        return dataclasses.replace(result, env=record, env_object=env)
    env_id, environment, env_params = resolve_env(env)
    record, params_state = env_record.describe(env_id, environment, env_params)
    result = device.train_device(
        config,
        env_id,
        environment,
        env_params,
        seed_values,
        hyper_overrides,
        env_identity=env_record.identity(record, params_state),
        tensorboard=log,
        devices=devices,
        chunk_steps=chunk_steps,
        log_interval=log_interval,
        progress=progress,
        checkpoint_dir=checkpoint_dir,
        resume=resume,
        callback=callback,
    )
    return dataclasses.replace(
        result, env=record, env_params=params_state, env_object=(environment, env_params)
    )


def trained_env(result: TrainResult) -> Any:
    """The environment ``result`` trained on, as ``train``'s ``env`` argument takes it: the
    object itself in the training process, else rebuilt from the saved record (which runs
    no code it was not asked to: ``envs/record.py``)."""
    if result.env_object is not None:
        return result.env_object
    if result.env is None:
        warnings.warn(
            f"this run was saved without its environment's parameters: using "
            f"{result.env_id!r} with its defaults (pass env= to choose)",
            stacklevel=3,
        )
        if is_gymnasium_spec(result.env_id):
            name = parse_spec(result.env_id)[0]
            env_record.rebuild({"kind": "gymnasium", "id": name, "kwargs": {}}, None)
        return result.env_id
    return env_record.rebuild(result.env, result.env_params)


def evaluate(
    result: TrainResult,
    env: Any = None,
    episodes: int = 10,
    *,
    seed_offset: int = 0,
    epsilon: float = 0.0,
) -> np.ndarray:
    """Greedy returns ``[seeds, episodes]`` of every seed's final network.

    ``epsilon > 0`` acts ε-greedily instead (SB3's ``model.predict`` without
    ``deterministic=True`` uses its final ε, 0.05 by default). A scheduled environment, such
    as ``make("Tank-v0", setpoint_change_step=500)``, is passed as ``env``.

    ``env`` defaults to the environment the run trained on (``trained_env``). Episodes are drawn from each seed's
    evaluation stream (``seed_offset`` picks another draw), one episode per copy, run to the
    environment's time limit.
    """
    process.check()
    check_count("episodes", episodes)
    check_count("seed_offset", seed_offset, minimum=0)
    _check_epsilon(epsilon)
    spec = trained_env(result) if env is None else env
    if is_gymnasium_spec(spec):
        return host.evaluate_host(
            result, inspect_env(spec), episodes, seed_offset=seed_offset, epsilon=epsilon
        )
    env_id, environment, env_params = resolve_env(spec)
    try:
        return device.evaluate_device(
            result, environment, env_params, episodes, seed_offset, float(epsilon)
        )
    except ValueError as error:
        raise ValueError(f"{env_id}: {error}") from error


def q_values(result: TrainResult, obs: Any, env: Any = None) -> np.ndarray:
    """Every seed's final ``Q(obs)``: ``obs [..., *obs_shape] -> [S, ..., num_actions]``."""
    spec = trained_env(result) if env is None else env
    if is_gymnasium_spec(spec):
        return host.q_values_host(result, obs, inspect_env(spec))
    _, environment, env_params = resolve_env(spec)
    return device.q_values_device(result, obs, environment, env_params)


def policy(
    result: TrainResult, seed: int | None = None, *, epsilon: float = 0.0, env: Any = None
) -> Callable[..., jax.Array]:
    """A jitted ``obs [..., *obs_shape] -> action [...]`` of one trained seed.

    ``seed`` picks the seed (one of ``result.seeds``; default: the only one, or the first).
    With ``epsilon > 0`` the policy is ε-greedy and takes a key: ``act(obs, key)``; acting
    greedily (``epsilon=0``) it needs none.
    """
    _check_epsilon(epsilon)
    params = seed_params(result, seed)
    network = _network(result, env)

    if epsilon == 0:
        return jax.jit(lambda obs, key=None: network.apply(params, obs).argmax(axis=-1))

    def act(obs, key):
        greedy = network.apply(params, obs).argmax(axis=-1)
        key_explore, key_action = jax.random.split(key)
        explore = jax.random.uniform(key_explore, greedy.shape) < epsilon
        random_action = jax.random.randint(key_action, greedy.shape, 0, network.num_actions)
        return jax.numpy.where(explore, random_action, greedy)

    return jax.jit(act)


def _check_epsilon(epsilon: Any) -> None:
    if isinstance(epsilon, bool) or not isinstance(epsilon, int | float) or not 0 <= epsilon <= 1:
        raise ValueError(f"epsilon must be a number in [0, 1], got {epsilon!r}")


def seed_params(result: TrainResult, seed: int | None = None) -> Any:
    """The final network parameters of one seed (a pytree without the seed axis)."""
    seeds = [int(s) for s in result.seeds]
    if seed is None:
        index = 0
    elif isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed not in seeds:
        raise ValueError(f"seed {seed!r} is not one of this run's seeds {seeds[:10]}")
    else:
        index = seeds.index(int(seed))
    return jax.tree.map(lambda x: np.asarray(x)[index], result.params)


def _network(result: TrainResult, env: Any):
    spec = trained_env(result) if env is None else env
    if is_gymnasium_spec(spec):
        return host.network_for(result.config, inspect_env(spec))
    _, environment, env_params = resolve_env(spec)
    return make_plan(result.config, environment, env_params).network


def sweep(
    config: DQNConfig,
    env: Any,
    seeds: int | Sequence[int] = DEFAULT_SEEDS,
    grid: dict[str, Sequence[Any]] | None = None,
    **train_kwargs: Any,
) -> list[tuple[dict[str, Any], TrainResult]]:
    """Train every point of ``grid`` × ``seeds``; returns ``[(setting, result), ...]``.

    Fields in ``SWEEPABLE_FIELDS`` (learning rate, γ, τ, ε schedule, ...) are vmapped inside
    one compilation: every (value, seed) pair is one row of the batch. Any other field
    changes shapes or the step schedule and runs as a separate compilation (said on stderr).
    Every grid point uses the same seeds.
    """
    grid = _checked_grid(config, grid)
    seed_values = resolve_seeds(seeds)
    vmapped = [n for n in grid if n in SWEEPABLE_FIELDS]
    separate = [n for n in grid if n not in SWEEPABLE_FIELDS]
    if separate:
        print(
            f"jaxdqn.sweep: {', '.join(separate)} change shapes or the step schedule; "
            "each combination is a separate compilation",
            file=sys.stderr,
        )
    options = {
        "devices": None,
        "chunk_steps": None,
        "log_interval": None,
        "progress": True,
        "checkpoint_dir": None,
        "resume": False,
        "callback": None,
    }
    if "tensorboard" in train_kwargs:
        raise ValueError("sweep: tensorboard logs are written by train, one run at a time")
    unknown = sorted(set(train_kwargs) - set(options))
    if unknown:
        raise ValueError(f"sweep: unknown option(s) {', '.join(unknown)}")
    options |= train_kwargs
    out: list[tuple[dict[str, Any], TrainResult]] = []
    for structural in itertools.product(*(grid[n] for n in separate)):
        fixed = dict(zip(separate, structural, strict=True))
        base = config.replace(**fixed)
        points = list(itertools.product(*(grid[n] for n in vmapped)))
        hyper = {
            name: np.repeat(np.asarray([p[i] for p in points], np.float32), len(seed_values))
            for i, name in enumerate(vmapped)
        }
        # One row per (point, seed): rows of different points share their seeds.
        rows = np.tile(seed_values, len(points))
        result = _train_rows(base, env, rows, hyper, **options)
        for k, point in enumerate(points):
            varied = dict(zip(vmapped, point, strict=True))
            block = slice(k * len(seed_values), (k + 1) * len(seed_values))
            out.append((fixed | varied, result.select(block, config=base.replace(**varied))))
    return out


def _checked_grid(config: DQNConfig, grid: dict[str, Sequence[Any]] | None) -> dict:
    """The grid, every value checked (by making its config) before any work starts."""
    grid = dict(grid or {})
    for name, values in grid.items():
        if name not in DQNConfig.__dataclass_fields__:
            raise ValueError(f"grid field {name!r} is not a DQNConfig field")
        if not isinstance(values, list | tuple) or not values:
            raise ValueError(f"grid[{name!r}] must be a non-empty list, got {values!r}")
        for value in values:
            config.replace(**{name: value})
    return grid
