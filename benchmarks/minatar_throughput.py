"""Breakout-MinAtar with the MinAtar paper's DQN: jaxdqn over 16 seeds against the paper's own
``examples/dqn.py`` on one PyTorch thread, side by side in one run.

jaxdqn's side is ``presets.MINATAR`` on ``jaxdqn.make("gymnax:Breakout-MinAtar",
sticky_action_prob=0.1, use_minimal_action_set=False)`` (MinAtar's own defaults), with a
short ``total_timesteps``; its rates come after the first chunk, which holds the compilation
and the 5,000 random warm-up frames (``_common.timed_train``).

The paper's side is kenjyoung/MinAtar's ``examples/dqn.py``, which neither MinAtar's PyPI
package ships nor this repository copies (MinAtar is GPL-3.0): pass a checkout's copy with
``--paper-script`` (``git clone https://github.com/kenjyoung/MinAtar``). It runs in its own
virtual environment (``benchmarks/.minatar-venv``, made on first use from
``requirements-minatar.txt``: minatar 1.0.15 and CPU torch) on one PyTorch thread
(``OMP_NUM_THREADS=1 MKL_NUM_THREADS=1``, checked with ``torch.get_num_threads()``). Its one
patch is ``NUM_FRAMES``, made in a temporary copy. The script's "Time per frame" covers every
frame since its ``t_start``, the 5,000 random ones without updates included, so it runs at
two frame counts and the rate is the difference of frames over the difference of times:
training frames only, as on jaxdqn's side.

Beside the ratio: the FLOPs of a training frame (XLA's cost analysis of one compiled update
and one acting forward, checked against a count by hand) times the frame rate, as a
fraction of the machine's measured float32 matmul peak (one large matmul per JAX device, all
devices at once), and a profile: seed_group_size, the environment step alone and the update
alone on random batches, each laid out as the trainer lays out its seeds.

    python benchmarks/minatar_throughput.py --paper-script MinAtar/examples/dqn.py
    python benchmarks/minatar_throughput.py --quick --paper-script MinAtar/examples/dqn.py
    python benchmarks/minatar_throughput.py          # jaxdqn alone, and how to add the paper's
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import _common
import jaxdqn
from jaxdqn import presets
from jaxdqn.dqn.agent import gradient_update, iteration, learn, make_plan, step_keys
from jaxdqn.dqn.agent import init_seed as init_seed_state
from jaxdqn.dqn.buffer import Batch
from jaxdqn.dqn.update import Hyper, make_optimizer
from jaxdqn.envs.resolve import resolve_jax

HERE = Path(__file__).resolve().parent
MINATAR_VENV = HERE / ".minatar-venv"
MINATAR_REQUIREMENTS = HERE / "requirements-minatar.txt"
TORCH_CPU_INDEX = "https://download.pytorch.org/whl/cpu"
PAPER_REPO = "https://github.com/kenjyoung/MinAtar"
FRAMES_LINE = re.compile(r"^NUM_FRAMES = 5000000$", re.M)
ONE_THREAD = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
ENV_ID = "gymnax:Breakout-MinAtar"
ENV_KWARGS = {"sticky_action_prob": 0.1, "use_minimal_action_set": False}
MIN_ROUND_S, ROUNDS = 1.5, 3  # a profile measurement: its best of 3 rounds of >= 1.5 s


# -- the paper's script, in its own virtual environment -------------------------------------


def ensure_minatar_venv(timeout_s: int) -> Path:
    """The venv's python, made on first use: CPU torch from PyTorch's index if it answers,
    then ``requirements-minatar.txt`` from the registry (whose torch pin the first step
    already meets)."""
    python = MINATAR_VENV / "bin" / "python"
    if python.exists():
        return python
    print(f"creating {MINATAR_VENV} from {MINATAR_REQUIREMENTS.name} ...", flush=True)
    subprocess.run([sys.executable, "-m", "venv", str(MINATAR_VENV)], check=True)
    pip = [str(python), "-m", "pip", "install", "-q"]
    torch_pin = next(
        line.strip()
        for line in MINATAR_REQUIREMENTS.read_text().splitlines()
        if line.startswith("torch==")
    )
    cpu = subprocess.run(
        [*pip, "--timeout", "20", "--retries", "1", "--index-url", TORCH_CPU_INDEX, torch_pin],
        timeout=timeout_s,
    )
    if cpu.returncode != 0:
        print(f"{TORCH_CPU_INDEX} did not answer; torch comes from the registry", flush=True)
    subprocess.run([*pip, "-r", str(MINATAR_REQUIREMENTS)], check=True, timeout=timeout_s)
    return python


VERSIONS_SCRIPT = """
import json, torch
from importlib import metadata
print(json.dumps({
    "torch": torch.__version__, "minatar": metadata.version("minatar"),
    "numpy": metadata.version("numpy"), "torch_threads": torch.get_num_threads(),
    "torch_interop_threads": torch.get_num_interop_threads(),
    "cuda": torch.cuda.is_available(),
}))
"""


def peer_env() -> dict[str, str]:
    """This process's environment with one OpenMP / MKL thread for PyTorch."""
    return {**{k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}, **ONE_THREAD}


