"""The ``jaxdqn`` command line: ``jaxdqn train``, ``jaxdqn experiment`` and ``jaxdqn show``.

``jaxdqn train --env Tank-v0 --seeds 64 --total-timesteps 400000 --out runs/tank`` trains
every seed in one jitted computation and writes the run directory (see ``results.py``) plus
``episodes.csv`` (one row per finished episode of every seed) and ``summary.md``. Every
``DQNConfig`` field is an option under its own name (``--learning_rate`` or
``--learning-rate``).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import typing
from pathlib import Path

from jaxdqn.config import DQNConfig


def _field_parser(field: dataclasses.Field, default: object):
    kind = str(field.type)

    def parse(text: str):
        if kind == "bool":
            lowered = text.lower()
            if lowered in ("1", "true", "yes", "on"):
                return True
            if lowered in ("0", "false", "no", "off"):
                return False
            raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")
        if kind == "int":
            return int(text)
        if kind == "float":
            return float(text)
        if kind.startswith("tuple"):
            try:
                return tuple(int(x) for x in text.split(",") if x.strip())
            except ValueError:
                raise argparse.ArgumentTypeError(
                    f"expected comma-separated ints, got {text!r}"
                ) from None
        return text

    return parse


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jaxdqn",
        description="Train DQN over many seeds at once (jitted, vmapped, sharded over devices).",
    )
    commands = parser.add_subparsers(dest="command", required=True)

    train = commands.add_parser(
        "train",
        help="train a DQN per seed and save the run",
        description="Train one DQN per seed, all seeds in one jitted computation, and write "
        "the run directory: run.json, versions.json, metrics.npz, params.msgpack, "
        "episodes.csv, summary.md.",
    )
    train.add_argument(
        "--env", default="Tank-v0", help="environment id (default Tank-v0); see jaxdqn.ENV_IDS"
    )
    train.add_argument("--seeds", type=int, default=16, help="number of seeds 0..N-1 (default 16)")
    train.add_argument("--out", required=True, help="output directory of the run")
    train.add_argument("--overwrite", action="store_true", help="replace a finished run in --out")
    train.add_argument(
        "--resume", action="store_true", help="continue an interrupted run from --out/checkpoint"
    )
    train.add_argument(
        "--devices",
        type=int,
        default=None,
        help="number of devices to shard the seeds over (default: all; on a CPU one per core)",
    )
    train.add_argument(
        "--coordinator",
        default=None,
        metavar="HOST:PORT",
        help="multi-host: the coordinator address of jax.distributed (process 0's host); "
        "with --num-processes and --process-id every process runs the same command",
    )
    train.add_argument(
        "--num-processes", type=int, default=None, help="multi-host: number of processes"
    )
    train.add_argument(
        "--process-id", type=int, default=None, help="multi-host: this process's index"
    )
    train.add_argument(
        "--chunk-steps",
        type=int,
        default=None,
        help="environment steps per jitted chunk between progress updates and checkpoints",
    )
    train.add_argument(
        "--eval-episodes-final", type=int, default=10, help="greedy episodes per seed at the end"
    )
    train.add_argument("--quiet", action="store_true", help="no progress line")
    config_group = train.add_argument_group(
        "DQNConfig fields (Stable-Baselines3 names and defaults)"
    )
    defaults = DQNConfig()
    for field in dataclasses.fields(DQNConfig):
        default = getattr(defaults, field.name)
        names = [f"--{field.name}"]
        if "_" in field.name:
            names.append(f"--{field.name.replace('_', '-')}")
        choices = typing.get_args(typing.get_type_hints(DQNConfig)[field.name])
        extra = (
            f"; one of {', '.join(choices)}"
            if choices and all(isinstance(c, str) for c in choices)
            else ""
        )
        config_group.add_argument(
            *names,
            dest=f"config_{field.name}",
            type=_field_parser(field, default),
            default=None,
            metavar=field.name.upper(),
            help=f"default {default!r}{extra}",
        )

    train.add_argument(
        "--tensorboard",
        default=None,
        metavar="DIR",
        help="also write the per-step metrics (mean over seeds and its 95%% interval) as "
        "TensorBoard scalars into DIR",
    )

    experiment = commands.add_parser(
        "experiment",
        help="run one of the seed experiments over many seeds",
        description="Run a seed experiment of SEED_SYSTEMS.md over many seeds and write its "
        "figures (PNG), animations (GIF), per-seed tables (CSV), resolved config and versions "
        "(JSON) and summary.md into --out. Experiments: maze-random-goal, reach-er-tn, tank, "
        "acrobot, seed-consistency.",
    )
    experiment.add_argument("name", help="the experiment")
    experiment.add_argument(
        "--seeds", type=int, default=None, help="seeds (default: the experiment's own)"
    )
    experiment.add_argument(
        "--scale",
        default="quick",
        choices=("tiny", "quick", "full"),
        help="quick: a few minutes on a 2-core CPU, still shows the finding; full: the "
        "originals' budgets; tiny: seconds, for tests",
    )
    experiment.add_argument("--out", required=True, help="output directory")
    experiment.add_argument(
        "--overwrite", action="store_true", help="replace a finished experiment"
    )
    experiment.add_argument(
        "--resume", action="store_true", help="continue an interrupted experiment"
    )
    experiment.add_argument(
        "--tensorboard", default=None, metavar="DIR", help="TensorBoard log directory"
    )
    experiment.add_argument("--quiet", action="store_true", help="no progress lines")

    show = commands.add_parser("show", help="print a finished run's summary table")
    show.add_argument("directory", help="a run directory written by `jaxdqn train`")
    return parser


def _tables(result, final_returns) -> tuple[dict[str, bytes], str]:
    """The CLI's files beside a saved run: ``episodes.csv``, ``summary.md`` and
    ``final_returns.npz`` (name -> bytes), and the summary's text."""
    import io

    import numpy as np
    import pandas as pd

    from jaxdqn.stats import summarize

    rows = []
    for i, seed in enumerate(result.seeds):
        count = int(result.episode_counts[i])
        rows.append(
            pd.DataFrame(
                {
                    "seed": int(seed),
                    "episode": np.arange(count),
                    "return": result.episode_returns[i, :count],
                    "length": result.episode_lengths[i, :count],
                    "end_step": result.episode_end_steps[i, :count],
                }
            )
        )
    episodes = pd.concat(rows, ignore_index=True)
    per_seed = final_returns.mean(axis=1)
    stats = summarize(per_seed)
    lines = [
        f"# {result.env_id}: {result.num_seeds} seeds, {result.config.total_timesteps:,} steps each",
        "",
        f"Wall time {result.wall_time:.1f} s. Greedy return of the final network, "
        f"{final_returns.shape[1]} episodes per seed:",
        "",
        "| statistic | value | 95% CI |",
        "| --- | --- | --- |",
    ]
    for name in ("mean", "median", "iqm"):
        low, high = stats[f"{name}_ci"]
        lines.append(f"| {name} | {stats[name]:.2f} | [{low:.2f}, {high:.2f}] |")
    lines += [
        f"| interquartile range | {stats['q25']:.2f} – {stats['q75']:.2f} | |",
        f"| diverged seeds | {int(result.diverged.sum())} | |",
        "",
        "| seed | final greedy return | episodes | diverged |",
        "| --- | --- | --- | --- |",
    ]
    for i, seed in enumerate(result.seeds):
        lines.append(
            f"| {int(seed)} | {per_seed[i]:.2f} | {int(result.episode_counts[i])} | {bool(result.diverged[i])} |"
        )
    text = "\n".join(lines) + "\n"
    buffer = io.BytesIO()
    np.savez(buffer, final_returns=final_returns)
    files = {
        "episodes.csv": episodes.to_csv(index=False).encode(),
        "summary.md": text.encode(),
        "final_returns.npz": buffer.getvalue(),
    }
    return files, text


