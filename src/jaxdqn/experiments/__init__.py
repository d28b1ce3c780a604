"""The seed experiments (``docs/seed-systems.md``), reproduced over many seeds.

Each experiment is a module with ``run(out: Outputs, seeds: int, scale: str, progress: bool)``
and ``DEFAULT_SEEDS``; ``run_experiment`` prepares the directory and calls it. ``scale`` is
"quick" (a few minutes on a 2-core CPU; it shows the finding for some experiments only, and
``docs/experiments.md`` says what it shows for each), "full" (the original's budget where it
gives one, else this project's; each summary says which) or "tiny" (seconds; for the test
suite).
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

from jaxdqn.experiments.outputs import Outputs, check_same_experiment, remove_if_untrained
from jaxdqn.io.rundir import check_writable_path, is_inside, prepare_output

EXPERIMENTS: dict[str, str] = {
    "maze-random-goal": "jaxdqn.experiments.maze_random_goal",
    "reach-er-tn": "jaxdqn.experiments.reach_er_tn",
    "tank": "jaxdqn.experiments.tank",
    "acrobot": "jaxdqn.experiments.acrobot",
    "seed-consistency": "jaxdqn.experiments.seed_consistency",
    "acrobot-gym-vs-jax": "jaxdqn.experiments.acrobot_gym_vs_jax",
    "minatar": "jaxdqn.experiments.minatar",
    "minatar-sweep": "jaxdqn.experiments.minatar_sweep",
    "classic-control": "jaxdqn.experiments.classic_control",
    "rainbow-minatar": "jaxdqn.experiments.rainbow_minatar",
}
SCALES = ("tiny", "quick", "full")
#: One line per experiment (the CLI's ``jaxdqn experiment --help``).
DESCRIPTIONS: dict[str, str] = {
    "maze-random-goal": "maze: tabular Q-learning vs DQN, fixed start, random starts, random goals",
    "reach-er-tn": "arm reaching from vectors and images, experience replay and target network on/off",
    "tank": "tank level control with SB3's DQN defaults, the report's 400k-step run",
    "acrobot": "Acrobot: Boltzmann vs ε-greedy exploration, first and last episodes",
    "seed-consistency": "Lunar Lander over many seeds: how many episodes until solved",
    "acrobot-gym-vs-jax": "Gymnasium's Acrobot against the pure-JAX port, same config and seeds",
    "minatar": "MinAtar (gymnax) under the MinAtar paper's DQN protocol, one game (--game)",
    "minatar-sweep": "MinAtar: the paper's step-size sweep (5 learning rates, one sweep), one game",
    "classic-control": "CartPole, Acrobot, MountainCar with CleanRL's dqn_jax.py settings",
    "rainbow-minatar": "Revisiting Rainbow's MinAtar ablation: Rainbow without each part (--game)",
}
#: Options only some experiments take, and which: ``run_experiment(..., game="asterix")``.
OPTIONS: dict[str, tuple[str, ...]] = {
    "game": ("minatar", "rainbow-minatar", "minatar-sweep"),
    "arms": ("rainbow-minatar",),
    "first_seed": ("rainbow-minatar",),
}


def available() -> list[str]:
    """Experiment names whose module is importable."""
    names = []
    for name, module in EXPERIMENTS.items():
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as error:
            if error.name != module:
                raise
            continue
        names.append(name)
    return names


def run_experiment(
    name: str,
    out: str | Path,
    *,
    seeds: int | None = None,
    scale: str = "quick",
    overwrite: bool = False,
    resume: bool = False,
    progress: bool = True,
    tensorboard: str | Path | None = None,
    **options: str | int,
) -> Path:
    """Run experiment ``name`` into directory ``out``; returns the directory.

    A directory holding a finished experiment (``summary.md``) is refused unless
    ``overwrite``; one holding an unfinished one is refused unless ``resume`` (finished
    sub-runs are then loaded instead of trained again) or ``overwrite``. A replacement is
    written beside the old experiment and swapped in when it has finished; a directory
    holding files jaxdqn did not write is never replaced (``io/rundir.py``).
    """
    names = available()
    if name not in names:
        raise ValueError(f"unknown experiment {name!r}; available: {', '.join(names)}")
    if scale not in SCALES:
        raise ValueError(f"scale must be one of {', '.join(SCALES)}, got {scale!r}")
    for option, value in options.items():
        if name not in OPTIONS.get(option, ()):
            raise ValueError(f"{option}={value!r}: experiment {name!r} takes no {option}")
    module = importlib.import_module(EXPERIMENTS[name])
    options = module.resolve_options(**options) if hasattr(module, "resolve_options") else {}
    seeds = module.DEFAULT_SEEDS if seeds is None else seeds
    if isinstance(seeds, bool) or not isinstance(seeds, int) or not 1 <= seeds < 2**31:
        raise ValueError(f"seeds must be an int in [1, 2**31), got {seeds!r}")
    out = Path(out)
    if tensorboard is not None:
        check_writable_path(Path(tensorboard), "tensorboard")
        if is_inside(Path(tensorboard), out):
            raise ValueError(
                f"tensorboard {tensorboard}: inside out {out}, where a later overwrite would "
                "replace it with the experiment; put the logs beside the experiment"
            )
    described = {"experiment": name, "seeds": seeds, "scale": scale, **options}
    existed = out.is_dir()
    output = prepare_output(
        out, overwrite=overwrite, resume=resume, finished="summary.md", kind="experiment"
    )
    try:
        if output.resume:
            check_same_experiment(output.work, described)
        outputs = Outputs(
            output.work,
            tensorboard=tensorboard,
            replaces=output.target if output.staged else None,
        )
        outputs.describe(described, resume=output.resume)
        module.run(outputs, seeds=seeds, scale=scale, progress=progress, **options)
        left = output.commit()
    except KeyboardInterrupt:
        if output.staged:
            print(
                f"jaxdqn: the finished experiment in {out} is unchanged; the replacement's "
                f"finished sub-runs are kept in {output.work} (--overwrite --resume continues)",
                file=sys.stderr,
            )
        raise
    except (ValueError, MemoryError):
        if not output.resume:
            remove_if_untrained(output.work)
            if existed and not output.staged:
                out.mkdir(exist_ok=True)  # the empty directory the user gave stays
        raise
    finally:
        output.release()
    if left:
        print(
            f"jaxdqn: kept the replaced experiment's other files in {out.parent}", file=sys.stderr
        )
    return out