def script_identity(path: Path) -> dict[str, Any]:
    """The script's sha256 and, in a git checkout, its commit and whether it differs from it."""
    identity: dict[str, Any] = {
        "path": str(path),
        "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
        "commit": None,
        "modified": None,
    }
    git = ["git", "-C", str(path.parent)]
    try:
        head = subprocess.run([*git, "rev-parse", "HEAD"], capture_output=True, text=True)
        if head.returncode == 0:
            identity["commit"] = head.stdout.strip()
            status = subprocess.run(
                [*git, "status", "--porcelain", "--", path.name], capture_output=True, text=True
            )
            identity["modified"] = bool(status.stdout.strip())
    except OSError:  # no git on this machine
        pass
    return identity


def patched_script(source: Path, frames: int, folder: Path) -> Path:
    """A copy of ``source`` in ``folder`` whose one change is ``NUM_FRAMES = frames``."""
    text = source.read_text()
    found = len(FRAMES_LINE.findall(text))
    if found != 1:
        raise ValueError(f"{source}: the line 'NUM_FRAMES = 5000000' appears {found} times, not 1")
    target = folder / f"dqn_{frames}.py"
    target.write_text(FRAMES_LINE.sub(f"NUM_FRAMES = {frames}", text))
    return target


def run_paper_script(python: Path, source: Path, frames: int, timeout_s: int) -> dict[str, Any]:
    """``python dqn.py -g breakout -o <tmp>/out -v`` at ``frames`` frames: the seconds of its
    frame loop (its last "Time per frame" × frames) and of the whole process."""
    with tempfile.TemporaryDirectory(prefix="minatar-dqn-") as folder:
        script = patched_script(source, frames, Path(folder))
        command = [str(python), script.name, "-g", "breakout", "-o", f"{folder}/out", "-v"]
        start = time.perf_counter()
        proc = subprocess.run(
            command, cwd=folder, env=peer_env(), capture_output=True, text=True, timeout=timeout_s
        )
        process_s = time.perf_counter() - start
    if proc.returncode != 0:
        raise RuntimeError(f"dqn.py exited {proc.returncode}:\n{proc.stderr[-3000:]}")
    # logging.basicConfig writes to stderr; read both streams in case that changes.
    per_frame = re.findall(r"Time per frame: ([0-9.eE+-]+)", proc.stderr + proc.stdout)
    if not per_frame:
        raise RuntimeError(f"dqn.py printed no 'Time per frame':\n{proc.stderr[-3000:]}")
    return {
        "frames": frames,
        "seconds_per_frame": float(per_frame[-1]),
        "loop_s": float(per_frame[-1]) * frames,
        "process_s": process_s,
    }


