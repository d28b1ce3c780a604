"""Small runs on every training path, saved so that two versions of jaxdqn can be compared
bit for bit: the pure-JAX driver (Tank with double DQN and 3-step returns, CartPole with a
dueling head, the maze with random goals and in-loop evaluation, ReachImage's conv network,
MinAtar Breakout under ``presets.MINATAR`` and ``presets.REVISITING_RAINBOW``: C51, prioritized
replay, noisy nets, dueling, double, 3-step), the host driver (Gymnasium's CartPole) and a
sweep (learning rate × γ vmapped). Every seed's parameters, returns and losses go into one
``.npz``.

    python benchmarks/bit_identity.py new.npz
    git worktree add /tmp/old <commit> && PYTHONPATH=/tmp/old/src python benchmarks/bit_identity.py old.npz
    python benchmarks/bit_identity.py --compare old.npz new.npz

Compare only files written on the same machine: XLA's last bits differ between CPUs.
"""

from __future__ import annotations

import argparse

import jax
import numpy as np


def train_all() -> dict[str, np.ndarray]:
    import jaxdqn
    from jaxdqn import presets

    out: dict[str, np.ndarray] = {}

    def keep(name, result):
        for i, leaf in enumerate(jax.tree.leaves(result.params)):
            out[f"{name}/p{i}"] = np.asarray(leaf)
        out[f"{name}/returns"] = np.asarray(result.episode_returns)
        out[f"{name}/loss"] = np.asarray(result.loss)

    small = jaxdqn.DQNConfig(
        total_timesteps=3000,
        learning_starts=500,
        buffer_size=2000,
        net_arch=(32,),
        target_update_interval=500,
        double_dqn=True,
        n_steps=3,
    )
    run = dict(progress=False)
    keep("tank", jaxdqn.train(small, "Tank-v0", seeds=3, **run))
    keep("cartpole", jaxdqn.train(small.replace(dueling=True), "CartPole-v1", seeds=2, **run))
    maze = jaxdqn.make("Maze-v0", random_goal=True)
    keep("maze", jaxdqn.train(small.replace(eval_freq=1000), maze, seeds=2, **run))
    image = small.replace(total_timesteps=600, learning_starts=200, cnn_channels=(8,))
    reach = jaxdqn.make("ReachImage-v0", image_size=16)
    keep("reach_image", jaxdqn.train(image, reach, seeds=2, **run))
    minatar = presets.MINATAR.replace(total_timesteps=2000, learning_starts=500, buffer_size=2000)
    breakout = jaxdqn.make(
        "gymnax:Breakout-MinAtar", sticky_action_prob=0.1, use_minimal_action_set=False
    )
    keep("minatar", jaxdqn.train(minatar, breakout, seeds=2, **run))
    rainbow = presets.REVISITING_RAINBOW.replace(
        total_timesteps=1500, learning_starts=500, buffer_size=1500
    )
    keep("rainbow", jaxdqn.train(rainbow, breakout, seeds=2, **run))
    host = small.replace(total_timesteps=1500)
    keep("host", jaxdqn.train(host, "gymnasium:CartPole-v1", seeds=2, **run))
    grid = {"learning_rate": [1e-4, 1e-3], "gamma": [0.9, 0.99]}
    for k, (_, result) in enumerate(jaxdqn.sweep(host, "Tank-v0", seeds=2, grid=grid, **run)):
        keep(f"sweep{k}", result)
    return out


def compare(old_path: str, new_path: str) -> int:
    old, new = np.load(old_path), np.load(new_path)
    if sorted(old.files) != sorted(new.files):
        print("different arrays:", sorted(set(old.files) ^ set(new.files)))
        return 1
    differing = [k for k in old.files if not np.array_equal(old[k], new[k], equal_nan=True)]
    print(
        f"{len(old.files)} arrays, {len(differing)} differ{': ' if differing else ''}"
        + ", ".join(differing)
    )
    return 1 if differing else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("paths", nargs="+", help="OUT.npz, or OLD.npz NEW.npz with --compare")
    parser.add_argument("--compare", action="store_true")
    args = parser.parse_args()
    if args.compare:
        return compare(*args.paths)
    np.savez(args.paths[0], **train_all())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
