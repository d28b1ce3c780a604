"""Image Q-network: update rate of convolutional torsos vmapped over seeds, PyTorch beside,
and whole training runs of ReachImage-v0 beside Reach-v0.

The network is the ``reach_er_tn`` experiment's image network (its ``full`` scale): 32×32×2
uint8 observations scaled to [0, 1], convolutions (16, 32) 3×3 stride 2 ``SAME`` with ReLU,
dense (64, 64), 10 actions, ``net_init="torch"``.

1. Update rate. One update of one seed: the DQN loss of a batch of 32 (online forward and
   backward, target forward on the next observations), global-norm clipping and Adam —
   ``jaxdqn.dqn.update``'s ``dqn_loss`` and ``make_optimizer`` with the experiment's config.
   Harness: ``jax.jit`` of a ``lax.scan`` over updates, the body ``jax.vmap``-ed over seeds,
   on one CPU device. Each seed has a pool of random batches; update ``u`` takes batch
   ``u % pool``. (With one fixed batch the target forward is loop-invariant, as XLA may
   see: measured, an update then looked ~1.6× cheaper than with a pool.) Compilation
   is excluded (a warm-up call); the contenders' timed calls alternate in rounds, so that load
   from other processes falls on them alike; the best round is reported, per wall second and
   per CPU-second (XLA:CPU may run independent ops of one computation on a second thread).
   Torsos, each ``QNetwork`` with another ``conv`` layer factory, all with ``nn.Conv``'s
   parameters (``Conv_i/kernel [3, 3, C, F]``, ``bias [F]``; checked: the same parameters for
   the same key, and the same Q-values to float32 rounding):

   - ``nn.Conv (before)``: flax's convolution (``lax.conv_general_dilated``,
     ``agents.networks.flax_conv``). Under ``vmap``
     with per-seed kernels it becomes a grouped convolution (one group per seed).
   - ``im2col: lax patches``: ``lax.conv_general_dilated_patches`` (features ordered
     ``(C, kh, kw)``, so the kernel is transposed) times the flattened kernel.
   - ``space-to-depth``: the padded image as 2×2 blocks (4·C channels), then a 2×2 stride-1
     convolution as 4 slices times a zero-padded 4×4 kernel (16·C features instead of 9·C).
   - ``im2col: slices (jaxdqn)``: ``QNetwork`` itself: 9 strided slices times the flattened
     kernel (``agents.networks.ConvLayer``).
   - ``PyTorch``: the same network in PyTorch (``torch.set_num_threads(1)``, NCHW, one seed):
     the same update (Huber loss, target forward under ``no_grad``, ``clip_grad_norm_``,
     ``torch.optim.Adam``), its weights copied from jaxdqn's and its Q-values checked equal.

2. Training: ``jaxdqn.train(config, env, seeds)`` of ``ReachImage-v0`` (32×32) and
   ``Reach-v0`` with the same config: the experiment's, ``total_timesteps`` shortened, and
   for Reach-v0 ``--reach-factor`` times longer, so that its timed part lasts seconds (its
   replay buffer is then larger, which costs memory, not time). Rates are environment steps
   summed over seeds, timed from the end of the first chunk (the compile and the
   ``learning_starts`` warm-up) to the end of the last.

    python benchmarks/image_throughput.py                # the default run, a few minutes
    python benchmarks/image_throughput.py --quick        # a smoke run, a minute or two
    python benchmarks/image_throughput.py --json i.json  # also write the numbers
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax

import _common
import jaxdqn
from jaxdqn.dqn.buffer import Batch
from jaxdqn.dqn.networks import ConvLayer, flax_conv, q_network
from jaxdqn.dqn.update import dqn_loss, make_optimizer
from jaxdqn.experiments.reach_er_tn import SCALES
from jaxdqn.io.results import cpu_name

CONFIG, IMAGE_SIZE = SCALES["full"]
NUM_ACTIONS = 10
OBS_SHAPE = (IMAGE_SIZE, IMAGE_SIZE, 2)
POOL = 4  # random batches per seed
UPDATES_PER_CALL = 8  # updates of every seed in one timed call (the old torso: 2, it is slow)


# -- the candidate torsos: nn.Conv's parameters, other ways to apply them --------------------


def _same_pads(size: int) -> tuple[int, int, int]:
    """Output size and (low, high) padding of a 3×3 stride-2 ``SAME`` convolution."""
    out = -(-size // 2)
    total = max(2 * out + 1 - size, 0)
    return out, total // 2, total - total // 2


def conv_lax_patches(x: jax.Array, kernel: jax.Array) -> jax.Array:
    patches = jax.lax.conv_general_dilated_patches(
        x, (3, 3), (2, 2), "SAME", dimension_numbers=("NHWC", "HWIO", "NHWC")
    )
    # The patches' features are channel-major (C, kh, kw).
    flat = kernel.transpose(2, 0, 1, 3).reshape(-1, kernel.shape[-1])
    return (patches.reshape(-1, patches.shape[-1]) @ flat).reshape((*patches.shape[:-1], -1))


def conv_space_to_depth(x: jax.Array, kernel: jax.Array) -> jax.Array:
    n, h, w, c = x.shape
    (ho, top, _), (wo, left, _) = _same_pads(h), _same_pads(w)
    # Pad to 2·(out+1) a side, then 2×2 blocks: [N, ho+1, wo+1, (di, dj, C)].
    x = jnp.pad(x, ((0, 0), (top, 2 * ho + 2 - h - top), (left, 2 * wo + 2 - w - left), (0, 0)))
    x = x.reshape(n, ho + 1, 2, wo + 1, 2, c).transpose(0, 1, 3, 2, 4, 5)
    x = x.reshape(n, ho + 1, wo + 1, 4 * c)
    cols = [x[:, i : i + ho, j : j + wo, :] for i in range(2) for j in range(2)]
    patches = jnp.concatenate(cols, axis=-1)  # features (bi, bj, di, dj, C)
    # Kernel row 2·bi + di, column 2·bj + dj; row and column 3 are zero.
    k4 = jnp.pad(kernel, ((0, 1), (0, 1), (0, 0), (0, 0))).reshape(2, 2, 2, 2, c, -1)
    k4 = k4.transpose(0, 2, 1, 3, 4, 5).reshape(16 * c, -1)
    return (patches.reshape(-1, 16 * c) @ k4).reshape(n, ho, wo, -1)


class CandidateConv(nn.Module):
    """``nn.Conv``'s parameters, in its order, applied by ``conv_fn(x, kernel)``."""

    features: int
    kernel_init: Callable
    bias_init: Callable
    conv_fn: Callable

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        shape = (3, 3, x.shape[-1], self.features)
        kernel = self.param("kernel", self.kernel_init, shape, jnp.float32)
        bias = self.param("bias", self.bias_init, (self.features,), jnp.float32)
        return self.conv_fn(x, kernel) + bias


