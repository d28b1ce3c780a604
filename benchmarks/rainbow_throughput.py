"""Rainbow's speed in one run: jaxdqn's ``presets.REVISITING_RAINBOW`` on MinAtar Breakout
at 16 seeds, the cost of each component over plain DQN at the same settings, the sum tree
against flashbax's at flashbax's own benchmark sizes, and Dopamine's own JAX full Rainbow as
the peer.

1. **Rainbow, 16 seeds**, grouped as the trainer chooses (``seed_group_size`` unset).
   ``_common.timed_train``: frames/s summed over the seeds after the first chunk (no
   compilation, no ``learning_starts`` warm-up), and over the whole call (compilation
   included; JAX's persistent compilation cache is off here).
2. **Each component over DQN**, the same settings otherwise (``component_configs``): DQN is
   ``REVISITING_RAINBOW`` with every component off (uniform replay, 1-step, one atom, no
   noise, no dueling, no double, the squared loss, ε 0.01); then each of PER, C51, noisy and
   n-step on alone, and the full Rainbow. The step cost is 1 / frames/s; the target for PER
   is at most 1.3× uniform replay's.
3. **The sum tree** (``jaxdqn.dqn.sum_tree``) against flashbax 0.1.3's
   (``flashbax.buffers.sum_tree``, what its prioritised buffer samples with), at flashbax's
   benchmark sizes: 500,000 leaves, 256 per call, jitted, one tree; a stratified draw of 256
   and a write of 256 priorities (flashbax: ``set_batch_bincount``, which its buffer uses).
   Skipped where flashbax is not installed.
4. **Dopamine's JAX full Rainbow** (``dopamine-rl`` 4.1.2 from the registry, in its own venv
   ``benchmarks/.dopamine-venv`` made on first use from ``requirements-dopamine.txt``;
   MinAtar through the ``minatar`` package), one agent on one process, unpatched but for the
   step count it is run for (``DOPAMINE_SCRIPT``): its agent's Rainbow settings for MinAtar
   (Revisiting Rainbow's values), frames/s after its first ``learning_starts + 1,000``
   steps. Target: jaxdqn's 16 seeds ≥ 10× its frames/s. Where the venv cannot be made, the
   pip error is printed and recorded, and the peer's row says so.

   dopamine-rl 4.1.2 installs from today's registry (about 5 minutes) but does not import as
   resolved: ``dopamine.jax.networks`` imports ``discrete_domains/atari_lib.py``, which imports
   ``baselines.common.atari_wrappers`` (OpenAI baselines, not declared: ``UNDECLARED``, installed
   without its dependencies), and tensorflow-probability 0.25.0's JAX backend reads
   ``jax.interpreters.xla.pytype_aval_mappings``, gone from today's jax 0.10.2
   (``AttributeError``), so ``requirements-dopamine.txt`` pins jax, jaxlib, flax and optax to
   releases of Dopamine's time. Importing then prints a NumPy C-API error from a module built
   for NumPy 2 (the pin is 1.26.4) and goes on; the agent runs.

    python benchmarks/rainbow_throughput.py                 # the full run
    python benchmarks/rainbow_throughput.py --quick         # a smoke run
    python benchmarks/rainbow_throughput.py --no-dopamine   # jaxdqn and flashbax only
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

import _common
from jaxdqn import presets
from jaxdqn.config import DQNConfig
from jaxdqn.dqn import sum_tree
from jaxdqn.dqn.agent import make_plan
from jaxdqn.dqn.update import make_optimizer
from jaxdqn.experiments import minatar

HERE = Path(__file__).resolve().parent
VENV = HERE / ".dopamine-venv"
REQUIREMENTS = HERE / "requirements-dopamine.txt"
#: Imported by dopamine-rl 4.1.2 but not declared; installed without their dependencies.
UNDECLARED = ("baselines==0.1.5",)
SEEDS = 16
PER_TARGET = 1.3
PEER_TARGET = 10.0
TREE_LEAVES, TREE_BATCH = 500_000, 256  # flashbax's benchmark sizes

# Run in Dopamine's venv: its JAX full Rainbow agent on MinAtar Breakout for ``steps`` steps,
# printing one JSON line: the seconds at each 1,000 steps and the versions. The settings are
# Revisiting Rainbow's MinAtar gin's, bound through gin as its runs bind them. Dopamine ships
# no MinAtar network with noisy and dueling heads (``MinatarRainbowNetwork`` takes neither),
# so ``Network`` is ``networks.FullRainbowNetwork`` with its torso swapped for the MinAtar one
# (one 16-filter 3×3 conv, no hidden layer), its heads Dopamine's own ``feature_layer``.
DOPAMINE_SCRIPT = r"""
import json, sys, time
from importlib import metadata
import flax.linen as nn
import gin
import jax
import jax.numpy as jnp
import minatar
import numpy as np
from dopamine.discrete_domains import atari_lib
from dopamine.jax import networks
from dopamine.jax.agents.full_rainbow import full_rainbow_agent