def _train_options_error(args: argparse.Namespace) -> str | None:
    """What is wrong with the train command's own options, before any work starts."""
    from jaxdqn.rundir import OutputError, check_writable_path

    if args.devices is not None and args.devices < 1:
        return f"--devices must be >= 1, got {args.devices}"
    if args.seeds < 1:
        return f"--seeds must be >= 1, got {args.seeds}"
    if args.eval_episodes_final < 1:
        return f"--eval-episodes-final must be >= 1, got {args.eval_episodes_final}"
    if args.chunk_steps is not None and args.chunk_steps < 1:
        return f"--chunk-steps must be >= 1, got {args.chunk_steps}"
    try:
        if args.tensorboard:
            check_writable_path(Path(args.tensorboard), "--tensorboard")
    except OutputError as error:
        return str(error)
    return None


def _train(args: argparse.Namespace) -> int:
    import jaxdqn
    from jaxdqn.rundir import (
        OutputError,
        RunOutput,
        prepare_output,
        remove_owned,
        staging_path,
    )

    problem = _train_options_error(args)
    if problem:
        print(f"jaxdqn: {problem}", file=sys.stderr)
        return 2
    if args.devices is not None:
        jaxdqn.configure_cpu_devices(args.devices, quiet=True)
    multi_host = (args.coordinator, args.num_processes, args.process_id)
    if any(v is not None for v in multi_host):
        if any(v is None for v in multi_host):
            print(
                "jaxdqn: multi-host needs all of --coordinator, --num-processes, --process-id",
                file=sys.stderr,
            )
            return 2
        import jax

        jax.config.update("jax_cpu_collectives_implementation", "gloo")
        jax.distributed.initialize(
            coordinator_address=args.coordinator,
            num_processes=args.num_processes,
            process_id=args.process_id,
        )
    overrides = {
        name[len("config_") :]: value
        for name, value in vars(args).items()
        if name.startswith("config_") and value is not None
    }
    out = Path(args.out)
    writer = args.process_id in (None, 0)  # process 0 writes; the others only read
    try:
        config = DQNConfig(**overrides)
        jaxdqn.make(args.env)
        if writer:
            output = prepare_output(
                out, overwrite=args.overwrite, resume=args.resume, finished="manifest.json"
            )
        else:
            work = staging_path(out) if args.overwrite else out
            output = RunOutput(out, work, resume=args.resume)
    except (ValueError, OutputError) as error:
        print(f"jaxdqn: {error}", file=sys.stderr)
        return 2
    try:
        return _train_into(args, config, output, writer)
    except KeyboardInterrupt:
        kept = (
            f"the finished run in {out} is unchanged; continue the replacement with "
            "--overwrite --resume"
            if output.staged
            else "continue with the same command and --resume"
        )
        print(f"jaxdqn: interrupted; {kept}", file=sys.stderr)
        return 130
    except (ValueError, MemoryError) as error:
        if writer and not (output.work / "checkpoint" / "latest.json").exists():
            remove_owned(output.work)  # nothing trained yet: leave no directory behind
        print(f"jaxdqn: {error}", file=sys.stderr)
        return 2
    finally:
        output.release()