def candidate_conv(conv_fn: Callable) -> Callable[..., nn.Module]:
    """A ``QNetwork.conv`` whose layers apply ``nn.Conv``'s parameters by ``conv_fn(x, kernel)``
    (3×3, stride 2, ``SAME``: the only convolution the candidates compute)."""

    def make(features: int, *, kernel: int, stride: int, padding: str, **kwargs) -> nn.Module:
        assert (kernel, stride, padding) == (3, 2, "same"), (kernel, stride, padding)
        return CandidateConv(features, conv_fn=conv_fn, **kwargs)

    return make


OLD, NEW = "nn.Conv (before)", "im2col: slices (jaxdqn)"
TORSOS = {
    OLD: flax_conv,
    "im2col: lax patches": candidate_conv(conv_lax_patches),
    "space-to-depth": candidate_conv(conv_space_to_depth),
    NEW: ConvLayer,
}
TORCH = "PyTorch, 1 thread"


def network(torso: str) -> nn.Module:
    return q_network(CONFIG, NUM_ACTIONS, image=True).clone(conv=TORSOS[torso])


def random_batches(key: jax.Array, shape: Sequence[int]) -> Batch:
    keys = jax.random.split(key, 4)
    images = lambda k: jax.random.randint(k, (*shape, *OBS_SHAPE), 0, 256).astype(jnp.uint8)  # noqa: E731
    return Batch(
        obs=images(keys[0]),
        action=jax.random.randint(keys[1], shape, 0, NUM_ACTIONS),
        returns=jax.random.uniform(keys[2], shape, minval=-1.0, maxval=0.0),
        discount=jnp.full(shape, CONFIG.gamma),
        next_obs=images(keys[3]),
    )