class Network(nn.Module):
    num_actions: int
    num_atoms: int
    noisy: bool = True
    dueling: bool = True
    distributional: bool = True

    @nn.compact
    def __call__(self, x, support, eval_mode=False, key=None):
        if key is None:  # as FullRainbowNetwork: init and eval calls pass no key
            key = jax.random.PRNGKey(int(time.time() * 1e6))
        x = nn.Conv(16, (3, 3), (1, 1), kernel_init=nn.initializers.xavier_uniform())(
            x.astype(jnp.float32))
        x = nn.relu(x).reshape(-1)
        net = networks.feature_layer(key, self.noisy, eval_mode=eval_mode)
        adv = net(x, features=self.num_actions * self.num_atoms)
        value = net(x, features=self.num_atoms)
        adv = adv.reshape((self.num_actions, self.num_atoms))
        logits = value.reshape((1, self.num_atoms)) + adv - adv.mean(axis=0, keepdims=True)
        probabilities = nn.softmax(logits)
        q_values = jnp.sum(support * probabilities, axis=1)
        return atari_lib.RainbowNetworkType(q_values, logits, probabilities)

steps, learning_starts = int(sys.argv[1]), int(sys.argv[2])
env = minatar.Environment("breakout", sticky_action_prob=0.1)  # all six actions
for name, value in [
    ("JaxDQNAgent.observation_shape", tuple(env.state_shape())),
    ("JaxDQNAgent.observation_dtype", np.float32),
    ("JaxDQNAgent.stack_size", 1),
    ("JaxDQNAgent.gamma", 0.99),
    ("JaxDQNAgent.update_horizon", 3),
    ("JaxDQNAgent.min_replay_history", learning_starts),
    ("JaxDQNAgent.update_period", 4),
    ("JaxDQNAgent.target_update_period", 1000),
    ("create_optimizer.learning_rate", 1e-4),
    ("create_optimizer.eps", 3.125e-4),
    ("ReplayBuffer.max_capacity", 100_000),
    ("ReplayBuffer.batch_size", 32),
    ("PrioritizedSamplingDistribution.max_capacity", 100_000),
]:
    gin.bind_parameter(name, value)
agent = full_rainbow_agent.JaxFullRainbowAgent(
    num_actions=env.num_actions(), network=Network, num_atoms=51, vmax=100.0, seed=0
)
marks = []
env.reset()
action = agent.begin_episode(env.state().astype(np.float32))
start = time.perf_counter()
for t in range(1, steps + 1):
    reward, terminal = env.act(int(action))
    if terminal:
        agent.end_episode(reward, True)
        env.reset()
        action = agent.begin_episode(env.state().astype(np.float32))
    else:
        action = agent.step(reward, env.state().astype(np.float32))
    if t % 1000 == 0:
        marks.append((t, time.perf_counter() - start))
names = ["dopamine-rl", "jax", "jaxlib", "flax", "optax", "tensorflow", "minatar", "numpy"]
print(json.dumps({"marks": marks, "versions": {n: metadata.version(n) for n in names}}))
"""


def component_configs(frames: int, learning_starts: int) -> dict[str, DQNConfig]:
    """DQN (every component of ``REVISITING_RAINBOW`` off), each component on alone, and
    the full Rainbow, at ``frames`` with the rest of the preset's settings."""
    rainbow = presets.REVISITING_RAINBOW.replace(
        total_timesteps=frames, learning_starts=learning_starts
    )  # the seed group left to the trainer, as a user who changes nothing gets it
    dqn = rainbow.replace(
        prioritized_replay=False, n_steps=1, num_atoms=1, noisy=False, dueling=False,
        double_dqn=False, loss="mse",
    )  # fmt: skip
    return {
        "dqn": dqn,
        "+per": dqn.replace(prioritized_replay=True, priority_exponent=1.0),
        "+c51": dqn.replace(num_atoms=51),
        "+noisy": dqn.replace(noisy=True),
        "+n_step": dqn.replace(n_steps=3),
        "full": rainbow,
    }


