"""Random-policy environment throughput: jaxdqn's environments beside their baselines.

Every JAX environment (jaxdqn's, and gymnax's Acrobot for comparison) runs under one harness:
``jax.jit`` of a ``lax.scan`` over ``steps`` vmapped steps of ``batch`` environments, the
random actions drawn inside the scan, auto-reset included, the compile excluded (a warm-up
call), ``block_until_ready`` around each timed call; the best and the median of a few repeats
are reported. The baselines are what the seed systems ran: Gymnasium's Acrobot-v1 stepped in
a Python loop (one environment, and Gymnasium's synchronous vector environment at small
batches), and the CHEG305 report's tank in NumPy with one ``scipy.integrate.odeint`` call per
step, as in the report's appendix.

    python benchmarks/env_throughput.py                      # all environments, batches 1..8192
    python benchmarks/env_throughput.py --envs Acrobot-v1    # Acrobot against gymnax and Gymnasium
    python benchmarks/env_throughput.py --quick              # a smoke run, seconds
    python benchmarks/env_throughput.py --json results.json  # also write the numbers

JAX computations run on one CPU core each: jaxdqn, imported first, asks JAX for one CPU
device per core (``jaxdqn.devices``), and a jitted computation runs on one device. At each
batch size the JAX contenders' timed calls alternate, so that load from other processes on a
shared machine falls on them alike; the ratios are steadier than the absolute numbers.

An environment id whose module does not import yet is skipped with a message.
"""

from __future__ import annotations

import argparse
import random
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import _common
import jaxdqn

DEFAULT_BATCHES = (1, 64, 1024, 8192)
# Default scan length: about this many transitions per timed call, within the bounds below.
TRANSITIONS_PER_CALL = 2**20
MIN_STEPS, MAX_STEPS = 64, 10_000
# A cell stops repeating once its timed calls have taken this long (seconds).
CELL_BUDGET_S = 3.0


@dataclass
class Result:
    env: str  # "Acrobot-v1", "Tank-v0", ...
    implementation: str  # "jaxdqn", "gymnax", "gymnasium", "gymnasium-sync-vector", "numpy-odeint"
    batch: int
    steps: int  # transitions per environment in one timed call
    repeats: int
    best_steps_per_s: float
    median_steps_per_s: float
    compile_s: float | None = None


