"""The ``jaxdqn`` command line: ``train``, ``experiment``, ``show`` and ``plot``.

``jaxdqn train --env Tank-v0 --seeds 64 --total-timesteps 400000 --out runs/tank`` trains
every seed in one jitted computation and writes the run directory (``io/results.py``) and the
files beside it (``run_files.py``). Every ``DQNConfig`` field is an option under its own name
(``--learning_rate`` or ``--learning-rate``); ``--config FILE`` reads them from TOML or YAML.
"""

from __future__ import annotations

import argparse
import dataclasses
import errno
import importlib.util
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from jaxdqn import interrupts, presets
from jaxdqn.config import DQNConfig

if TYPE_CHECKING:
    from jaxdqn.envs.resolve import ResolvedEnv

DEFAULT_SEEDS = 16  # jaxdqn.api.DEFAULT_SEEDS, named here so that --help starts no JAX work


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
        if kind == "int | None":
            return None if text.lower() in ("none", "auto") else int(text)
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
    from jaxdqn.envs import ENV_IDS
    from jaxdqn.experiments import DESCRIPTIONS

    parser = argparse.ArgumentParser(
        prog="jaxdqn",
        description="Train DQN over many seeds at once (jitted, vmapped, sharded over devices).",
    )
    commands = parser.add_subparsers(dest="command", required=True)

    train = commands.add_parser(
        "train",
        help="train a DQN per seed and save the run",
        description="Train one DQN per seed, all seeds in one jitted computation, and write "
        "the run directory: the saved run (run.json, metrics.npz, params.msgpack, ...), "
        "episodes.csv, metrics.csv, summary.md and learning_curve.png.",
    )
    train.add_argument(
        "--env",
        default="Tank-v0",
        help=f"environment: one of {', '.join(ENV_IDS)}, or gymnasium:<id> for any "
        "Gymnasium environment with discrete actions (default Tank-v0)",
    )
    train.add_argument(
        "--env-kwargs",
        default=None,
        metavar="JSON",
        help="environment options as a JSON object, e.g. '{\"random_goal\": true}' "
        "(jaxdqn.make's overrides, or gymnasium.make's kwargs)",
    )
    train.add_argument(
        "--env-arg",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="one environment option (repeatable; VALUE is read as JSON, else as text)",
    )
    train.add_argument(
        "--preset",
        default=None,
        metavar="NAME",
        help=f"start from a preset (jaxdqn.presets): {', '.join(presets.names())}; --config "
        "and the options below change it",
    )
    train.add_argument(
        "--config",
        default=None,
        metavar="FILE",
        help="DQNConfig fields from a TOML or YAML file; options on the command line win",
    )
    train.add_argument(
        "--print-config", action="store_true", help="print the resolved config and exit"
    )
    train.add_argument(
        "--seeds", type=int, default=DEFAULT_SEEDS, help=f"seeds 0..N-1 (default {DEFAULT_SEEDS})"
    )
    train.add_argument("--out", help="output directory of the run (required to train)")
    train.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a finished run in --out once the new one has finished (only a "
        "directory jaxdqn wrote)",
    )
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
        "--eval-episodes-final",
        type=int,
        default=10,
        help="greedy episodes per seed at the end (default 10)",
    )
    train.add_argument("--quiet", action="store_true", help="no progress line")
    train.add_argument(
        "--tensorboard",
        default=None,
        metavar="DIR",
        help="write live TensorBoard scalars (mean over seeds and its 95%% interval, SB3's "
        "names) into a new run folder DIR/DQN_<n> as the run goes",
    )
    train.add_argument(
        "--tensorboard-per-seed", action="store_true", help="also every seed's own scalars"
    )
    _add_config_fields(train)

    names = list(DESCRIPTIONS)
    experiment = commands.add_parser(
        "experiment",
        help="run one of the seed experiments over many seeds",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Run a seed experiment over many seeds and write its figures (PNG), "
        "animations (GIF), per-seed tables (CSV), resolved config and versions (JSON) and "
        "summary.md into --out. Needs the experiments extra. Experiments:\n"
        + "\n".join(f"  {name:20} {DESCRIPTIONS[name]}" for name in names),
    )
    experiment.add_argument("name", choices=names, metavar="NAME", help="the experiment")
    experiment.add_argument(
        "--seeds", type=int, default=None, help="seeds (default: the experiment's own)"
    )
    experiment.add_argument(
        "--scale",
        default="quick",
        choices=("tiny", "quick", "full"),
        help="quick: a few minutes on a 2-core CPU; it shows the finding for some experiments "
        "only (docs/experiments.md says what it shows for each); full: the original's budget "
        "where it gives one (MinAtar: a tenth of it), else this project's; tiny: seconds, for "
        "tests",
    )
    experiment.add_argument(
        "--game",
        default=None,
        help="minatar, minatar-sweep and rainbow-minatar: breakout (default), space_invaders, "
        "asterix or freeway (rainbow-minatar: breakout or space_invaders)",
    )
    experiment.add_argument(
        "--arms",
        default=None,
        help="rainbow-minatar: the arms to train, with commas (default all: dqn, rainbow, "
        "no_per, no_n_step, no_c51, no_noisy, no_dueling, no_double)",
    )
    experiment.add_argument(
        "--first-seed",
        type=int,
        default=None,
        help="rainbow-minatar: the first of the run's seeds (default 0); with --arms, one "
        "part of a game, which rainbow_minatar.combine joins to the others",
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

    plot = commands.add_parser(
        "plot", help="overlay the learning curves of several runs in one figure"
    )
    plot.add_argument("directories", nargs="+", help="run directories written by `jaxdqn train`")
    plot.add_argument("--out", required=True, help="the PNG to write")
    return parser


def _add_config_fields(train: argparse.ArgumentParser) -> None:
    """Every DQNConfig field as an option under its own name, with its one-line help."""
    from jaxdqn.config import CHOICES, FIELD_HELP

    group = train.add_argument_group("DQNConfig fields (Stable-Baselines3 names and defaults)")
    defaults = DQNConfig()
    for field in dataclasses.fields(DQNConfig):
        default = getattr(defaults, field.name)
        names = [f"--{field.name}"]
        if "_" in field.name:
            names.append(f"--{field.name.replace('_', '-')}")
        shown = ",".join(map(str, default)) if isinstance(default, tuple) else default
        group.add_argument(
            *names,
            dest=f"config_{field.name}",
            type=_field_parser(field, default),
            default=None,
            metavar="|".join(CHOICES[field.name]) if field.name in CHOICES else field.name.upper(),
            help=f"{FIELD_HELP[field.name]} (default {shown})".replace("%", "%%"),
        )


def _train_options_error(args: argparse.Namespace) -> str | None:
    """What is wrong with the train command's own options, before any work starts."""
    from jaxdqn.io.rundir import OutputError, check_writable_path, is_inside

    if args.out is None:
        return "--out is required to train (a new or empty directory, or one of jaxdqn's)"
    if args.tensorboard is not None and is_inside(Path(args.tensorboard), Path(args.out)):
        return (
            f"--tensorboard {args.tensorboard}: inside --out {args.out}, where a later "
            "--overwrite would replace it with the run; put the logs beside the run"
        )
    if args.devices is not None and args.devices < 1:
        return f"--devices must be >= 1, got {args.devices}"
    if not 1 <= args.seeds < 2**31:
        return f"--seeds must be in [1, 2**31), got {args.seeds}"
    if args.eval_episodes_final < 1:
        return f"--eval-episodes-final must be >= 1, got {args.eval_episodes_final}"
    if args.chunk_steps is not None and not 1 <= args.chunk_steps < 2**31:
        return f"--chunk-steps must be in [1, 2**31), got {args.chunk_steps}"
    try:
        if args.tensorboard:
            check_writable_path(Path(args.tensorboard), "--tensorboard")
    except OutputError as error:
        return str(error)
    if args.tensorboard and importlib.util.find_spec("tensorboardX") is None:
        return "--tensorboard needs tensorboardX: pip install 'jaxdqn[experiments]'"
    return None


def _config_file(path: str) -> dict[str, Any]:
    """DQNConfig fields from a TOML or YAML file (a table at the top, or under [dqn]), read
    as untrusted input: a text file of plain values, refused naming the file otherwise."""
    file = Path(path)
    if not file.is_file():
        raise ValueError(f"--config {path}: no such file")
    try:
        text = file.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"--config {path}: not a text file (not UTF-8)") from None
    if "\x00" in text:
        raise ValueError(f"--config {path}: not a text file (it holds NUL bytes)")
    try:
        data = _parse_config(path, text)
    except RecursionError:
        raise ValueError(f"--config {path}: nested too deeply to be a config") from None
    if isinstance(data, dict) and isinstance(data.get("dqn"), dict):
        data = data["dqn"]
    if not isinstance(data, dict):
        raise ValueError(f"--config {path}: must hold a table of DQNConfig fields")
    keys = [k for k in data if not isinstance(k, str)]
    if keys:
        raise ValueError(f"--config {path}: key {_short(keys[0])} is not a field name")
    unknown = sorted(set(data) - set(DQNConfig.__dataclass_fields__))
    if unknown:
        raise ValueError(f"--config {path}: not DQNConfig field(s): {', '.join(unknown)}")
    for name, value in data.items():
        problem = _value_problem(value)
        if problem:
            raise ValueError(f"--config {path}: {name} {problem}")
    return data


