"""Environment steps per second of whole jaxdqn training runs, against the number of seeds.

Each row is one ``jaxdqn.train(config, env, seeds=N, progress=False)`` run. Its rate is
measured between the end of its first chunk and the end of its last (the ``callback`` that
``train`` calls after every chunk, once the chunk's logs are on the host), so compilation
and the ``learning_starts`` warm-up (inside the first chunk) are excluded and the host's
bookkeeping is included. Rates are environment steps summed over all seeds.

Beside every row, the *learner-only ceiling*: the same number of gradient updates per seed
(same network, batch 32, Adam with gradient clipping, the DQN loss against a target
network) with no environment and no replay buffer — batches are random arrays made once —
run with the same seed grouping (``seed_group_size`` vmapped, ``lax.map`` over groups,
one thread per CPU device) on the same devices. ``ratio`` is the full run's rate over the
ceiling's (in environment steps: updates × ``train_freq``): how much of the ceiling
acting, the environment and the buffer leave.

Sections:

1. seeds: Tank-v0 and gymnax's CartPole-v1, ``train_freq=1`` (an update every env step,
   the throughput comparison) and SB3's default ``train_freq=4``.
2. seed_group_size: G in 1..64 at 64 seeds on Tank-v0, ``train_freq=1`` (how the default
   G is chosen).
3. peers (``--peers``): rejax 0.1.3's DQN on CartPole-v1, in its own virtual environment
   (``benchmarks/.peers-venv``, from ``benchmarks/requirements-peers.txt``: rejax needs
   gymnax 0.0.9, whose step has no ``truncated``). Both buffers are capped at the run length
   (``--peers-full-buffer``: rejax keeps the setting's size; ``--peers-unrolled-threefry``:
   rejax gets jaxdqn's PRNG lowering too; see ``run_peers``).

    python benchmarks/train_throughput.py                   # the default run, ~15 min on 2 shared cores
    python benchmarks/train_throughput.py --quick           # a smoke run, about a minute
    python benchmarks/train_throughput.py --seeds 64 1024   # choose the seed counts
    python benchmarks/train_throughput.py --peers           # also rejax (creates a venv)
    python benchmarks/train_throughput.py --seeds 64 --envs Tank-v0 --train-freqs 1 \
        --group-sizes --rounds 5                            # the ratio on a noisy machine
    python benchmarks/train_throughput.py --json t.json     # also write the numbers
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import textwrap
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import _common
from jaxdqn import DQNConfig
from jaxdqn.devices import on_each_device
from jaxdqn.dqn.agent import gradient_update, make_plan
from jaxdqn.dqn.buffer import Batch
from jaxdqn.dqn.update import make_optimizer
from jaxdqn.envs.resolve import resolve_jax
from jaxdqn.run.device import device_chunk, device_mesh
from jaxdqn.run.memory import seed_state_bytes

HERE = Path(__file__).resolve().parent
PEERS_VENV = HERE / ".peers-venv"
PEERS_REQUIREMENTS = HERE / "requirements-peers.txt"
DEFAULT_SEEDS = (1, 8, 64, 256)
GROUP_SIZES = (1, 2, 4, 8, 16, 32, 64)
MIN_TIMED_S = 2.0  # seconds of timed work per learner-only measurement


def default_steps_per_seed(num_seeds: int) -> int:
    """Steps per seed: fewer for more seeds, so each row takes seconds, not minutes."""
    if num_seeds <= 8:
        return 20_000
    if num_seeds <= 64:
        return 4_000
    if num_seeds <= 256:
        return 2_000
    return 1_000


def make_env(name: str) -> Any:
    if name == "CartPole-v1":
        # Imported here: importing gymnax starts JAX, which must come after jaxdqn's import
        # (one CPU device per core).
        import gymnax

        return gymnax.make("CartPole-v1")  # (env, params): gymnax's own, through the protocol
    return name


@dataclass
class Row:
    section: str
    env: str
    seeds: int
    group_size: int
    train_freq: int
    steps_per_seed: int
    devices: int  # devices the run used (never more than groups)
    timed_steps: int  # env steps (all seeds) between the first and the last chunk's end
    timed_s: float
    steps_per_s: float
    cpu_percent: float  # process CPU time / wall time over the timed part (200: both cores)
    steps_per_cpu_s: float  # env steps per CPU-second: less sensitive to other load
    first_chunk_s: float  # compilation + the first chunk
    total_s: float  # the whole train() call
    est_mib_per_seed: float  # trainer.estimate_memory for one seed (device state)
    peak_rss_mib: float  # this process's peak so far (monotonic across rows)
    learner_updates_per_s: float = float("nan")  # all seeds
    learner_steps_per_s: float = float("nan")  # updates/s × train_freq
    learner_steps_per_cpu_s: float = float("nan")
    ratio: float = float("nan")  # steps_per_s / learner_steps_per_s (wall)
    cpu_ratio: float = float("nan")  # the same per CPU-second


def run_training(
    section: str,
    env_name: str,
    seeds: int,
    train_freq: int,
    group: int,
    steps: int,
    setting: dict[str, Any] | None = None,
) -> tuple[Row, DQNConfig, Any]:
    fields = {"train_freq": train_freq, **(setting or {})}
    config = DQNConfig(total_timesteps=steps, seed_group_size=group, **fields)
    env = make_env(env_name)
    run = _common.timed_train(config, env, seeds)
    _, environment, env_params = resolve_jax(env)
    plan = make_plan(config, environment, env_params)
    row = Row(
        section=section,
        env=env_name,
        seeds=seeds,
        group_size=group,
        train_freq=train_freq,
        steps_per_seed=steps,
        **run.row_fields(),
        cpu_percent=run.cpu_percent,
        est_mib_per_seed=seed_state_bytes(plan, env_params)[0] / 2**20,
        peak_rss_mib=_common.peak_rss_mib(),
    )
    del run
    return row, config, plan


# -- the learner-only ceiling ---------------------------------------------------------------


def random_batches(plan: Any, key: jax.Array, shape: tuple[int, ...]) -> Batch:
    """Batches of random transitions ``[*shape, ...]`` of ``plan``'s observations."""
    keys = jax.random.split(key, 4)
    obs = lambda k: jax.random.normal(k, (*shape, *plan.obs_shape)).astype(plan.obs_dtype)  # noqa: E731
    return Batch(
        obs=obs(keys[0]),
        action=jax.random.randint(keys[1], shape, 0, plan.num_actions),
        returns=jax.random.uniform(keys[2], shape),
        discount=jnp.full(shape, plan.config.gamma),
        next_obs=obs(keys[3]),
    )