def scan_length(batch: int, steps: int | None) -> int:
    if steps is not None:
        return steps
    return int(np.clip(TRANSITIONS_PER_CALL // batch, MIN_STEPS, MAX_STEPS))


def make_rollout(env: Any, params: Any, batch: int, steps: int) -> Callable:
    """``rollout(key) -> episode returns``: ``steps`` random-policy steps of ``batch`` envs."""
    num_actions = env.num_actions
    vreset = jax.vmap(env.reset, in_axes=(0, None))
    vstep = jax.vmap(env.step, in_axes=(0, 0, 0, None))

    def rollout(key: jax.Array) -> tuple[jax.Array, jax.Array]:
        key, key_reset = jax.random.split(key)
        obs, state = vreset(jax.random.split(key_reset, batch), params)

        def body(carry, _):
            key, state, obs, returns = carry
            key, key_action, key_step = jax.random.split(key, 3)
            actions = jax.random.randint(key_action, (batch,), 0, num_actions)
            obs, state, reward, _, _, _ = vstep(
                jax.random.split(key_step, batch), state, actions, params
            )
            return (key, state, obs, returns + reward), None

        returns = jnp.zeros((batch,), jnp.float32)
        (_, _, obs, returns), _ = jax.lax.scan(body, (key, state, obs, returns), None, steps)
        # Returning the last observation and the returns keeps every step's work alive.
        return obs, returns

    return jax.jit(rollout)


def time_calls(call: Callable[[int], Any], repeats: int) -> list[float]:
    """Wall-clock seconds of up to ``repeats`` calls, fewer once ``CELL_BUDGET_S`` is spent."""
    times: list[float] = []
    for i in range(repeats):
        start = time.perf_counter()
        call(i)
        times.append(time.perf_counter() - start)
        if sum(times) > CELL_BUDGET_S:
            break
    return times


def bench_jax(
    name: str, contenders: list[tuple[str, Any, Any]], batch: int, steps: int, repeats: int
) -> list[Result]:
    """Time each ``(implementation, env, params)`` at one batch size.

    The contenders' timed calls alternate, so that load from other processes on a shared
    machine falls on all of them alike.
    """
    rollouts, compile_s = [], []
    for _, env, params in contenders:
        rollout = make_rollout(env, params, batch, steps)
        start = time.perf_counter()
        jax.block_until_ready(rollout(jax.random.key(0)))
        compile_s.append(time.perf_counter() - start)
        rollouts.append(rollout)
    times: list[list[float]] = [[] for _ in contenders]
    for i in range(repeats):
        for rollout, contender_times in zip(rollouts, times, strict=True):
            start = time.perf_counter()
            jax.block_until_ready(rollout(jax.random.key(i + 1)))
            contender_times.append(time.perf_counter() - start)
        if sum(map(sum, times)) > CELL_BUDGET_S * len(contenders):
            break
    return [
        Result(
            env=name,
            implementation=implementation,
            batch=batch,
            steps=steps,
            repeats=len(contender_times),
            best_steps_per_s=batch * steps / min(contender_times),
            median_steps_per_s=batch * steps / statistics.median(contender_times),
            compile_s=seconds,
        )
        for (implementation, _, _), contender_times, seconds in zip(
            contenders, times, compile_s, strict=True
        )
    ]


def bench_gymnasium_acrobot(steps: int, repeats: int) -> Result:
    import gymnasium as gym

    env = gym.make("Acrobot-v1")
    env.reset(seed=0)
    env.action_space.seed(0)

    def run(_: int) -> None:
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()

    run(0)  # warm-up
    times = time_calls(run, repeats)
    return Result(
        "Acrobot-v1",
        "gymnasium",
        1,
        steps,
        len(times),
        steps / min(times),
        steps / statistics.median(times),
    )


def bench_gymnasium_vector_acrobot(batch: int, steps: int, repeats: int) -> Result:
    import gymnasium as gym

    envs = gym.make_vec("Acrobot-v1", num_envs=batch, vectorization_mode="sync")
    envs.reset(seed=0)
    envs.action_space.seed(0)

    def run(_: int) -> None:
        for _ in range(steps):
            envs.step(envs.action_space.sample())  # the vector env resets by itself

    run(0)
    times = time_calls(run, repeats)
    envs.close()
    return Result(
        "Acrobot-v1",
        "gymnasium-sync-vector",
        batch,
        steps,
        len(times),
        batch * steps / min(times),
        batch * steps / statistics.median(times),
    )


class OdeintTank:
    """The CHEG305 report's ``tank_env`` (appendix of ``seeds/001_*.txt``), typos fixed.

    One ``odeint`` call over ``[0, 1]`` per step; the reward band and the 1000-step episode
    as in the report.
    """

    area = 10.0
    inflow = 10.0
    outflow = 20.0

    def __init__(self) -> None:
        from scipy.integrate import odeint

        self._odeint = odeint
        self.reset()

    @classmethod
    def height_model(cls, x: np.ndarray, t: float, action: int = 0) -> float:
        return (cls.inflow - action * cls.outflow) / cls.area

    def reset(self) -> np.ndarray:
        self.set_point = random.randint(20, 80)
        self.state = np.array([random.randint(20, 80), self.set_point]).astype(float)
        self.max_length = 1000
        return self.state

    def step(self, action: int) -> tuple[np.ndarray, float, bool, dict]:
        tn = np.linspace(0, 1, 2)
        sol = self._odeint(self.height_model, self.state[0], tn, args=(action,))
        self.state = np.array([sol[-1][0], self.set_point]).astype(float)
        self.max_length -= 1
        reward = 0
        if self.state[0] <= 0.0 or self.state[0] >= 100.0:
            done = True
        elif self.max_length <= 0:
            done = True
        elif self.set_point - 2 <= self.state[0] <= self.set_point + 2:
            done = False
            reward = 1
        else:
            done = False
        return self.state, reward, done, {}


def bench_odeint_tank(steps: int, repeats: int) -> Result:
    random.seed(0)
    env = OdeintTank()

    def run(_: int) -> None:
        for _ in range(steps):
            _, _, done, _ = env.step(random.randint(0, 1))
            if done:
                env.reset()

    run(0)
    times = time_calls(run, repeats)
    return Result(
        "Tank-v0",
        "numpy-odeint",
        1,
        steps,
        len(times),
        steps / min(times),
        steps / statistics.median(times),
    )


def ratios(results: list[Result]) -> list[tuple[str, int, float]]:
    """``(label, batch, ratio of best steps/s)`` for the comparisons the brief asks for."""
    best = {(r.env, r.implementation, r.batch): r.best_steps_per_s for r in results}
    out = []
    for (env, impl, batch), value in sorted(best.items()):
        if impl != "jaxdqn":
            continue
        if env == "Acrobot-v1":
            if ("Acrobot-v1", "gymnax", batch) in best:
                out.append(("Acrobot jaxdqn / gymnax", batch, value / best[env, "gymnax", batch]))
            if (env, "gymnasium", 1) in best:
                out.append(
                    ("Acrobot jaxdqn / gymnasium (1 env)", batch, value / best[env, "gymnasium", 1])
                )
        if env == "Tank-v0" and (env, "numpy-odeint", 1) in best:
            out.append(
                ("Tank jaxdqn / numpy-odeint (1 env)", batch, value / best[env, "numpy-odeint", 1])
            )
    return out


def print_table(results: list[Result], ratio_rows: list[tuple[str, int, float]]) -> None:
    print()
    header = f"{'env':<14} {'implementation':<22} {'batch':>6} {'steps':>6} {'best steps/s':>14} {'median steps/s':>15} {'compile s':>10}"
    print(header)
    print("-" * len(header))
    for r in results:
        compile_s = f"{r.compile_s:10.2f}" if r.compile_s is not None else f"{'':>10}"
        print(
            f"{r.env:<14} {r.implementation:<22} {r.batch:>6} {r.steps:>6} "
            f"{r.best_steps_per_s:>14,.0f} {r.median_steps_per_s:>15,.0f} {compile_s}"
        )
    if ratio_rows:
        print()
        print(f"{'ratio (best steps/s)':<38} {'batch':>6} {'ratio':>10}")
        for label, batch, value in ratio_rows:
            print(f"{label:<38} {batch:>6} {value:>10.2f}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--batches",
        type=lambda s: tuple(int(b) for b in s.split(",")),
        default=None,
        help="comma-separated batch sizes (default 1,64,1024,8192)",
    )
    parser.add_argument(
        "--steps",
        type=int,
        default=None,
        help=f"scan length of one timed JAX call (default: about {TRANSITIONS_PER_CALL:,} "
        f"transitions per call, {MIN_STEPS}..{MAX_STEPS} steps); the Python-loop baselines "
        "take 5000 steps per call (500 with --quick)",
    )
    parser.add_argument(
        "--envs",
        type=lambda s: tuple(s.split(",")),
        default=jaxdqn.ENV_IDS,
        help=f"comma-separated jaxdqn ids (default all: {','.join(jaxdqn.ENV_IDS)}); "
        "Acrobot-v1 brings the gymnax and Gymnasium baselines, Tank-v0 the odeint tank",
    )
    parser.add_argument("--repeats", type=int, default=5, help="timed calls per cell (default 5)")
    parser.add_argument("--no-baselines", action="store_true", help="jaxdqn environments only")
    _common.add_output_arguments(parser, quick="small sizes, for a smoke run")
    return parser


@dataclass(frozen=True)
class Sizes:
    batches: tuple[int, ...]
    steps: int | None  # scan length of a timed JAX call (None: by batch, ``scan_length``)
    repeats: int
    loop_steps: int  # steps of a Python-loop baseline's timed call


def parse_args(argv: list[str] | None) -> tuple[argparse.Namespace, Sizes]:
    parser = build_parser()
    args = parser.parse_args(argv)
    unknown = [e for e in args.envs if e not in jaxdqn.ENV_IDS]
    if unknown:
        parser.error(f"unknown --envs {unknown}; valid ids: {', '.join(jaxdqn.ENV_IDS)}")
    sizes = Sizes(
        batches=args.batches or ((1, 64) if args.quick else DEFAULT_BATCHES),
        steps=args.steps if args.steps is not None else (100 if args.quick else None),
        repeats=2 if args.quick else args.repeats,
        loop_steps=500 if args.quick else 5000,
    )
    return args, sizes


def jax_contenders(
    env_id: str, env: Any, params: Any, baselines: bool
) -> list[tuple[str, Any, Any]]:
    """``(implementation, env, params)``: jaxdqn's environment, and gymnax's for Acrobot."""
    contenders = [("jaxdqn", env, params)]
    if env_id == "Acrobot-v1" and baselines:
        from gymnax.environments.classic_control.acrobot import Acrobot as GymnaxAcrobot

        gymnax_env = GymnaxAcrobot()
        contenders.append(("gymnax", gymnax_env, gymnax_env.default_params))
    return contenders


def bench_baselines(env_id: str, sizes: Sizes) -> list[Result]:
    """The Python-loop baselines of ``env_id``: Gymnasium's Acrobot, the odeint tank."""
    results = []
    if env_id == "Acrobot-v1":
        results.append(bench_gymnasium_acrobot(sizes.loop_steps, sizes.repeats))
        for batch in (8, 64):
            if batch <= max(sizes.batches):
                steps = max(sizes.loop_steps // batch, 20)
                results.append(bench_gymnasium_vector_acrobot(batch, steps, sizes.repeats))
    if env_id == "Tank-v0":
        results.append(bench_odeint_tank(sizes.loop_steps, sizes.repeats))
    return results


def bench_envs(
    env_ids: Sequence[str], sizes: Sizes, baselines: bool
) -> tuple[list[Result], dict[str, str]]:
    """Every environment at every batch size, its baselines after it; and the environments
    skipped (a module still being written), with why."""
    results: list[Result] = []
    skipped: dict[str, str] = {}
    for env_id in env_ids:
        try:
            env, params = jaxdqn.make(env_id)
        except Exception as error:  # a module still being written: skip it, say why
            skipped[env_id] = f"{type(error).__name__}: {error}"
            print(f"skip {env_id}: {skipped[env_id]}", flush=True)
            continue
        contenders = jax_contenders(env_id, env, params, baselines)
        for batch in sizes.batches:
            steps = scan_length(batch, sizes.steps)
            for result in bench_jax(env_id, contenders, batch, steps, sizes.repeats):
                results.append(result)
                print(
                    f"{env_id} {result.implementation} batch={batch}: "
                    f"{result.best_steps_per_s:,.0f} steps/s (compile {result.compile_s:.1f}s)",
                    flush=True,
                )
        if baselines:
            results.extend(bench_baselines(env_id, sizes))
    return results, skipped


def main(argv: list[str] | None = None) -> int:
    args, sizes = parse_args(argv)
    info = _common.machine_info(extra_packages=("gymnax", "gymnasium", "scipy"))
    print("machine: " + ", ".join(f"{k}={v}" for k, v in info.items()))
    print(
        f"batches={sizes.batches} steps={sizes.steps or 'auto'} repeats={sizes.repeats}",
        flush=True,
    )
    if args.quick:
        print("--quick: a smoke run; its calls are too short for the numbers to compare")
    results, skipped = bench_envs(args.envs, sizes, baselines=not args.no_baselines)
    ratio_rows = ratios(results)
    print_table(results, ratio_rows)
    if args.json:
        print()
        payload = {
            "machine": info,
            "command": " ".join(sys.argv),
            "skipped": skipped,
            "results": [asdict(r) for r in results],
            "ratios": [{"label": lab, "batch": b, "ratio": v} for lab, b, v in ratio_rows],
        }
        _common.write_json(args.json, payload)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