def check_torsos() -> float:
    """Every torso: jaxdqn's parameters for the same key, and its Q-values; the largest |ΔQ|."""
    obs = random_batches(jax.random.key(1), (CONFIG.batch_size,)).obs
    zeros = jnp.zeros((1, *OBS_SHAPE), jnp.uint8)
    reference_params = network(NEW).init(jax.random.key(0), zeros)
    reference_q = network(NEW).apply(reference_params, obs)
    worst = 0.0
    for torso in TORSOS:
        params = network(torso).init(jax.random.key(0), zeros)
        assert jax.tree.structure(params) == jax.tree.structure(reference_params), torso
        for a, b in zip(jax.tree.leaves(params), jax.tree.leaves(reference_params), strict=True):
            assert a.dtype == b.dtype and np.array_equal(a, b), torso
        q = network(torso).apply(params, obs)
        worst = max(worst, float(jnp.abs(q - reference_q).max()))
    assert worst < 1e-4, worst
    return worst


# -- contenders: a timed call -> seed-updates done ---------------------------------------------


@dataclass
class Contender:
    name: str
    seeds: int
    call: Callable[[], int]  # runs one timed call, returns the seed-updates it did
    compile_s: float = float("nan")
    rounds: list[tuple[float, float]] = field(default_factory=list)  # (wall s, CPU s) per update


def jax_contender(torso: str, seeds: int, device: jax.Device) -> Contender:
    net = network(torso)
    per_call = 2 if torso == OLD else UPDATES_PER_CALL
    optimizer = make_optimizer(CONFIG)

    def init_seed(seed):
        key_net, key_data = jax.random.split(jax.random.key(seed))
        params = net.init(key_net, jnp.zeros((1, *OBS_SHAPE), jnp.uint8))
        return {
            "params": params,
            "target_params": jax.tree.map(lambda x: x * 1.0, params),
            "opt_state": optimizer.init(params),
            "batches": random_batches(key_data, (POOL, CONFIG.batch_size)),
        }

    def update(state, u):
        batch = jax.tree.map(lambda x: x[u % POOL], state["batches"])
        grads, _ = jax.grad(dqn_loss, has_aux=True)(
            state["params"], state["target_params"], batch, net.apply, CONFIG
        )
        updates, opt_state = optimizer.update(grads, state["opt_state"], state["params"])
        params = optax.apply_updates(state["params"], updates)
        return {**state, "params": params, "opt_state": opt_state}

    def run(state, u0):
        def body(carry, u):
            return jax.vmap(lambda s: update(s, u))(carry), None

        return jax.lax.scan(body, state, u0 + jnp.arange(per_call))[0]

    run_jit = jax.jit(run, donate_argnums=0)
    seed_ids = jax.device_put(np.arange(seeds, dtype=np.int32), device)
    box = {"state": jax.jit(jax.vmap(init_seed))(seed_ids), "u": 0}

    def call() -> int:
        u0 = jax.device_put(np.int32(box["u"]), device)
        box["state"] = jax.block_until_ready(run_jit(box["state"], u0))
        box["u"] += per_call
        return seeds * per_call

    start = time.perf_counter()
    call()
    contender = Contender(torso, seeds, call)
    contender.compile_s = time.perf_counter() - start
    return contender