# -- jaxdqn ---------------------------------------------------------------------------------


def time_components(frames: int, learning_starts: int) -> dict[str, dict[str, Any]]:
    env = minatar.make_env("breakout")
    rows = {}
    for name, config in component_configs(frames, learning_starts).items():
        run = _common.timed_train(config, env, SEEDS)
        total_frames = SEEDS * config.total_timesteps
        rows[name] = {
            **run.row_fields(),
            "group_size": run.result.config.seed_group_size,
            "frames_per_s_with_compilation": total_frames / run.total_s,
        }
        print(
            f"  {name:8s} G={rows[name]['group_size']:<2} "
            f"{run.steps_per_s:>10,.0f} frames/s after the first chunk   "
            f"{rows[name]['frames_per_s_with_compilation']:>9,.0f} with compilation "
            f"(whole call {run.total_s:.1f} s)",
            flush=True,
        )
    base = 1 / rows["dqn"]["steps_per_s"]
    for row in rows.values():
        row["step_cost_over_dqn"] = (1 / row["steps_per_s"]) / base
    return rows


def network_costs() -> dict[str, dict[str, float]]:
    """Each component's network on a batch of its ``batch_size``: parameters, and XLA's FLOP count
    (``cost_analysis`` of the compiled program, nothing run) of the forward pass and of the
    gradient, the two an update spends most on (the target's forward, the online gradient)."""
    env, env_params = minatar.make_env("breakout")
    rows = {}
    for name, config in component_configs(8_000, 1_000).items():
        network = make_plan(config, env, env_params).network
        obs = jnp.zeros((config.batch_size, *env.observation_space(env_params).shape))
        params = network.init(jax.random.key(0), obs[:1])
        grad = jax.grad(lambda p, o, net=network: net.apply(p, o).sum())
        rows[name] = {
            "params": int(sum(x.size for x in jax.tree.leaves(params))),
            "forward_mflop": _common.xla_flops(network.apply, params, obs) / 1e6,
            "grad_mflop": _common.xla_flops(grad, params, obs) / 1e6,
        }
    base = rows["dqn"]["forward_mflop"] + rows["dqn"]["grad_mflop"]
    for row in rows.values():
        row["update_flops_over_dqn"] = (row["forward_mflop"] + row["grad_mflop"]) / base
    return rows


def optimizer_costs(repeats: int) -> dict[str, dict[str, float]]:
    """The optimizer's update alone (gradient clipping, Adam, applying it) for one seed's DQN
    and full Rainbow networks: XLA's count of the bytes it reads and writes, against the
    least an update can move (the gradient read twice, for its norm and its use; the
    parameters and both moments read and written: 9 arrays of the parameters' size), and
    its time (the best of ``repeats`` jitted calls, the state donated). An element costs a
    few FLOPs here, so the update's time follows its bytes, not the network's FLOPs."""
    env, env_params = minatar.make_env("breakout")
    configs = component_configs(8_000, 1_000)
    rows = {}
    for name in ("dqn", "full"):
        config = configs[name]
        plan = make_plan(config, env, env_params)
        obs = jnp.zeros((1, *plan.obs_shape), plan.obs_dtype)
        params = plan.network.init(jax.random.key(0), obs)
        optimizer = make_optimizer(config)

        def update(grads, state, params, optimizer=optimizer):
            updates, state = optimizer.update(grads, state, params)
            return optax.apply_updates(params, updates), state

        state = optimizer.init(params)
        analysis = jax.jit(update).lower(params, state, params).compile().cost_analysis()
        analysis = analysis[0] if isinstance(analysis, list) else analysis
        step = jax.jit(update, donate_argnums=(1, 2))
        grads, times = jax.tree.map(lambda x: jnp.full_like(x, 1e-3), params), []
        params, state = step(grads, state, params)
        for _ in range(repeats):
            start = time.perf_counter()
            params, state = jax.block_until_ready(step(grads, state, params))
            times.append(time.perf_counter() - start)
        size = 4 * sum(x.size for x in jax.tree.leaves(params))
        rows[name] = {
            "params_mb": size / 1e6,
            "bytes_accessed_mb": float(analysis["bytes accessed"]) / 1e6,
            "least_bytes_mb": 9 * size / 1e6,
            "update_ms": 1e3 * min(times),
        }
    return rows