def _parse_config(path: str, text: str) -> Any:
    if Path(path).suffix.lower() in (".yaml", ".yml"):
        try:
            import yaml
        except ImportError:
            raise ValueError(f"--config {path}: YAML needs PyYAML (pip install pyyaml)") from None
        try:
            _check_yaml_events(path, yaml.parse(text))
            return yaml.safe_load(text)
        except yaml.YAMLError as error:
            raise ValueError(f"--config {path}: not valid YAML ({_short(error, 300)})") from None
    import tomllib

    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"--config {path}: not valid TOML ({error})") from None


def _check_yaml_events(path: str, events) -> None:
    """Refuse, while the file is read and before anything is built from it, a YAML alias (it
    repeats a whole structure: a few hundred bytes of them expand to gigabytes, a "billion
    laughs"; a config has no use for one) and nesting deeper than a config's."""
    import yaml

    depth = 0
    for event in events:
        if isinstance(event, yaml.AliasEvent):
            raise ValueError(f"--config {path}: YAML aliases (*name) are not accepted")
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > 16:
                raise ValueError(f"--config {path}: nested too deeply to be a config")
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1


def _value_problem(value: Any) -> str | None:
    """Why ``value`` is no DQNConfig value: a number, text, true/false, or a flat list of
    numbers (``net_arch``), each int within 64 bits."""
    items = value if isinstance(value, list) else [value]
    for item in items:
        if isinstance(item, bool) or item is None or isinstance(item, float | str):
            continue
        if isinstance(item, int):
            if abs(item) >= 2**63:
                return f"is {_short(item)}, out of range"
            continue
        return f"is {_short(value)}: not a number, text or a list of numbers"
    return None