def torch_contender() -> tuple[Contender, float]:
    """The same network and update in PyTorch, one thread; and its largest |ΔQ| vs jaxdqn."""
    import torch
    from torch import nn as tnn
    from torch.nn import functional as F

    torch.set_num_threads(1)

    class TorchQ(tnn.Module):
        def __init__(self):
            super().__init__()
            channels = (OBS_SHAPE[-1], *CONFIG.cnn_channels)
            self.convs = tnn.ModuleList(
                tnn.Conv2d(a, b, 3, stride=2) for a, b in itertools.pairwise(channels)
            )
            side = OBS_SHAPE[0]
            for _ in CONFIG.cnn_channels:
                side = -(-side // 2)
            widths = (side * side * channels[-1], *CONFIG.net_arch, NUM_ACTIONS)
            self.dense = tnn.ModuleList(tnn.Linear(a, b) for a, b in itertools.pairwise(widths))

        def forward(self, obs):  # obs: uint8 [N, H, W, C]
            x = obs.permute(0, 3, 1, 2).float() / 255.0
            for conv in self.convs:
                (_, top, bottom), (_, left, right) = (_same_pads(s) for s in x.shape[2:])
                x = F.relu(conv(F.pad(x, (left, right, top, bottom))))  # lax's SAME padding
            x = x.permute(0, 2, 3, 1).flatten(1)  # flattened (h, w, c), as in jaxdqn
            for layer in self.dense[:-1]:
                x = F.relu(layer(x))
            return self.dense[-1](x)

    jax_params = network(NEW).init(jax.random.key(0), jnp.zeros((1, *OBS_SHAPE), jnp.uint8))
    p = jax.tree.map(np.array, jax_params["params"])  # writable copies
    online = TorchQ()
    with torch.no_grad():
        for i, conv in enumerate(online.convs):
            kernel = p[f"Conv_{i}"]["kernel"].transpose(3, 2, 0, 1).copy()  # HWIO -> OIHW
            conv.weight.copy_(torch.from_numpy(kernel))
            conv.bias.copy_(torch.from_numpy(p[f"Conv_{i}"]["bias"]))
        for i, layer in enumerate(online.dense):
            layer.weight.copy_(torch.from_numpy(p[f"Dense_{i}"]["kernel"].T.copy()))
            layer.bias.copy_(torch.from_numpy(p[f"Dense_{i}"]["bias"]))
    target = TorchQ()
    target.load_state_dict(online.state_dict())
    pool = random_batches(jax.random.key(2), (POOL, CONFIG.batch_size))
    fields = (pool.obs, pool.action, pool.returns, pool.discount, pool.next_obs)
    batches = [tuple(torch.from_numpy(np.array(x[i])) for x in fields) for i in range(POOL)]
    with torch.no_grad():
        obs = batches[0][0]
        q_torch = online(obs).numpy()
    q_jax = np.asarray(network(NEW).apply(jax_params, jnp.asarray(obs.numpy())))
    delta = float(np.abs(q_torch - q_jax).max())
    assert delta < 1e-4, delta
    optimizer = torch.optim.Adam(online.parameters(), lr=CONFIG.learning_rate, eps=CONFIG.adam_eps)
    count = {"u": 0}

    def update(batch):
        obs, action, returns, discount, next_obs = batch
        with torch.no_grad():
            target_q = returns + discount * target(next_obs).max(dim=1).values
        q = online(obs).gather(1, action.long()[:, None])[:, 0]
        loss = F.huber_loss(q, target_q, delta=1.0)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        tnn.utils.clip_grad_norm_(online.parameters(), CONFIG.max_grad_norm)
        optimizer.step()

    def call() -> int:
        for _ in range(UPDATES_PER_CALL):
            update(batches[count["u"] % POOL])
            count["u"] += 1
        return UPDATES_PER_CALL

    start = time.perf_counter()
    call()
    contender = Contender(TORCH, 1, call)
    contender.compile_s = time.perf_counter() - start
    return contender, delta


def time_rounds(contenders: list[Contender], rounds: int, round_s: float) -> None:
    """Each round, each contender in turn runs calls for at least ``round_s`` seconds."""
    for r in range(rounds):
        for c in contenders:
            done, start, cpu_start = 0, time.perf_counter(), _common.cpu_seconds()
            while True:
                done += c.call()
                elapsed = time.perf_counter() - start
                if elapsed >= round_s:
                    break
            c.rounds.append((elapsed / done, (_common.cpu_seconds() - cpu_start) / done))
        print(f"  round {r + 1}/{rounds} done; {_common.load_now()}", flush=True)


@dataclass
class UpdateRow:
    torso: str
    seeds: int
    updates_per_s: float  # seed-updates per wall second, best round
    median_updates_per_s: float
    updates_per_cpu_s: float  # seed-updates per CPU-second, best round
    cpu_percent: float  # CPU time / wall time in the best round
    compile_s: float  # compile and first call


def update_row(c: Contender) -> UpdateRow:
    wall, cpu = min(c.rounds)
    return UpdateRow(
        torso=c.name,
        seeds=c.seeds,
        updates_per_s=1 / wall,
        median_updates_per_s=1 / statistics.median(w for w, _ in c.rounds),
        updates_per_cpu_s=1 / min(cpu for _, cpu in c.rounds),
        cpu_percent=100 * cpu / wall,
        compile_s=c.compile_s,
    )


# -- training -----------------------------------------------------------------------------------


@dataclass
class TrainRow:
    env: str
    seeds: int
    steps_per_seed: int
    devices: int
    timed_steps: int  # env steps (all seeds) between the first and the last chunk's end
    timed_s: float
    steps_per_s: float
    steps_per_cpu_s: float
    first_chunk_s: float  # compilation + the warm-up chunk
    total_s: float


def run_training(env_id: str, seeds: int, steps: int) -> TrainRow:
    config = CONFIG.replace(total_timesteps=steps)
    env = jaxdqn.make(env_id, image_size=IMAGE_SIZE) if env_id == "ReachImage-v0" else env_id
    run = _common.timed_train(config, env, seeds)
    return TrainRow(env=env_id, seeds=seeds, steps_per_seed=steps, **run.row_fields())


# -- printing -----------------------------------------------------------------------------------


def markdown_table(headers: Sequence[str], rows: Iterable[Sequence[str]]) -> None:
    """A markdown table: the first column left-aligned, the others right-aligned."""
    print("| " + " | ".join(headers) + " |")
    print("|---|" + "---:|" * (len(headers) - 1))
    for row in rows:
        print("| " + " | ".join(row) + " |")


def print_update_table(rows: list[UpdateRow]) -> None:
    markdown_table(
        ("torso", "seeds", "seed-updates/s", "median", "per CPU-s", "CPU%", "compile+1st call s"),
        (
            (
                r.torso,
                f"{r.seeds}",
                f"{r.updates_per_s:,.1f}",
                f"{r.median_updates_per_s:,.1f}",
                f"{r.updates_per_cpu_s:,.1f}",
                f"{r.cpu_percent:.0f}",
                f"{r.compile_s:.1f}",
            )
            for r in rows
        ),
    )


def print_train_table(rows: list[TrainRow]) -> None:
    headers = ("env", "seeds", "steps/seed", "devices", "env-steps/s", "per CPU-s", "timed s")
    markdown_table(
        (*headers, "first chunk s", "total s"),
        (
            (
                r.env,
                f"{r.seeds}",
                f"{r.steps_per_seed:,}",
                f"{r.devices}",
                f"{r.steps_per_s:,.0f}",
                f"{r.steps_per_cpu_s:,.0f}",
                f"{r.timed_s:.1f}",
                f"{r.first_chunk_s:.1f}",
                f"{r.total_s:.1f}",
            )
            for r in rows
        ),
    )


def ratio_line(label: str, value: float, target: str | None, met: bool) -> dict[str, Any]:
    verdict = f" (target {target}: {'met' if met else 'MISSED'})" if target else ""
    print(f"- {label}: **{value:.2f}×**{verdict}")
    return {"label": label, "value": value, "target": target, "met": met if target else None}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 8], help="update section")
    parser.add_argument("--rounds", type=int, default=5, help="timed rounds per contender")
    parser.add_argument("--round-s", type=float, default=1.0, help="seconds per contender-round")
    parser.add_argument("--train-seeds", type=int, nargs="*", default=[8, 64])
    parser.add_argument(
        "--train-steps",
        type=int,
        nargs="+",
        default=[4_000, 1_500],
        help="ReachImage-v0's steps per seed, per --train-seeds entry (above learning_starts, "
        "1,000: the first chunk, not timed; Reach-v0 runs --reach-factor times as many)",
    )
    parser.add_argument(
        "--reach-factor",
        type=int,
        default=5,
        help="Reach-v0 runs this many times the steps (its rate is ~70x higher: seconds timed)",
    )
    parser.add_argument("--no-torch", action="store_true", help="skip PyTorch")
    _common.add_output_arguments(parser, quick="smoke run: 1 round, short runs")
    return parser


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.quick:
        args.rounds, args.round_s = 1, 0.5
        args.train_seeds, args.train_steps = [8], [2_000]
    if len(args.train_steps) == 1:
        args.train_steps *= len(args.train_seeds)
    if len(args.train_steps) != len(args.train_seeds):
        parser.error("--train-steps: one value, or one per --train-seeds entry")
    return args