# -- the sum tree against flashbax's ---------------------------------------------------------


def _best_of(fn, *args, repeats: int) -> float:
    """The fastest of ``repeats`` calls, in ms (compiled before)."""
    jax.block_until_ready(fn(*args))
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - start)
    return 1e3 * min(times)


def time_sum_trees(repeats: int) -> dict[str, Any]:
    rng = np.random.default_rng(0)
    priorities = jnp.asarray(rng.uniform(0.1, 2.0, TREE_LEAVES).astype(np.float32))
    indices = jnp.asarray(rng.integers(0, TREE_LEAVES, TREE_BATCH))
    values = jnp.asarray(rng.uniform(0.1, 2.0, TREE_BATCH).astype(np.float32))
    key = jax.random.key(0)
    ours = sum_tree.set_priorities(sum_tree.init(TREE_LEAVES), jnp.arange(TREE_LEAVES), priorities)
    row: dict[str, Any] = {
        "leaves": TREE_LEAVES,
        "batch": TREE_BATCH,
        "jaxdqn_draw_ms": _best_of(
            jax.jit(lambda t, k: sum_tree.stratified_sample(t, k, TREE_BATCH)), ours, key,
            repeats=repeats,
        ),
        "jaxdqn_write_ms": _best_of(jax.jit(sum_tree.set_priorities), ours, indices, values,
                                    repeats=repeats),
    }  # fmt: skip
    try:
        import flashbax.buffers.sum_tree as fbx
    except ImportError:
        row["flashbax"] = "not installed"
        return row
    theirs = fbx.set_batch_bincount(fbx.init(TREE_LEAVES), jnp.arange(TREE_LEAVES), priorities)
    row["flashbax_draw_ms"] = _best_of(
        jax.jit(lambda s, k: fbx.stratified_sample(s, TREE_BATCH, k)), theirs, key,
        repeats=repeats,
    )  # fmt: skip
    row["flashbax_write_ms"] = _best_of(
        jax.jit(fbx.set_batch_bincount), theirs, indices, values, repeats=repeats
    )
    return row


# -- Dopamine, in its own venv ---------------------------------------------------------------


def requirements_digest() -> str:
    return hashlib.sha256(REQUIREMENTS.read_bytes()).hexdigest()


def ensure_venv(timeout_s: int) -> Path:
    """The venv's python, made (or brought up to ``requirements-dopamine.txt``) when the
    requirements it was last installed from differ or its install never finished; a failed
    install raises ``RuntimeError`` with pip's last lines."""
    python = VENV / "bin" / "python"
    marker = VENV / "installed-requirements.sha256"
    if python.exists() and marker.exists() and marker.read_text() == requirements_digest():
        return python
    print(f"installing {VENV} from {REQUIREMENTS.name} ...", flush=True)
    if not python.exists():
        subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
    done = subprocess.run(
        [str(python), "-m", "pip", "install", "-q", "-r", str(REQUIREMENTS)],
        capture_output=True, text=True, timeout=timeout_s,
    )  # fmt: skip
    if done.returncode == 0:  # what dopamine-rl imports but does not declare (the file says)
        done = subprocess.run(
            [str(python), "-m", "pip", "install", "-q", "--no-deps", *UNDECLARED],
            capture_output=True, text=True, timeout=timeout_s,
        )  # fmt: skip
    if done.returncode != 0:
        tail = "\n".join((done.stdout + done.stderr).strip().splitlines()[-15:])
        raise RuntimeError(f"pip install -r {REQUIREMENTS.name} failed:\n{tail}")
    marker.write_text(requirements_digest())
    return python