def _short(value: Any, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters: a message never prints a whole input."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**limit:
        return f"an int of {len(str(abs(value)))} digits"
    text = repr(value) if not isinstance(value, BaseException) else str(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _resolve_config(args: argparse.Namespace) -> DQNConfig:
    fields = _config_file(args.config) if args.config else {}
    fields |= {
        name[len("config_") :]: value
        for name, value in vars(args).items()
        if name.startswith("config_") and value is not None
    }
    base = DQNConfig()
    if args.preset is not None:
        try:
            base = presets.by_name(args.preset)
        except ValueError as error:
            raise ValueError(f"--preset: {error}") from None
    try:
        return dataclasses.replace(base, **fields)  # an unknown field: TypeError, as DQNConfig
    except (TypeError, OverflowError) as error:
        raise ValueError(f"{args.config or 'the options'}: {_short(error, 300)}") from None


# Values an --env-arg's text names that JSON spells otherwise (Python's, as a user types them).
_WORDS = {"true": True, "false": False, "none": None, "null": None}


def _env_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    kwargs: dict[str, Any] = {}
    if args.env_kwargs:
        try:
            kwargs = json.loads(args.env_kwargs)
        except json.JSONDecodeError as error:
            raise ValueError(
                f"--env-kwargs {_short(args.env_kwargs)}: not JSON ({error})"
            ) from None
        except RecursionError:
            raise ValueError("--env-kwargs: nested too deeply to be environment options") from None
        if not isinstance(kwargs, dict):
            raise ValueError(f"--env-kwargs {_short(args.env_kwargs)}: must be a JSON object")
    for item in args.env_arg:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--env-arg {_short(item)}: expected KEY=VALUE")
        if text.strip().lower() in _WORDS:
            kwargs[key] = _WORDS[text.strip().lower()]
            continue
        try:
            kwargs[key] = json.loads(text)
        except json.JSONDecodeError:
            kwargs[key] = text
        except RecursionError:
            raise ValueError(f"--env-arg {key}: nested too deeply") from None
    if "env_id" in kwargs:
        raise ValueError("--env-arg/--env-kwargs env_id: not an environment option; use --env")
    return kwargs


def _resolve_env(args: argparse.Namespace) -> ResolvedEnv:
    """The environment the options name, resolved once (``envs.resolve``: where it steps,
    its id, what ``jaxdqn.train`` is given), refused now where the run could not end."""
    import jaxdqn
    from jaxdqn.envs.from_gymnasium import is_gymnasium_spec
    from jaxdqn.envs.resolve import resolve

    kwargs = _env_kwargs(args)
    spec = (args.env, kwargs)
    env = resolve(spec if is_gymnasium_spec(spec) else jaxdqn.make(args.env, **kwargs))
    if env.on_host and env.host.time_limit is None:  # refused now, not after the training
        raise ValueError(
            f"--env {args.env}: has no time limit, and jaxdqn train evaluates the final "
            "networks to the end of an episode; pass one with --env-arg max_episode_steps=N"
        )
    return env


def _check_run(args: argparse.Namespace, config: DQNConfig, env: ResolvedEnv) -> None:
    """A final evaluation too large for memory, refused before the training (a time limit
    below 1 step and n-step returns longer than the run are refused by ``jaxdqn.make`` and
    ``DQNConfig`` themselves). A host-stepped evaluation holds one episode per environment."""
    if env.on_host:
        return
    from jaxdqn import run
    from jaxdqn.run.memory import check_evaluation_memory

    try:
        check_evaluation_memory(run.plan_for(config, env), args.seeds, args.eval_episodes_final)
    except (ValueError, MemoryError) as error:
        raise ValueError(f"--eval-episodes-final {args.eval_episodes_final}: {error}") from None


def _train(args: argparse.Namespace) -> int:
    from jaxdqn.io.rundir import OutputError, RunOutput, prepare_output, remove_owned, staging_path

    problem = _train_options_error(args) if not args.print_config else None
    if problem:
        print(f"jaxdqn: {problem}", file=sys.stderr)
        return 2
    try:
        config = _resolve_config(args)
        if args.print_config:
            print(config.to_json())
            return 0
        _start_jax(args)
        env = _resolve_env(args)
        _check_run(args, config, env)
        out = Path(args.out)
        existed = out.is_dir()
        writer = args.process_id in (None, 0)  # process 0 writes; the others only read
        # A Ctrl-C while the directory is set up waits until it is whole, so that the same
        # command, run again, finds a directory it knows.
        try:
            with interrupts.held():
                if writer:
                    output = prepare_output(
                        out, overwrite=args.overwrite, resume=args.resume, finished="manifest.json"
                    )
                else:
                    work = staging_path(out) if args.overwrite else out
                    output = RunOutput(out, work, resume=args.resume)
        except KeyboardInterrupt:  # raised once the block finished: ``output`` is whole
            output.release()
            print(
                "jaxdqn: interrupted before training began: run the same command again",
                file=sys.stderr,
            )
            return 130
    except (ValueError, OutputError) as error:
        print(f"jaxdqn: {error}", file=sys.stderr)
        return 2
    except OSError as error:  # a dangling or unwritable --out, no space, ...
        print(f"jaxdqn: {_os_error(error)}", file=sys.stderr)
        return _os_status(error)
    if env.on_host:
        problem = (
            None
            if not output.resume
            else (
                f"--env {args.env} steps on the host: a Gymnasium environment's state lives in "
                "Python objects, so its run keeps no checkpoint and cannot be resumed; start it "
                "again with --overwrite"
            )
        )
    else:
        problem = _resume_problem(output)
    if problem:
        output.release()
        print(f"jaxdqn: {problem}", file=sys.stderr)
        return 2
    try:
        return _train_into(args, config, env, output, writer)
    except KeyboardInterrupt:
        if env.on_host:
            kept = (
                "a Gymnasium run keeps no checkpoint (its environments' state lives in Python "
                "objects), so it cannot be resumed: start it again with --overwrite"
            )
        elif not _has_checkpoint(output):
            kept = (
                "no checkpoint was written yet, so there is nothing to resume: start the run "
                "again with --overwrite"
            )
        elif output.staged:
            kept = (
                f"the finished run in {out} is unchanged; continue the replacement with "
                "--overwrite --resume"
            )
        else:
            kept = "continue with the same command and --resume"
        print(f"jaxdqn: interrupted; {kept}", file=sys.stderr)
        return 130
    except OSError as error:  # the disk filled up, a file became unwritable, ...
        if env.on_host:
            kept = ""
        elif _has_checkpoint(output):
            kept = "; the last checkpoint is kept: continue with --resume"
        else:
            kept = "; no checkpoint was completed: start the run again with --overwrite"
        print(f"jaxdqn: {_os_error(error)}{kept}", file=sys.stderr)
        return 1
    except (ValueError, MemoryError) as error:
        # Nothing trained yet: leave no directory behind. A resume leaves the run it was
        # given as it found it, to be resumed once the problem is fixed.
        fresh = writer and not output.resume
        if fresh and not (output.work / "checkpoint" / "latest.json").exists():
            remove_owned(output.work)
            if existed and not output.staged:
                out.mkdir(exist_ok=True)  # the empty directory the user gave stays
        print(f"jaxdqn: {error}", file=sys.stderr)
        return 2
    finally:
        output.release()


def _has_checkpoint(output) -> bool:
    latest = output.work / "checkpoint" / "latest.json"
    return latest.is_file() and not latest.is_symlink()


def _resume_problem(output) -> str | None:
    """Why ``--resume`` cannot continue ``output``: a run is resumed from its checkpoint, and
    one without a ``checkpoint/latest.json`` would silently start again from step 0."""
    if not output.resume or _has_checkpoint(output):
        return None
    return (
        f"--resume: {output.work / 'checkpoint'} holds no checkpoint (no latest.json), so "
        "there is nothing to resume; start the run again with --overwrite"
    )


# OS errors that say a path given is not what it must be (bad input, exit 2); any other (no
# space, a read or permission failure) is a fault of the environment (exit 1).
_PATH_ERRNOS = {errno.ENOENT, errno.ENOTDIR, errno.EEXIST, errno.ELOOP, errno.EISDIR}


def _os_status(error: OSError) -> int:
    return 2 if error.errno in _PATH_ERRNOS else 1


def _os_error(error: OSError) -> str:
    """``error`` as one line naming the path and the reason (``[Errno 28] No space left``)."""
    where = f"{error.filename}: " if error.filename else ""
    return f"{where}{error.strerror or error} (errno {error.errno})"


def _start_jax(args: argparse.Namespace) -> None:
    """Device count and, for multi-host runs, ``jax.distributed``; before JAX starts."""
    import jaxdqn

    if args.devices is not None:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
        if cores and args.devices > cores:
            print(
                f"jaxdqn: --devices {args.devices} on {cores} cores: the devices share the "
                "cores (the same numbers, only slower)",
                file=sys.stderr,
            )
        jaxdqn.configure_cpu_devices(args.devices, quiet=True)
    multi_host = (args.coordinator, args.num_processes, args.process_id)
    if any(v is not None for v in multi_host):
        if any(v is None for v in multi_host):
            raise ValueError("multi-host needs all of --coordinator, --num-processes, --process-id")
        import jax

        jax.config.update("jax_cpu_collectives_implementation", "gloo")
        jax.distributed.initialize(
            coordinator_address=args.coordinator,
            num_processes=args.num_processes,
            process_id=args.process_id,
        )


def _train_into(
    args: argparse.Namespace, config: DQNConfig, env: ResolvedEnv, output, writer
) -> int:
    """Train, evaluate and write the run into ``output.work``; swap a replacement in."""
    import jax

    import jaxdqn
    from jaxdqn.io import checkpoint as ckpt
    from jaxdqn.io.run_files import run_files
    from jaxdqn.io.rundir import record

    checkpoint_dir = output.work / "checkpoint"
    if writer:
        record(output.work, ["checkpoint/"])
    devices = jax.devices()[: args.devices] if args.devices and jax.process_count() == 1 else None
    result = jaxdqn.train(
        config,
        env.argument,
        seeds=args.seeds,
        devices=devices,
        chunk_steps=args.chunk_steps,
        progress=not args.quiet,
        # A Gymnasium environment's state lives on the host in Python objects: no checkpoint.
        checkpoint_dir=None if env.on_host else checkpoint_dir,
        resume=output.resume,
        tensorboard=args.tensorboard if writer else None,
        tensorboard_per_seed=args.tensorboard_per_seed,
    )
    final_returns = jaxdqn.evaluate(result, episodes=args.eval_episodes_final)
    if not writer:
        return 0  # every process holds the whole result; process 0 writes it
    files, text = run_files(result, final_returns)
    result.save(output.work, extra_files=files)
    ckpt.remove(checkpoint_dir)
    left = output.commit()
    print(text)
    print(f"saved to {output.target}")
    if "learning_curve.png" not in files:
        print(
            "jaxdqn: no learning_curve.png: it needs pip install 'jaxdqn[experiments]'",
            file=sys.stderr,
        )
    if left:
        print(
            f"jaxdqn: the replaced run's folder {output.old_path} is kept: it holds files "
            f"jaxdqn did not write ({', '.join(left[:5])})",
            file=sys.stderr,
        )
    return 0


def _show(args: argparse.Namespace) -> int:
    from jaxdqn.io.results import check_saved_run, verified_file

    directory = Path(args.directory)
    try:
        check_saved_run(directory)  # the manifest and run.json: no array is loaded
        text = verified_file(directory, "summary.md").decode("utf-8", errors="replace")
    except ValueError as error:
        print(f"jaxdqn: {error}", file=sys.stderr)
        return 2
    except OSError as error:  # an unreadable file, a failing disk
        print(f"jaxdqn: {_os_error(error)}", file=sys.stderr)
        return _os_status(error)
    print(_printable(text))
    return 0


def _printable(text: str) -> str:
    """``text`` without control characters (terminal escape sequences), newlines and tabs kept."""
    return "".join(c for c in text if c in "\n\t" or (c.isprintable() and c != "\x7f"))


def _plot(args: argparse.Namespace) -> int:
    from jaxdqn.io.results import TrainResult
    from jaxdqn.io.run_files import learning_curve_png
    from jaxdqn.io.rundir import OutputError, atomic_write, check_figure_path

    try:
        out = Path(args.out)
        check_figure_path(out)
        runs = {str(Path(d)): TrainResult.load(d) for d in args.directories}
        data = learning_curve_png(runs)
        out.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(out, data)
    except (ValueError, OutputError, ImportError) as error:
        print(f"jaxdqn: {error}", file=sys.stderr)
        return 2
    except OSError as error:  # an unreadable run, no space for the figure
        print(f"jaxdqn: {_os_error(error)}", file=sys.stderr)
        return _os_status(error)
    print(f"saved to {out}")
    return 0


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
            **{
                option: value
                for option, value in (
                    ("game", args.game),
                    ("arms", args.arms),
                    ("first_seed", args.first_seed),
                )
                if value is not None
            },
        )
    except KeyboardInterrupt:
        print(
            "jaxdqn: interrupted; finished sub-runs are kept, continue with --resume",
            file=sys.stderr,
        )
        return 130
    except ModuleNotFoundError as error:
        print(
            f"jaxdqn: the experiments need {error.name}: pip install 'jaxdqn[experiments]'",
            file=sys.stderr,
        )
        return 2
    except (ValueError, MemoryError) as error:
        print(f"jaxdqn: {error}", file=sys.stderr)
        return 2
    except OSError as error:  # the disk filled up, a file became unreadable, ...
        print(f"jaxdqn: {_os_error(error)}", file=sys.stderr)
        return _os_status(error)
    print(_printable((out / "summary.md").read_text(errors="replace")))
    print(f"saved to {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command in ("train", "experiment") and not getattr(args, "print_config", False):
        from jaxdqn import process

        try:
            process.setup()
        except ValueError as error:
            print(f"jaxdqn: {error}", file=sys.stderr)
            return 2
    commands = {"train": _train, "experiment": _experiment, "show": _show, "plot": _plot}
    before = interrupts.received()
    with interrupts.command():
        try:
            status = commands[args.command](args)
        except KeyboardInterrupt:  # outside a command's own handler: before or after its run
            print("jaxdqn: interrupted", file=sys.stderr)
            return 130
    if status == 0 and interrupts.received() > before:
        # A library caught the KeyboardInterrupt and the command went on to the end.
        print(
            "jaxdqn: interrupted, yet the command finished: its output is complete", file=sys.stderr
        )
        return 130
    return status


def entry() -> None:
    """The ``jaxdqn`` command. After a Ctrl-C it leaves at once (``os._exit``): tearing the
    interpreter down while XLA may still be compiling on its threads can crash. A Ctrl-C is
    counted from the start (``interrupts.count``), so one that a library swallows while the
    command imports or runs still ends it with status 130."""
    interrupts.count()
    status = main()
    if status == 130:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(130)
    sys.exit(status)


if __name__ == "__main__":
    entry()