def measure_paper(script: Path, frame_counts: tuple[int, int], timeout_s: int) -> dict | None:
    """The paper's script at two frame counts; training frames per second from their
    difference. None (and why, printed) when it cannot run."""
    try:
        python = ensure_minatar_venv(timeout_s)
        probe = subprocess.run(
            [str(python), "-c", VERSIONS_SCRIPT],
            env=peer_env(),
            capture_output=True,
            text=True,
            check=True,
            timeout=timeout_s,
        )
    except (subprocess.SubprocessError, OSError) as error:
        print(f"the paper's script skipped: could not build {MINATAR_VENV}: {error}")
        return None
    versions = json.loads(probe.stdout.strip().splitlines()[-1])
    identity = script_identity(script)
    print(
        f"paper script: {identity['path']}, sha256 {identity['sha256']}, "
        f"commit {identity['commit'] or 'unknown (not in a git checkout)'}"
        + (" (differs from that commit)" if identity["modified"] else "")
    )
    print(
        f"venv {MINATAR_VENV.name}: torch {versions['torch']}, minatar {versions['minatar']}, "
        f"numpy {versions['numpy']}; torch.get_num_threads() = {versions['torch_threads']} "
        f"under {' '.join(f'{k}={v}' for k, v in ONE_THREAD.items())}; CUDA {versions['cuda']}"
    )
    if versions["torch_threads"] != 1:
        print("the paper's script skipped: PyTorch would not run on one thread")
        return None
    runs = []
    for frames in frame_counts:
        runs.append(run_paper_script(python, script, frames, timeout_s))
        r = runs[-1]
        print(
            f"  dqn.py at {frames:,} frames: frame loop {r['loop_s']:.1f} s "
            f"({r['seconds_per_frame'] * 1e3:.3f} ms/frame), process {r['process_s']:.1f} s",
            flush=True,
        )
    (short, long) = runs
    frames_per_s = (long["frames"] - short["frames"]) / (long["loop_s"] - short["loop_s"])
    print(
        f"  training frames/s (frames {short['frames']:,} → {long['frames']:,}, difference of "
        f"frames over difference of loop times): {frames_per_s:,.1f}"
    )
    return {"script": identity, "versions": versions, "runs": runs, "frames_per_s": frames_per_s}


# -- jaxdqn's side --------------------------------------------------------------------------


def make_env() -> tuple[Any, Any]:
    return jaxdqn.make(ENV_ID, **ENV_KWARGS)


def minatar_config(steps: int, group: int | None) -> jaxdqn.DQNConfig:
    """The paper's config for ``steps`` frames per seed (learning_starts stays 5,000; ε's
    decay length changes with the budget, which costs nothing in speed); ``group`` None: the
    trainer chooses."""
    return presets.MINATAR.replace(total_timesteps=steps, seed_group_size=group)