def ceiling_seed(plan: Any, seed: jax.Array, pool: int) -> dict[str, Any]:
    """A seed's network, target, optimizer state and ``pool`` random batches."""
    key_net, key_data = jax.random.split(jax.random.key(seed))
    params = plan.network.init(key_net, jnp.zeros((1, *plan.obs_shape), plan.obs_dtype))
    return {
        "params": params,
        "target_params": params,
        "opt_state": make_optimizer(plan.config).init(params),
        "batches": random_batches(plan, key_data, (pool, plan.batch_size)),
    }


def ceiling_update(
    plan: Any, state: dict[str, Any], u: jax.Array, pool: int
) -> tuple[dict[str, Any], None]:
    """The learner's own update, on batch ``u % pool`` of those made once, not sampled (no
    log: a step of ``device_chunk``)."""
    batch = jax.tree.map(lambda x: x[u % pool], state["batches"])
    params, opt_state, _, _ = gradient_update(
        plan, state["params"], state["target_params"], state["opt_state"], batch
    )
    return {**state, "params": params, "opt_state": opt_state}, None


def learner_ceiling(
    config: DQNConfig, plan: Any, seeds: int, updates: int, pool: int = 16
) -> tuple[float, float]:
    """Gradient updates per second (and per CPU-second) over ``seeds`` seeds, grouped,
    placed and dispatched like the device driver (``jaxdqn.run.device``).

    Each seed gets ``pool`` random batches once; update ``u`` uses batch ``u % pool``.
    """
    group = config.seed_group_size
    num_groups = -(-seeds // group)
    devices = list(device_mesh(None, num_groups).devices.flat)
    per_device = -(-num_groups // len(devices)) * group
    chunk = max(1, min(updates, 500))
    num_chunks = max(1, -(-updates // chunk))
    init_block = jax.jit(
        lambda ids: jax.lax.map(
            jax.vmap(lambda s: ceiling_seed(plan, s, pool)), ids.reshape(-1, group)
        )
    )
    run_block = device_chunk(lambda s, u: ceiling_update(plan, s, u, pool), chunk)
    run = jax.jit(lambda block, u0: run_block(block, u0)[0], donate_argnums=0)
    blocks = [
        init_block(jax.device_put(jnp.arange(per_device) + i * per_device, d))
        for i, d in enumerate(devices)
    ]

    def drive(block: Any, device: jax.Device, count: int) -> Any:
        for c in range(count):
            # From the host straight to this device: a scalar made on the default device
            # would wait behind that device's running chunk.
            block = run(block, jax.device_put(np.int32(c * chunk), device))
        return jax.block_until_ready(block)

    def drive_all(count: int) -> None:
        blocks[:] = on_each_device(
            drive, [(b, d, count) for b, d in zip(blocks, devices, strict=True)]
        )

    drive_all(1)  # compile
    start = time.perf_counter()
    drive_all(1)
    # At least MIN_TIMED_S of timed work, however few updates the full run had.
    num_chunks = max(num_chunks, math.ceil(MIN_TIMED_S / (time.perf_counter() - start)))
    start, cpu_start = time.perf_counter(), _common.cpu_seconds()
    drive_all(num_chunks)
    elapsed, cpu = time.perf_counter() - start, _common.cpu_seconds() - cpu_start
    # Padding seeds compute too (as in the trainer); the rate counts real seeds only.
    done = seeds * num_chunks * chunk
    return done / elapsed, done / cpu


def add_ceiling(row: Row, config: DQNConfig, plan: Any) -> Row:
    # Env steps per gradient update (1 for SB3's defaults at train_freq 1; 2 for rejax's
    # 10 envs and 5 updates per iteration).
    steps_per_update = config.train_freq * config.num_envs / config.gradient_steps
    updates = max(1, int(row.timed_steps / row.seeds / steps_per_update))
    per_s, per_cpu_s = learner_ceiling(config, plan, row.seeds, updates)
    row.learner_updates_per_s = per_s
    row.learner_steps_per_s = per_s * steps_per_update
    row.learner_steps_per_cpu_s = per_cpu_s * steps_per_update
    row.ratio = row.steps_per_s / row.learner_steps_per_s
    row.cpu_ratio = row.steps_per_cpu_s / row.learner_steps_per_cpu_s
    return row


# -- printing -------------------------------------------------------------------------------


def print_rows(rows: list[Row]) -> None:
    print(
        f"{'env':<11} {'seeds':>5} {'G':>2} {'dev':>3} {'tf':>2} {'steps/seed':>10} "
        f"{'env-st/s':>8} {'/seed':>6} {'CPU%':>4} {'st/CPU-s':>8} {'1st ch s':>8} "
        f"{'total s':>7} {'learn st/s':>10} {'ratio':>5} {'cpu rt':>6} {'MiB/seed':>8} "
        f"{'RSS MiB':>7}"
    )
    for r in rows:
        print(
            f"{r.env:<11} {r.seeds:>5} {r.group_size:>2} {r.devices:>3} {r.train_freq:>2} "
            f"{r.steps_per_seed:>10,} {r.steps_per_s:>8,.0f} {r.steps_per_s / r.seeds:>6,.0f} "
            f"{r.cpu_percent:>4.0f} {r.steps_per_cpu_s:>8,.0f} {r.first_chunk_s:>8.1f} "
            f"{r.total_s:>7.1f} {r.learner_steps_per_s:>10,.0f} {r.ratio:>5.2f} "
            f"{r.cpu_ratio:>6.2f} {r.est_mib_per_seed:>8.2f} {r.peak_rss_mib:>7.0f}"
        )


def print_legend() -> None:
    print(
        "env-st/s: env steps/s over all seeds (wall, compile excluded); /seed: per seed; "
        "CPU%: process CPU / wall in the timed part (200 = both cores); st/CPU-s: env steps "
        "per CPU-second; 1st ch s: compile + first chunk; learn st/s: learner-only ceiling "
        "in env steps/s (updates/s × tf); ratio: env-st/s over it; cpu rt: the same per "
        "CPU-second; MiB/seed: estimate_memory of one seed; RSS: process peak so far."
    )


# -- peers: rejax, in its own virtual environment ---------------------------------------------

REJAX_SCRIPT = textwrap.dedent(
    """
    import json, os, resource, sys, time
    seeds_list, steps_list = json.loads(sys.argv[1]), json.loads(sys.argv[2])
    settings = json.loads(sys.argv[3])  # DQN.create keyword arguments (without the budget)
    import jax, jax.numpy as jnp
    jax.config.update("jax_num_cpu_devices", len(os.sched_getaffinity(0)))
    if json.loads(sys.argv[5]):  # the lowering jaxdqn.prng registers, for rejax too
        from jax._src.random import threefry2x32 as threefry
        from jax.interpreters import mlir
        mlir.register_lowering(
            threefry.threefry2x32_p, threefry._threefry2x32_lowering_rule, platform="cpu"
        )
    from importlib import metadata
    from rejax import DQN

    out = {"versions": {p: metadata.version(p) for p in ("rejax", "gymnax", "jax", "flax")},
           "unrolled_threefry": json.loads(sys.argv[5]),
           "xla_flags": os.environ.get("XLA_FLAGS", ""),
           "devices": [str(d) for d in jax.devices()], "rows": []}
    cap_buffer = json.loads(sys.argv[4])
    for seeds, steps in zip(seeds_list, steps_list):
        row_settings = dict(settings)
        if cap_buffer:  # jaxdqn's rule: a buffer larger than the run only costs memory
            row_settings["buffer_size"] = min(settings["buffer_size"], steps)
        # No evaluation inside the run.
        algo = DQN.create(
            env="CartPole-v1", total_timesteps=steps, eval_freq=steps,
            skip_initial_evaluation=True, **row_settings,
        )
        algo = algo.replace(eval_callback=lambda algo, ts, rng: jnp.zeros(()))
        devices = jax.devices()[: max(1, min(len(jax.devices()), seeds))]
        per = -(-seeds // len(devices))
        train = jax.jit(jax.vmap(algo.train))
        keys = jax.random.split(jax.random.key(0), per * len(devices))
        blocks = [jax.device_put(keys[i * per:(i + 1) * per], d) for i, d in enumerate(devices)]
                def go(b):
            return jax.block_until_ready(train(b))
        def cpu():
            usage = resource.getrusage(resource.RUSAGE_SELF)
            return usage.ru_utime + usage.ru_stime
        with ThreadPoolExecutor(len(blocks)) as pool:
            start = time.perf_counter()
            list(pool.map(go, blocks))  # compiles (for each device), then a whole run
            first_s = time.perf_counter() - start
            start, cpu_start = time.perf_counter(), cpu()
            list(pool.map(go, blocks))  # the timed run: compiled, the whole train call
            elapsed, cpu_s = time.perf_counter() - start, cpu() - cpu_start
        out["rows"].append({"seeds": seeds, "steps_per_seed": steps, "devices": len(devices),
                            "buffer_size": row_settings["buffer_size"],
                            "padded_seeds": per * len(devices), "first_call_s": first_s,
                            "elapsed_s": elapsed, "steps_per_s": seeds * steps / elapsed,
                            "steps_per_cpu_s": seeds * steps / cpu_s})
        print(json.dumps(out["rows"][-1]), file=sys.stderr, flush=True)
    print(json.dumps(out))
    """
)


#: The peer comparisons: the same hyperparameters on both sides, as rejax's ``DQN.create``
#: keyword arguments and as ``DQNConfig`` fields (the budget is added per row).
PEER_SETTINGS: dict[str, dict[str, dict[str, Any]]] = {
    # jaxdqn's train_freq=1 row: an update every step, batch 32, ReLU [64, 64], hard target
    # copy every 10k steps.
    "tf1": {
        "rejax": {
            "num_envs": 1,
            "batch_size": 32,
            "buffer_size": 100_000,
            "fill_buffer": 100,
            "learning_rate": 1e-4,
            "target_update_freq": 10_000,
            "polyak": 0.0,
            "max_grad_norm": 10.0,
            "ddqn": False,
            "agent_kwargs": {"activation": "relu"},
        },
        "jaxdqn": {"train_freq": 1},
    },
    # rejax's own CartPole-v1 DQN (its configs/gymnax/cartpole.yaml): 10 envs, 5 updates of
    # batch 100 per 10 env steps, dueling double DQN, Polyak 0.98 every iteration, ε 1 → 0.05
    # over half the run. Two changes, the same on both sides: fill_buffer 1,000 instead of
    # 5,000 (the rows are 8k–20k steps long) and ReLU instead of swish (jaxdqn's MLP is ReLU).
    "rejax": {
        "rejax": {
            "agent": "DuelingQNetwork",
            "agent_kwargs": {"activation": "relu"},
            "num_envs": 10,
            "buffer_size": 50_000,
            "fill_buffer": 1_000,
            "batch_size": 100,
            "max_grad_norm": 10.0,
            "learning_rate": 1e-3,
            "num_epochs": 5,
            "polyak": 0.98,
            "target_update_freq": 1,
            "eps_start": 1.0,
            "eps_end": 0.05,
            "exploration_fraction": 0.5,
            "gamma": 0.99,
            "ddqn": True,
        },
        "jaxdqn": {
            "dueling": True,
            "num_envs": 10,
            "buffer_size": 50_000,
            "learning_starts": 1_000,
            "batch_size": 100,
            "max_grad_norm": 10.0,
            "learning_rate": 1e-3,
            "train_freq": 1,
            "gradient_steps": 5,
            "tau": 0.02,
            "target_update_interval": 10,
            "exploration_initial_eps": 1.0,
            "exploration_final_eps": 0.05,
            "exploration_fraction": 0.5,
            "gamma": 0.99,
            "double_dqn": True,
        },
    },
}


def ensure_peers_venv(timeout_s: int) -> Path:
    python = PEERS_VENV / "bin" / "python"
    if not python.exists():
        print(f"creating {PEERS_VENV} from {PEERS_REQUIREMENTS.name} ...", flush=True)
        subprocess.run([sys.executable, "-m", "venv", str(PEERS_VENV)], check=True)
        subprocess.run(
            [str(python), "-m", "pip", "install", "-q", "-r", str(PEERS_REQUIREMENTS)],
            check=True,
            timeout=timeout_s,
        )
    return python


def run_peers(
    seeds_list: list[int],
    steps_list: list[int],
    settings: dict[str, Any],
    timeout_s: int,
    cap_buffer: bool = True,
    unrolled_threefry: bool = False,
) -> dict[str, Any] | None:
    """rejax's rows, in its own venv. ``cap_buffer``: rejax's buffer capped at the run length,
    as jaxdqn caps its own. It matters to rejax alone: its sampler (``jax.random.choice``
    without replacement, weighted over the whole buffer) costs in proportion to the buffer's
    capacity, jaxdqn's in proportion to the batch. Uncapped, rejax pays in a short row what it
    pays per step in a long run with that buffer. ``unrolled_threefry``: rejax's process gets
    the CPU lowering of the PRNG hash that ``jaxdqn.prng`` gives jaxdqn (rejax as shipped:
    off)."""
    try:
        python = ensure_peers_venv(timeout_s)
    except (subprocess.SubprocessError, OSError) as error:
        print(f"peers skipped: could not build {PEERS_VENV}: {error}")
        return None
    # rejax gets the XLA CPU setting jaxdqn runs under (one device per core, each without
    # intra-op Eigen threads: see jaxdqn.devices); this process's own device-count flag is
    # not passed on, the script sets jax_num_cpu_devices itself.
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    if "--xla_cpu_multi_thread_eigen=false" in os.environ.get("XLA_FLAGS", ""):
        env["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false"
    proc = subprocess.run(
        [
            str(python),
            "-c",
            REJAX_SCRIPT,
            json.dumps(seeds_list),
            json.dumps(steps_list),
            json.dumps(settings),
            json.dumps(cap_buffer),
            json.dumps(unrolled_threefry),
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=timeout_s,
    )
    if proc.returncode != 0:
        print(f"peers failed (exit {proc.returncode}):\n{proc.stderr[-3000:]}")
        return None
    return json.loads(proc.stdout.strip().splitlines()[-1])


# -- main -----------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=list(DEFAULT_SEEDS))
    parser.add_argument("--envs", nargs="+", default=["Tank-v0", "CartPole-v1"])
    parser.add_argument("--train-freqs", type=int, nargs="+", default=[1, 4])
    parser.add_argument(
        "--steps-per-seed", type=int, help="override the default (20k for <= 8 seeds, fewer above)"
    )
    parser.add_argument("--group-sizes", type=int, nargs="*", default=list(GROUP_SIZES))
    parser.add_argument("--group-seeds", type=int, default=64, help="seeds of the G section")
    parser.add_argument("--group-steps", type=int, default=2_000, help="steps/seed, G section")
    parser.add_argument("--no-learner", action="store_true", help="skip the learner ceiling")
    parser.add_argument(
        "--rounds",
        type=int,
        default=1,
        help="measure each setting and its ceiling this many times in turn (medians)",
    )
    parser.add_argument("--peers", action="store_true", help="also run rejax (own venv)")
    parser.add_argument("--peers-seeds", type=int, nargs="+", default=[1, 8, 64])
    parser.add_argument(
        "--peers-settings",
        nargs="+",
        choices=sorted(PEER_SETTINGS),
        default=["tf1", "rejax"],
        help="which hyperparameters both sides use (see PEER_SETTINGS)",
    )
    parser.add_argument("--peers-timeout", type=int, default=900, help="seconds")
    parser.add_argument(
        "--peers-full-buffer",
        action="store_true",
        help="rejax keeps the setting's buffer_size (default: capped at the run length, as jaxdqn)",
    )
    parser.add_argument(
        "--peers-unrolled-threefry",
        action="store_true",
        help="rejax also gets jaxdqn's unrolled threefry lowering (default: rejax as shipped)",
    )
    _common.add_output_arguments(parser, quick="smoke run: tiny everything")
    return parser


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.rounds < 1:
        parser.error(f"--rounds must be at least 1, not {args.rounds}")
    if args.quick:
        args.seeds, args.envs, args.train_freqs = [1, 8], ["Tank-v0"], [1]
        args.steps_per_seed, args.group_sizes, args.group_seeds = 2_000, [4, 8], 16
        args.group_steps, args.peers_seeds = 1_000, [1, 8]
    return args


def steps_for(args: argparse.Namespace, seeds: int) -> int:
    return args.steps_per_seed or default_steps_per_seed(seeds)


def peer_steps(args: argparse.Namespace, name: str, seeds: int) -> int:
    # rejax's own setting learns from 1,000 steps on: give it a few thousand more.
    return max(steps_for(args, seeds), 6_000) if name == "rejax" else steps_for(args, seeds)


def median_row(rounds: list[Row]) -> Row:
    """One row from rounds of the same setting: each rate and ratio the rounds' median (the
    ratio's median is over the rounds' own ratios, each from a training and the ceiling
    measured right after it). ``first_chunk_s``, ``total_s`` and the sizes stay the first
    round's: the one that compiled (later rounds reuse its programs)."""
    medians = {
        name: statistics.median(getattr(r, name) for r in rounds)
        for name in ("steps_per_s", "steps_per_cpu_s", "cpu_percent", "learner_updates_per_s",
                     "learner_steps_per_s", "learner_steps_per_cpu_s", "ratio", "cpu_ratio")
    }  # fmt: skip
    return Row(**{**asdict(rounds[0]), **medians})


class Measurements:
    """The rows measured so far; a setting measured once (in another section) is reused."""

    def __init__(self, learner: bool, rounds: int = 1):
        self.learner = learner  # add the learner-only ceiling to every row
        # Training and its ceiling measured this many times in turn; the row holds medians.
        self.rounds = rounds
        self.rows: list[Row] = []
        self._measured: dict[tuple, Row] = {}

    def measure(
        self,
        section: str,
        env_name: str,
        seeds: int,
        tf: int,
        group: int,
        steps: int,
        setting: dict[str, Any] | None = None,
    ) -> Row:
        """The row of one setting, printed and kept under ``section``."""
        key = (env_name, seeds, tf, group, steps, json.dumps(setting, sort_keys=True))
        if key in self._measured:
            row = Row(**{**asdict(self._measured[key]), "section": section})
        else:
            rounds = []
            for _ in range(self.rounds):
                row, config, plan = run_training(
                    section, env_name, seeds, tf, group, steps, setting
                )
                if self.learner:
                    add_ceiling(row, config, plan)
                rounds.append(row)
            row = median_row(rounds)
            if len(rounds) > 1:
                print(
                    f"  {len(rounds)} rounds, training then its ceiling: ratios "
                    + ", ".join(f"{r.ratio:.2f}" for r in rounds)
                    + f"; env-steps/s {', '.join(f'{r.steps_per_s:,.0f}' for r in rounds)}"
                )
            self._measured[key] = row
        print_rows([row])
        sys.stdout.flush()
        self.rows.append(row)
        return row

    def section(self, name: str) -> list[Row]:
        return [r for r in self.rows if r.section == name]


def print_summary(rows: list[Row]) -> None:
    print("\n### summary")
    print_rows(rows)
    print_legend()


def seeds_section(measurements: Measurements, args: argparse.Namespace) -> None:
    print("## 1. env-steps/s against seeds (G = 8)")
    for env_name in args.envs:
        for tf in args.train_freqs:
            for seeds in args.seeds:
                measurements.measure("seeds", env_name, seeds, tf, 8, steps_for(args, seeds))
    print_summary(measurements.section("seeds"))


def group_size_section(measurements: Measurements, args: argparse.Namespace) -> None:
    print(f"\n## 2. seed_group_size at {args.group_seeds} seeds, Tank-v0, train_freq 1")
    for group in args.group_sizes:
        measurements.measure("group_size", "Tank-v0", args.group_seeds, 1, group, args.group_steps)
    group_rows = measurements.section("group_size")
    print_summary(group_rows)
    best = max(group_rows, key=lambda r: r.steps_per_s)
    best_cpu = max(group_rows, key=lambda r: r.steps_per_cpu_s)
    print(
        f"fastest: G = {best.group_size} ({best.steps_per_s:,.0f} env-steps/s); per "
        f"CPU-second: G = {best_cpu.group_size} ({best_cpu.steps_per_cpu_s:,.0f})"
    )


def peers_section(measurements: Measurements, args: argparse.Namespace) -> dict[str, Any]:
    """Every ``--peers-settings`` entry: rejax's rows beside jaxdqn's, by setting name."""
    peers: dict[str, Any] = {}
    for name in args.peers_settings:
        result = peer_setting(measurements, args, name)
        if result is not None:
            peers[name] = result
    return peers


def peer_setting(
    measurements: Measurements, args: argparse.Namespace, name: str
) -> dict[str, Any] | None:
    """rejax's rows of one setting (None if its run failed), each with jaxdqn's rates added."""
    sides = PEER_SETTINGS[name]
    print(f"\n## 3. peers: rejax DQN on CartPole-v1, setting {name!r}")
    print(f"rejax: {sides['rejax']}\njaxdqn: {sides['jaxdqn']}")
    result = run_peers(
        args.peers_seeds,
        [peer_steps(args, name, s) for s in args.peers_seeds],
        sides["rejax"],
        args.peers_timeout,
        cap_buffer=not args.peers_full_buffer,
        unrolled_threefry=args.peers_unrolled_threefry,
    )
    if result is None:
        return None
    print(
        f"rejax venv: {result['versions']}, devices {result['devices']}, threefry "
        + ("unrolled (jaxdqn's lowering)" if result["unrolled_threefry"] else "as shipped")
        + f", XLA_FLAGS {result['xla_flags']!r}"
    )
    print(
        f"{'seeds':>5} {'rejax st/s':>10} {'jaxdqn st/s':>11} {'jaxdqn/rejax':>12} "
        f"{'rejax st/CPU-s':>14} {'jaxdqn st/CPU-s':>15} {'per CPU-s':>9}"
    )
    fields = dict(sides["jaxdqn"])
    tf = fields.pop("train_freq")
    for p in result["rows"]:
        ours = measurements.measure(
            f"peers:{name}", "CartPole-v1", p["seeds"], tf, 8, p["steps_per_seed"], fields or None
        )
        p["jaxdqn_steps_per_s"] = ours.steps_per_s
        p["jaxdqn_steps_per_cpu_s"] = ours.steps_per_cpu_s
        print(
            f"{p['seeds']:>5} {p['steps_per_s']:>10,.0f} {ours.steps_per_s:>11,.0f} "
            f"{ours.steps_per_s / p['steps_per_s']:>12.2f} {p['steps_per_cpu_s']:>14,.0f} "
            f"{ours.steps_per_cpu_s:>15,.0f} "
            f"{ours.steps_per_cpu_s / p['steps_per_cpu_s']:>9.2f}"
        )
    print(
        "rejax: one jit of vmap(DQN.train) per device (its seeds split evenly over the "
        "devices, no padding), timed over the whole second call (compiled, its "
        "fill_buffer phase included); jaxdqn: rates after the first chunk "
        "(compile and learning_starts excluded). rejax's buffer_size per row: "
        + ", ".join(f"{p['buffer_size']:,}" for p in result["rows"])
        + (" (the setting's)" if args.peers_full_buffer else " (capped at the run length)")
    )
    return result


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    info = _common.machine_info(extra_packages=("gymnax",))
    _common.print_header("Training throughput: jaxdqn.train against the number of seeds", info)
    print(
        "DQNConfig SB3 defaults (batch 32, Adam, [64, 64], buffer capped at the run length), "
        "num_envs=1, train_freq as listed (tf=1: one update per env step); rates exclude the "
        "first chunk (compile + learning_starts). ratio = full training / learner-only "
        "ceiling, both in env-steps/s."
    )
    print(flush=True)
    measurements = Measurements(learner=not args.no_learner, rounds=args.rounds)
    seeds_section(measurements, args)
    if args.group_sizes:
        group_size_section(measurements, args)
    peers = peers_section(measurements, args) if args.peers else {}
    print(f"\npeak RSS {_common.peak_rss_mib():.0f} MiB; {_common.load_now()}")
    rows = measurements.rows
    _common.write_json(
        args.json,
        {
            "benchmark": "train_throughput",
            "command": _common.command_line(),
            "machine": info,
            "rows": [asdict(r) for r in rows],
            "peers": peers,
        },
    )
    return 0 if all(math.isfinite(r.steps_per_s) for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
