"""Which seed group is fastest for which network on the CPU, and what the trainer chooses.

For each case (a config and an environment, 16 seeds on one CPU device per core) it trains
once per group size G and times the environment steps per second after the first chunk
(``_common.timed_train``), beside one seed's learner state (parameters, target parameters,
optimizer state: ``run.memory.seed_state_bytes``) and the group ``run.memory.choose_group_size``
gives it when the config leaves ``seed_group_size`` unset. The cases are the networks jaxdqn
ships presets and experiments for: MinAtar's CNN under ``presets.MINATAR`` and the two Rainbow
presets, the reach experiment's image CNN, and the two MLP defaults (Tank-v0 under SB3's
defaults with ``train_freq=1``, CartPole-v1 under ``presets.CLEANRL``).

    python benchmarks/group_size.py --json group_size.json
    python benchmarks/group_size.py --cases minatar tank --group-sizes 2 4 8
"""

from __future__ import annotations

import argparse

import jaxdqn
from _common import (
    add_output_arguments,
    load_now,
    machine_info,
    print_header,
    timed_train,
    write_json,
)
from jaxdqn import presets
from jaxdqn.dqn.agent import make_plan
from jaxdqn.envs.resolve import resolve
from jaxdqn.experiments import reach_er_tn
from jaxdqn.run import memory

SEEDS = 16
GROUP_SIZES = (1, 2, 4, 8)


def _minatar(config: jaxdqn.DQNConfig, steps: int):
    env = jaxdqn.make(
        "gymnax:Breakout-MinAtar", sticky_action_prob=0.1, use_minimal_action_set=False
    )
    starts = min(config.learning_starts, 1_000)
    return config.replace(total_timesteps=steps, learning_starts=starts, buffer_size=steps), env


def cases(steps: int) -> dict:
    """name -> (config at ``steps`` steps per seed, environment)."""
    tank = jaxdqn.DQNConfig(
        total_timesteps=steps * 4, train_freq=1, learning_starts=1_000, buffer_size=steps * 4
    )
    reach, image_size = reach_er_tn.SCALES["full"]  # the reach experiment's full config
    reach = reach.replace(total_timesteps=steps * 2, buffer_size=steps * 2)
    cartpole = presets.CLEANRL.replace(
        total_timesteps=steps * 8, learning_starts=1_000, buffer_size=steps * 8
    )
    return {
        "minatar": _minatar(presets.MINATAR, steps),
        "revisiting_rainbow": _minatar(presets.REVISITING_RAINBOW, steps // 2),
        "dopamine_minatar_rainbow": _minatar(presets.DOPAMINE_MINATAR_RAINBOW, steps // 2),
        "reach_image": (reach, jaxdqn.make("ReachImage-v0", image_size=image_size)),
        "tank": (tank, "Tank-v0"),
        "cartpole": (cartpole, "CartPole-v1"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", nargs="*", default=None, help="default: all")
    parser.add_argument("--group-sizes", type=int, nargs="*", default=list(GROUP_SIZES))
    parser.add_argument("--steps", type=int, default=4_000, help="MinAtar steps per seed")
    add_output_arguments(parser, quick="two cases, 2 group sizes, 1,200 steps")
    args = parser.parse_args()
    if args.quick:
        args.cases, args.group_sizes, args.steps = ["minatar", "tank"], [2, 8], 1_200
    every = cases(args.steps)
    names = args.cases or list(every)
    unknown = [n for n in names if n not in every]
    if unknown:
        raise SystemExit(f"--cases: unknown {unknown}; known: {list(every)}")
    info = machine_info(("gymnax",))
    print_header("Seed group sizes on the CPU", info)
    import jax

    devices = jax.devices()
    rows = []
    print(
        f"{'case':<25} {'learner MiB':>11} {'chosen':>6} "
        + " ".join(f"{'G=' + str(g):>10}" for g in args.group_sizes)
        + "  (env-steps/s over 16 seeds)"
    )
    for name in names:
        config, env_arg = every[name]
        env = resolve(env_arg)
        plan = make_plan(config, env.environment, env.env_params)
        learner = memory.seed_state_bytes(plan, env.env_params).learner
        chosen = memory.choose_group_size(
            devices[0].platform, SEEDS, len(devices), 0, 0, None, learner
        )
        rates = {}
        for group in args.group_sizes:
            timed = timed_train(config.replace(seed_group_size=group), env_arg, SEEDS)
            rates[group] = timed.steps_per_s
            rows.append(
                {
                    "case": name,
                    "group_size": group,
                    "learner_mib": learner / 2**20,
                    "chosen": chosen,
                    **timed.row_fields(),
                }
            )
        best = max(rates, key=rates.get)
        print(
            f"{name:<25} {learner / 2**20:>11.2f} {chosen:>6} "
            + " ".join(f"{rates[g]:>10,.0f}" for g in args.group_sizes)
            + f"  best G={best}",
            flush=True,
        )
    print(load_now())
    write_json(args.json, {"machine": info, "seeds": SEEDS, "rows": rows})


if __name__ == "__main__":
    main()