def time_dopamine(steps: int, learning_starts: int, timeout_s: int) -> dict[str, Any]:
    try:
        python = ensure_venv(timeout_s)
    except (RuntimeError, subprocess.TimeoutExpired) as error:
        return {"error": str(error)}
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "PYTHONPATH")}
    start = time.perf_counter()
    done = subprocess.run(
        [str(python), "-c", DOPAMINE_SCRIPT, str(steps), str(learning_starts)],
        capture_output=True, text=True, env=env, timeout=timeout_s,
    )  # fmt: skip
    wall = time.perf_counter() - start
    if done.returncode != 0:
        return {"error": "\n".join(done.stderr.strip().splitlines()[-15:])}
    out = json.loads(done.stdout.strip().splitlines()[-1])
    marks = [m for m in out["marks"] if m[0] >= learning_starts + 1_000]
    (t0, s0), (t1, s1) = marks[0], marks[-1]
    rate = (t1 - t0) / (s1 - s0) if s1 > s0 else float("nan")
    return {"frames_per_s": rate, "timed_steps": t1 - t0, "wall_s": wall, **out}


# -- the report -----------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=100_000, help="per seed, jaxdqn's runs")
    parser.add_argument("--dopamine-steps", type=int, default=20_000)
    parser.add_argument("--no-dopamine", action="store_true", help="skip the peer")
    parser.add_argument(
        "--dopamine-timeout", type=int, default=1_200, help="seconds, install and run"
    )
    parser.add_argument("--repeats", type=int, default=50, help="timed calls of each tree op")
    _common.add_output_arguments(parser, quick="smoke run: 8,000 frames, 4,000 Dopamine steps")
    args = parser.parse_args(argv)
    learning_starts = presets.REVISITING_RAINBOW.learning_starts
    if args.quick:
        args.frames, args.dopamine_steps, args.repeats = 8_000, 4_000, 10

    # Compilation included: no program comes from an earlier run's cache on disk.
    jax.config.update("jax_enable_compilation_cache", False)
    info = _common.machine_info(extra_packages=("flashbax",))
    _common.print_header("Rainbow on MinAtar Breakout: jaxdqn, its components, Dopamine", info)
    print(
        f"jaxdqn: {SEEDS} seeds × {args.frames:,} frames each, each in the seed groups the trainer chooses",
        flush=True,
    )
    components = time_components(args.frames, learning_starts)
    for name, row in components.items():
        print(f"  {name:8s} step cost {row['step_cost_over_dqn']:.2f}× DQN's")
    per = components["+per"]["step_cost_over_dqn"]
    print(f"PER against uniform replay: {per:.2f}× (target ≤ {PER_TARGET}×)")
    print("each network on a batch of 32 (XLA's FLOP count; nothing is run):")
    networks = network_costs()
    for name, row in networks.items():
        print(
            f"  {name:8s} {row['params']:>9,d} params  forward {row['forward_mflop']:7.2f} "
            f"MFLOP  gradient {row['grad_mflop']:7.2f} MFLOP  forward + gradient "
            f"{row['update_flops_over_dqn']:.2f}× DQN's"
        )
    print("the optimizer's update alone, one seed (XLA's bytes; best of the repeats):")
    optimizers = optimizer_costs(args.repeats)
    for name, row in optimizers.items():
        print(
            f"  {name:8s} parameters {row['params_mb']:6.2f} MB  accessed "
            f"{row['bytes_accessed_mb']:7.2f} MB (least {row['least_bytes_mb']:.2f})  "
            f"{row['update_ms']:.3f} ms"
        )
    print(f"sum tree, {TREE_LEAVES:,} leaves, {TREE_BATCH} per call (best of {args.repeats}):")
    trees = time_sum_trees(args.repeats)
    for key, value in trees.items():
        if key.endswith("_ms"):
            print(f"  {key:20s} {value:8.3f} ms")
    peer: dict[str, Any] = {"skipped": True}
    if not args.no_dopamine:
        print(
            f"Dopamine's JAX full Rainbow, one agent, {args.dopamine_steps:,} steps ...", flush=True
        )
        peer = time_dopamine(args.dopamine_steps, learning_starts, args.dopamine_timeout)
        if "error" in peer:
            print(f"  could not be run:\n{peer['error']}")
        else:
            ratio = components["full"]["steps_per_s"] / peer["frames_per_s"]
            peer["jaxdqn_over_dopamine"] = ratio
            print(
                f"  {peer['frames_per_s']:,.0f} frames/s ({peer['versions']}); jaxdqn's "
                f"{SEEDS} seeds: {ratio:.1f}× (target ≥ {PEER_TARGET:g}×)"
            )
    _common.write_json(
        args.json,
        {"machine": info, "args": vars(args), "components": components, "networks": networks,
         "optimizers": optimizers, "sum_tree": trees, "dopamine": peer},
    )  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