def train_row(env: Any, seeds: int, group: int | None, steps: int) -> dict[str, Any]:
    run = _common.timed_train(minatar_config(steps, group), env, seeds)
    chosen = run.result.config.seed_group_size
    devices = min(len(jax.devices()), -(-seeds // chosen))
    row = {
        "seeds": seeds,
        "group_size": chosen,
        "chosen_by_trainer": group is None,
        "devices": devices,
        "steps_per_seed": steps,
        "timed_steps": run.timed_steps,
        "timed_s": run.timed_s,
        "frames_per_s": run.steps_per_s,
        "frames_per_s_per_seed": run.steps_per_s / seeds,
        "frames_per_cpu_s": run.steps_per_cpu_s,
        "cpu_percent": run.cpu_percent,
        "first_chunk_s": run.first_chunk_s,
        "total_s": run.total_s,
        "peak_rss_mib": _common.peak_rss_mib(),
    }
    print(
        f"  G={chosen:>2}{' (the trainer chose it)' if group is None else ''} devices {devices}: {row['frames_per_s']:,.0f} frames/s "
        f"({row['frames_per_s_per_seed']:,.1f} per seed; {row['frames_per_cpu_s']:,.0f} per "
        f"CPU-second, CPU {row['cpu_percent']:.0f}%), first chunk {row['first_chunk_s']:.1f} s, "
        f"whole call {row['total_s']:.1f} s; {_common.load_now()}",
        flush=True,
    )
    return row


# -- the profile: pieces of a training frame, laid out as the trainer lays out seeds --------


def rate_on_devices(
    init_group: Callable, step_group: Callable, seeds: int, group: int, chunk: int
) -> float:
    """Seed-steps per second of ``step_group`` (one step of a group of ``group`` seeds): seeds
    in groups, ``lax.map`` over a device's groups, a ``lax.scan`` of ``chunk`` steps, one
    thread per device; the best of ``ROUNDS`` rounds of at least ``MIN_ROUND_S`` each, after a
    compiling call. Padding seeds compute (as in the trainer); the rate counts real seeds."""
    num_groups = -(-seeds // group)
    devices = jax.devices()[: min(len(jax.devices()), num_groups)]
    per_device = -(-num_groups // len(devices))

    def run_block(block):
        def run_group(state):
            return jax.lax.scan(lambda s, _: (step_group(s), None), state, None, chunk)[0]

        return jax.lax.map(run_group, block)

    init = jax.jit(lambda ids: jax.lax.map(init_group, ids.reshape(per_device, group)))
    run = jax.jit(run_block, donate_argnums=0)
    ids = np.arange(per_device * group * len(devices)).reshape(len(devices), -1)
    blocks = [init(jax.device_put(ids[i], d)) for i, d in enumerate(devices)]

    def drive(i: int, count: int) -> None:
        for _ in range(count):
            blocks[i] = run(blocks[i])
        jax.block_until_ready(blocks[i])

    def timed(count: int) -> float:
        start = time.perf_counter()
        list(pool.map(lambda i: drive(i, count), range(len(devices))))
        return time.perf_counter() - start

    with ThreadPoolExecutor(len(devices)) as pool:
        timed(1)  # compiles
        count = max(1, math.ceil(MIN_ROUND_S / timed(1)))
        # The best round: other processes share the cores, and only ever slow a round down.
        elapsed = min(timed(count) for _ in range(ROUNDS))
    return seeds * count * chunk / elapsed


def env_step_rate(env: Any, seeds: int, group: int) -> float:
    """The environment alone: uniform actions, the step with its automatic reset; the
    observation and reward are carried, so that XLA cannot drop the rendering."""
    _, environment, env_params = resolve_jax(env)
    num_actions = int(environment.num_actions)

    def init_seed(seed):
        key = jax.random.key(seed)
        obs, env_state = environment.reset(key, env_params)
        return key, env_state, obs, jnp.float32(0)

    def step_seed(carry):
        key, env_state, _, total = carry
        key, key_action, key_step = jax.random.split(key, 3)
        action = jax.random.randint(key_action, (), 0, num_actions)
        obs, env_state, reward, *_ = environment.step(key_step, env_state, action, env_params)
        return key, env_state, obs, total + reward

    return rate_on_devices(jax.vmap(init_seed), jax.vmap(step_seed), seeds, group, 500)


def trainer_step_rate(plan: Any, env_params: Any, seeds: int, group: int, whole: bool) -> float:
    """The trainer's own step at a frame past the warm-up, on a seed's real state (its
    buffer, network, optimizer): ``dqn.agent.learn`` (sampling, the update, the divergence
    guard) or, ``whole``, ``dqn.agent.iteration`` (acting, the environment, storing, learning,
    the target's schedule). The step index stays fixed: the same row is written again."""
    t = jnp.int32(plan.config.learning_starts + 1_000)
    hyper = Hyper.from_config(plan.config)

    def init_seed(seed):
        return init_seed_state(plan, seed.astype(jnp.int32), hyper, env_params)

    def step_seed(state):
        if whole:
            return iteration(plan, state, t)[0]
        return learn(plan, state, step_keys(plan, state.seed, t).learn, t)[0]

    return rate_on_devices(jax.vmap(init_seed), jax.vmap(step_seed), seeds, group, 200)


def update_state(plan: Any, seed: jax.Array, pool: int = 16) -> dict[str, Any]:
    """One seed's network, target, optimizer state and ``pool`` random batches of 0/1 images
    (MinAtar's observations)."""
    key_net, key_data = jax.random.split(jax.random.key(seed))
    params = plan.network.init(key_net, jnp.zeros((1, *plan.obs_shape), plan.obs_dtype))
    keys = jax.random.split(key_data, 3)
    shape = (pool, plan.batch_size)
    images = (pool, plan.batch_size, *plan.obs_shape)
    batches = Batch(
        obs=jax.random.bernoulli(keys[0], 0.1, images).astype(plan.obs_dtype),
        action=jax.random.randint(keys[1], shape, 0, plan.num_actions),
        returns=jnp.zeros(shape),
        discount=jnp.full(shape, plan.config.gamma),
        next_obs=jax.random.bernoulli(keys[2], 0.1, images).astype(plan.obs_dtype),
    )
    opt_state = make_optimizer(plan.config).init(params)
    return {
        "params": params,
        "target": params,
        "opt": opt_state,
        "batches": batches,
        "u": jnp.int32(0),
    }


def update_rate(plan: Any, seeds: int, group: int) -> float:
    """jaxdqn's ``gradient_update`` alone (no sampling, no divergence guard) on batches made
    once: updates per second summed over seeds."""

    def step_seed(state):
        pool = state["batches"].action.shape[0]
        batch = jax.tree.map(lambda x: x[state["u"] % pool], state["batches"])
        params, opt, _, _ = gradient_update(
            plan, state["params"], state["target"], state["opt"], batch
        )
        return {**state, "params": params, "opt": opt, "u": state["u"] + 1}

    init = jax.vmap(lambda seed: update_state(plan, seed))
    return rate_on_devices(init, jax.vmap(step_seed), seeds, group, 200)


# -- FLOPs: XLA's count of one update and one acting forward, and a count by hand -----------


def flops_per_frame(plan: Any) -> dict[str, float]:
    """FLOPs of one training frame of one seed: an update (online forward and backward on
    the batch, target forward on the next observations, RMSProp) and the acting forward."""
    update, act = _common.update_flops(plan), _common.act_flops(plan)
    h, w, c = plan.obs_shape
    k, filters = plan.config.cnn_kernels[0], plan.config.cnn_channels[0]
    (hidden,) = plan.config.net_arch
    conv_out = (h - k + 1) * (w - k + 1) * filters
    conv, dense = 2 * conv_out * k * k * c, 2 * conv_out * hidden
    head = 2 * hidden * plan.num_actions
    forward = conv + dense + head
    # Backward: weight gradients of every layer, input gradients of all but the conv.
    backward = conv + 2 * (dense + head)
    by_hand = plan.batch_size * (2 * forward + backward) + forward
    return {
        "xla_update": update,
        "xla_act": act,
        "xla_frame": update + act,
        "by_hand_frame": by_hand,
        "by_hand_forward": forward,
        "by_hand_conv_share": conv / forward,
    }


# -- main -----------------------------------------------------------------------------------


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--paper-script",
        type=Path,
        help=f"MinAtar's examples/dqn.py (git clone {PAPER_REPO}); without it, jaxdqn alone",
    )
    parser.add_argument("--seeds", type=int, default=16)
    parser.add_argument(
        "--group-size",
        type=int,
        default=None,
        help="seed_group_size of the headline (default: none set, the trainer chooses)",
    )
    parser.add_argument(
        "--profile-group-sizes", type=int, nargs="*", default=[8, 16], help="other G to train"
    )
    parser.add_argument("--steps", type=int, default=10_000, help="frames per seed (jaxdqn)")
    parser.add_argument(
        "--paper-frames", type=int, nargs=2, default=[10_000, 30_000], metavar=("SHORT", "LONG")
    )
    parser.add_argument("--timeout", type=int, default=1_800, help="seconds per peer process")
    parser.add_argument("--quick", action="store_true", help="smoke run: 2 seeds, tiny budgets")
    parser.add_argument("--json", help="write the numbers to this file")
    args = parser.parse_args(argv)
    if args.quick:
        args.seeds, args.group_size, args.profile_group_sizes = 2, 1, [2]
        args.steps, args.paper_frames = 10_000, [5_200, 5_600]
    warmup = presets.MINATAR.learning_starts
    if args.paper_frames[1] <= args.paper_frames[0] or args.paper_frames[0] <= warmup:
        parser.error(
            f"--paper-frames: SHORT must exceed the {warmup:,} warm-up frames, "
            "and LONG must exceed SHORT"
        )
    # The trainer's chunks divide the run: a multiple of 5,000 makes the first chunk (the
    # untimed one) exactly the warm-up, and every timed frame a training frame.
    if args.steps <= warmup or args.steps % warmup:
        parser.error(f"--steps must be a multiple of learning_starts ({warmup:,}) above it")
    return args


def profile(env: Any, args: argparse.Namespace, rows: list[dict]) -> dict[str, Any]:
    """The pieces of a training frame at the headline's layout, each alone, beside its
    training rate: seconds per frame (summed over seeds) of each, as a share of training's."""
    _, environment, env_params = resolve_jax(env)
    seeds, group = args.seeds, rows[0]["group_size"]  # the headline's, as it ran
    plan = make_plan(minatar_config(args.steps, group), environment, env_params)
    rates = {
        "env_step": env_step_rate(env, seeds, group),
        "update": update_rate(plan, seeds, group),
        "learn": trainer_step_rate(plan, env_params, seeds, group, whole=False),
        "iteration": trainer_step_rate(plan, env_params, seeds, group, whole=True),
        "training": next(r for r in rows if r["group_size"] == group)["frames_per_s"],
    }
    share = {k: rates["training"] / v for k, v in rates.items()}
    names = {
        "env_step": "the environment step alone (uniform actions)",
        "update": "the update alone (gradient_update on batches made once)",
        "learn": "dqn.agent.learn: sampling + the update + the divergence guard",
        "iteration": "dqn.agent.iteration: + acting, the env step, storing, the target schedule",
        "training": "training (jaxdqn.train, after the first chunk)",
    }
    print(
        f"  {seeds} seeds, G={group}; per second summed over seeds, and the share of a "
        "training frame's time"
    )
    for key, name in names.items():
        print(f"  {rates[key]:>12,.0f}/s  {share[key]:>6.1%}  {name}")
    return {"rates": rates, "share_of_training_frame": share}


def summary(rows: list[dict], paper: dict | None, flops: dict, peak: float) -> dict[str, Any]:
    """The headline (the first row) against the paper's script, and every row's ratio. Per
    core: jaxdqn's process uses every core (one device per core, or one device's intra-op
    threads), the paper's script one."""
    headline, ours = rows[0], rows[0]["frames_per_s"]
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    out = {
        "jaxdqn_frames_per_s": ours,
        "jaxdqn_flop_fraction": ours * flops["xla_frame"] / peak,
        "peak_flops": peak,
        "cores": cores,
    }
    print(
        f"jaxdqn, {headline['seeds']} seeds (G={headline['group_size']}, "
        f"{headline['devices']} devices): {ours:,.0f} frames/s summed over seeds, "
        f"{headline['frames_per_s_per_seed']:,.1f} per seed; "
        f"{ours * flops['xla_frame'] / 1e9:,.1f} GFLOP/s = {out['jaxdqn_flop_fraction']:.1%} "
        f"of the measured matmul peak of {peak / 1e9:,.1f} GFLOP/s ({len(jax.devices())} devices)"
    )
    if paper is None:
        return out
    theirs = paper["frames_per_s"]
    out.update(
        paper_frames_per_s=theirs,
        ratio=ours / theirs,
        ratio_per_core=ours / theirs / cores,
        paper_flop_fraction=theirs * flops["xla_frame"] / (peak / len(jax.devices())),
    )
    print(
        f"the paper's dqn.py, one seed on one PyTorch thread: {theirs:,.1f} frames/s; "
        f"{out['paper_flop_fraction']:.1%} of one device's share of the matmul peak"
    )
    print(
        f"ratio jaxdqn / paper: {out['ratio']:.2f}×; per core (jaxdqn on {cores} cores, the "
        f"paper's script on 1): {out['ratio_per_core']:.2f}×"
    )
    for row in rows[1:]:
        ratio = row["frames_per_s"] / theirs
        print(
            f"  G={row['group_size']} ({row['devices']} device{'s' * (row['devices'] > 1)}): "
            f"{ratio:.2f}×, "
            f"{ratio / cores:.2f}× per core"
        )
    return out


def paper_side(args: argparse.Namespace) -> dict[str, Any] | None:
    if args.paper_script is None:
        print(
            "the paper's script skipped: pass --paper-script PATH, MinAtar's examples/dqn.py "
            f"(git clone {PAPER_REPO}, then --paper-script MinAtar/examples/dqn.py)\n"
        )
        return None
    print("## the paper's examples/dqn.py, one seed, one PyTorch thread")
    paper = measure_paper(args.paper_script.resolve(), tuple(args.paper_frames), args.timeout)
    print(flush=True)
    return paper


def print_flops(flops: dict[str, float]) -> None:
    print(
        f"  FLOPs per training frame of a seed: XLA's cost analysis "
        f"{flops['xla_frame'] / 1e6:.2f} M "
        f"(the update {flops['xla_update'] / 1e6:.2f} M, the acting forward "
        f"{flops['xla_act'] / 1e6:.3f} M); by hand {flops['by_hand_frame'] / 1e6:.2f} M "
        f"(matmuls only; the conv {flops['by_hand_conv_share']:.1%} of a forward)"
    )


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    info = _common.machine_info(extra_packages=("gymnax",))
    _common.print_header("MinAtar Breakout: jaxdqn over seeds against the paper's dqn.py", info)
    options = ", ".join(f"{k}={v!r}" for k, v in ENV_KWARGS.items())
    print(
        f"jaxdqn: presets.MINATAR with total_timesteps {args.steps:,}, {args.seeds} seeds, "
        f"jaxdqn.make({ENV_ID!r}, {options})"
    )
    peaks = [_common.matmul_peak()]
    print(f"measured float32 matmul peak: {peaks[0] / 1e9:,.1f} GFLOP/s\n", flush=True)
    paper = paper_side(args)
    env = make_env()
    print(f"## jaxdqn training, {args.seeds} seeds (rates after the first chunk)")
    groups = [args.group_size, *args.profile_group_sizes]
    rows = [train_row(env, args.seeds, group, args.steps) for group in groups]
    print("\n## profile")
    pieces = profile(env, args, rows)
    _, environment, env_params = resolve_jax(env)
    flops = flops_per_frame(make_plan(minatar_config(args.steps, 1), environment, env_params))
    print_flops(flops)
    peaks.append(_common.matmul_peak())
    print(
        f"  measured float32 matmul peak ({_common.MATMUL_N}² matmuls, one per JAX device, all at "
        f"once, best round): {peaks[0] / 1e9:,.1f} GFLOP/s at the start, "
        f"{peaks[1] / 1e9:,.1f} at the end; the higher is the peak"
    )
    print("\n## summary")
    result = summary(rows, paper, flops, max(peaks))
    print(f"peak RSS {_common.peak_rss_mib():.0f} MiB; {_common.load_now()}")
    record = {"benchmark": "minatar_throughput", "command": _common.command_line()}
    record.update(machine=info, paper=paper, rows=rows, profile=pieces, flops=flops)
    _common.write_json(args.json, {**record, "matmul_peaks": peaks, "summary": result})
    return 0 if all(math.isfinite(r["frames_per_s"]) for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