def print_setup(args: argparse.Namespace, device: jax.Device) -> None:
    print(f"CPU model: {cpu_name()}")
    print(
        f"network: {OBS_SHAPE} uint8 -> conv {CONFIG.cnn_channels} 3x3/2 SAME -> dense "
        f"{CONFIG.net_arch} -> {NUM_ACTIONS} actions (reach_er_tn full scale); batch "
        f"{CONFIG.batch_size}, {CONFIG.optimizer} lr {CONFIG.learning_rate}, clip "
        f"{CONFIG.max_grad_norm}, {CONFIG.loss} loss; JAX on one device ({device}), "
        f"{UPDATES_PER_CALL} updates per call (nn.Conv: 2), a pool of {POOL} batches per seed; "
        f"{args.rounds} rounds of >= {args.round_s} s per contender, alternating"
    )
    print(flush=True)


def update_section(
    args: argparse.Namespace, device: jax.Device
) -> tuple[float, float, list[UpdateRow]]:
    """The torsos checked and timed: the largest |ΔQ| of the JAX torsos and of PyTorch (nan
    without it), and the rows."""
    delta = check_torsos()
    print(f"check: every JAX torso has jaxdqn's parameters; max |ΔQ| = {delta:.1e}")
    contenders = []
    for seeds in args.seeds:
        for torso in TORSOS:
            contenders.append(jax_contender(torso, seeds, device))
            print(f"  compiled {torso}, {seeds} seed(s)", flush=True)
    torch_delta = float("nan")
    if not args.no_torch:
        torch_c, torch_delta = torch_contender()
        contenders.append(torch_c)
        print(f"check: PyTorch's network with jaxdqn's weights: max |ΔQ| = {torch_delta:.1e}")
    time_rounds(contenders, args.rounds, args.round_s)
    return delta, torch_delta, [update_row(c) for c in contenders]