def _train_into(args: argparse.Namespace, config: DQNConfig, output, writer: bool) -> int:
    """Train, evaluate and write the run into ``output.work``; swap a replacement in."""
    import jax

    import jaxdqn
    from jaxdqn import checkpoint as ckpt
    from jaxdqn.rundir import record

    checkpoint_dir = output.work / "checkpoint"
    if writer:
        record(output.work, ["checkpoint/"])
    devices = jax.devices()[: args.devices] if args.devices and jax.process_count() == 1 else None
    result = jaxdqn.train(
        config,
        args.env,
        seeds=args.seeds,
        devices=devices,
        chunk_steps=args.chunk_steps,
        progress=not args.quiet,
        checkpoint_dir=checkpoint_dir,
        resume=output.resume,
    )
    final_returns = jaxdqn.evaluate(result, episodes=args.eval_episodes_final)
    if not writer:
        return 0  # every process holds the whole result; process 0 writes it
    files, text = _tables(result, final_returns)
    result.save(output.work, extra_files=files)
    if args.tensorboard:
        from jaxdqn.experiments.outputs import write_tensorboard

        write_tensorboard(result, args.tensorboard)
    ckpt.remove(checkpoint_dir)
    left = output.commit()
    print(text)
    print(f"saved to {output.target}")
    if left:
        print(
            f"jaxdqn: the replaced run's folder {output.old_path} is kept: it holds files "
            f"jaxdqn did not write ({', '.join(left[:5])})",
            file=sys.stderr,
        )
    return 0


def _show(args: argparse.Namespace) -> int:
    from jaxdqn.results import TrainResult, verified_file

    directory = Path(args.directory)
    try:
        TrainResult.load(directory)
        text = verified_file(directory, "summary.md").decode("utf-8", errors="replace")
    except ValueError as error:
        print(f"jaxdqn: {error}", file=sys.stderr)
        return 2
    print(_printable(text))
    return 0


def _printable(text: str) -> str:
    """``text`` without control characters (terminal escape sequences), newlines and tabs kept."""
    return "".join(c for c in text if c in "\n\t" or (c.isprintable() and c != "\x7f"))


def _experiment(args: argparse.Namespace) -> int:
    from jaxdqn.experiments import run_experiment

    try:
        out = run_experiment(
            args.name,
            args.out,
            seeds=args.seeds,
            scale=args.scale,
            overwrite=args.overwrite,
            resume=args.resume,
            progress=not args.quiet,
            tensorboard=args.tensorboard,
        )
    except KeyboardInterrupt:
        print(
            "jaxdqn: interrupted; finished sub-runs are kept, continue with --resume",
            file=sys.stderr,
        )
        return 130
    except (ValueError, MemoryError) as error:
        print(f"jaxdqn: {error}", file=sys.stderr)
        return 2
    print((out / "summary.md").read_text())
    print(f"saved to {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "train":
        return _train(args)
    if args.command == "experiment":
        return _experiment(args)
    return _show(args)


if __name__ == "__main__":
    sys.exit(main())