def training_section(args: argparse.Namespace) -> list[TrainRow]:
    train_rows = []
    for seeds, steps in zip(args.train_seeds, args.train_steps, strict=True):
        for env_id, env_steps in (
            ("ReachImage-v0", steps),
            ("Reach-v0", steps * args.reach_factor),
        ):
            print(f"training {env_id}, {seeds} seeds × {env_steps:,} steps ...", flush=True)
            train_rows.append(run_training(env_id, seeds, env_steps))
    return train_rows


def update_ratios(args: argparse.Namespace, update_rows: list[UpdateRow]) -> list[dict[str, Any]]:
    rate = {(r.torso, r.seeds): r for r in update_rows}
    ratios = []
    top = max(args.seeds)
    if (OLD, top) in rate and (NEW, top) in rate:
        value = rate[NEW, top].updates_per_s / rate[OLD, top].updates_per_s
        ratios.append(ratio_line(f"new/old update rate, {top} seeds", value, ">= 4", value >= 4))
    if not args.no_torch:
        torch_row = rate[TORCH, 1]
        for seeds in args.seeds:
            new = rate[NEW, seeds]
            label = f"new ({seeds} seed(s)) / PyTorch update rate"
            for value, per in (
                (new.updates_per_s / torch_row.updates_per_s, ""),
                (new.updates_per_cpu_s / torch_row.updates_per_cpu_s, ", per CPU-second"),
            ):
                ratios.append(ratio_line(label + per, value, ">= 1", value >= 1))
    return ratios


def training_ratios(args: argparse.Namespace, train_rows: list[TrainRow]) -> list[dict[str, Any]]:
    by_env = {(r.env, r.seeds): r for r in train_rows}
    ratios = []
    for seeds in args.train_seeds:
        reach, image = by_env["Reach-v0", seeds], by_env["ReachImage-v0", seeds]
        target = "<= 80" if seeds == 8 else None
        label = f"Reach-v0 / ReachImage-v0 env-steps/s, {seeds} seeds"
        for value, per in (
            (reach.steps_per_s / image.steps_per_s, ""),
            (reach.steps_per_cpu_s / image.steps_per_cpu_s, ", per CPU-second"),
        ):
            ratios.append(ratio_line(label + per, value, target, value <= 80))
    return ratios


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    info = _common.machine_info(extra_packages=("torch",))
    _common.print_header("Image Q-network: update rate of the torsos, and training", info)
    print_setup(args, jax.devices()[0])
    delta, torch_delta, update_rows = update_section(args, jax.devices()[0])
    train_rows = training_section(args)

    print("\n## Update rate (seed-updates/s: updates × seeds per second)\n")
    print_update_table(update_rows)
    if train_rows:
        print("\n## Training (jaxdqn.train, env-steps/s summed over seeds)\n")
        print_train_table(train_rows)
    print("\n## Ratios\n")
    ratios = update_ratios(args, update_rows) + training_ratios(args, train_rows)
    print(f"\npeak RSS {_common.peak_rss_mib():.0f} MiB; {_common.load_now()}")

    _common.write_json(
        args.json,
        {
            "benchmark": "image_throughput",
            "command": _common.command_line(),
            "machine": {**info, "cpu_model": cpu_name()},
            "torso_check_max_abs_dq": delta,
            "torch_check_max_abs_dq": torch_delta,
            "updates": [asdict(r) for r in update_rows],
            "training": [asdict(r) for r in train_rows],
            "ratios": ratios,
        },
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
