"""Checkpoints of a running ``train``: the device state through orbax, the host history as npz.

Layout of ``checkpoint_dir``: ``step_<t>/state`` (orbax, the runner state's leaves),
``step_<t>/history.npz`` and ``latest.json`` (written last, atomically: it names the newest
complete checkpoint, the run's config, environment and seeds). Older checkpoints are
removed once a newer one is complete.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import logging
import os
import re
import shutil
import sys
from pathlib import Path
from typing import Any

import jax
import numpy as np

from jaxdqn import interrupts
from jaxdqn.config import DQNConfig
from jaxdqn.io.rundir import atomic_write, is_interrupted_write

_STEP_DIR = re.compile(r"step_\d{12}")


@dataclasses.dataclass(frozen=True)
class RunIdentity:
    """What makes a run the same run: its config, its environment (the id, and the record's
    identity: ``envs/record.py``) and its seeds. A checkpoint records it; a resume compares it,
    naming what differs."""

    config: DQNConfig
    env_id: str
    seeds: np.ndarray
    env: dict | None = None

    def to_json(self) -> dict[str, Any]:
        out = {
            "config": self.config.to_dict(),
            "env_id": self.env_id,
            "seeds": [int(s) for s in self.seeds],
        }
        if self.env is not None:
            out["env"] = self.env
        return out


def save(
    directory: str | Path,
    state: Any,
    step: int,
    history: dict[str, np.ndarray],
    identity: RunIdentity,
) -> None:
    """Write the checkpoint of ``step`` and point ``latest.json`` at it; a Ctrl-C during the
    save is raised once it is complete (orbax's threads would otherwise print tracebacks)."""
    with interrupts.held():
        _save(directory, state, step, history, identity)


def _save(directory, state, step, history, identity: RunIdentity) -> None:
    import orbax.checkpoint as ocp

    directory = Path(directory).absolute()
    directory.mkdir(parents=True, exist_ok=True)
    name = f"step_{step:012d}"
    target = directory / name
    if target.exists():
        shutil.rmtree(target)
    target.mkdir()
    leaves = jax.tree.leaves(jax.device_get(state))
    unraisable = sys.unraisablehook
    sys.unraisablehook = _closed_loop_dropped(unraisable)
    try:
        with _orbax_log_held() as held, ocp.StandardCheckpointer() as checkpointer:
            # orbax refuses empty arrays; restore rebuilds them from the reference shapes.
            arrays = {f"leaf_{i:05d}": np.asarray(x) for i, x in enumerate(leaves) if np.size(x)}
            checkpointer.save(target / "state", arrays)
            checkpointer.wait_until_finished()
    except OSError:
        raise
    except Exception as error:  # tensorstore reports a full disk as a ValueError
        code = _os_error_code(error)
        if code is None:
            sys.unraisablehook = unraisable
            held.emit_held()
            raise
        # The OSError below names the file and the errno; orbax's background threads have
        # logged the same failure once per thread, with their tracebacks: those stay unsaid,
        # and so do the late callbacks of writes still in flight (the hook stays).
        raise OSError(code, os.strerror(code), str(target / "state")) from None
    sys.unraisablehook = unraisable
    held.emit_held()
    buffer = io.BytesIO()
    np.savez(buffer, **history)
    atomic_write(target / "history.npz", buffer.getvalue())
    latest = {"checkpoint": name, "step": step, **identity.to_json()}
    atomic_write(directory / "latest.json", json.dumps(latest, indent=2).encode())
    for old in directory.iterdir():
        if old.name != name and _STEP_DIR.fullmatch(old.name) and old.is_dir():
            shutil.rmtree(old, ignore_errors=True)


class _HeldRecords(logging.Handler):
    """Log records kept back while orbax saves, emitted by ``emit_held`` (a failure that
    ``_save`` turns into an ``OSError`` drops them: its threads' tracebacks say it again)."""

    def __init__(self) -> None:
        super().__init__()
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)

    def emit_held(self) -> None:
        records, self.records = self.records, []
        for record in records:
            logging.getLogger(record.name).handle(record)


@contextlib.contextmanager
def _orbax_log_held():
    """Route the ``absl`` logger (orbax's) into a ``_HeldRecords`` while the block runs."""
    logger = logging.getLogger("absl")
    held = _HeldRecords()
    handlers, propagate = logger.handlers[:], logger.propagate
    logger.handlers, logger.propagate = [held], False
    try:
        yield held
    finally:
        logger.handlers, logger.propagate = handlers, propagate


def _closed_loop_dropped(hook):
    """``hook`` without tensorstore's callbacks into the event loop of a save orbax has
    given up on (``RuntimeError: Event loop is closed``, once per write still in flight when
    the disk filled, some after the save raised); everything else goes to ``hook``."""
    if getattr(hook, "_jaxdqn_closed_loop_dropped", False):
        return hook

    def dropped(unraisable):
        value = unraisable.exc_value
        if isinstance(value, RuntimeError) and str(value) == "Event loop is closed":
            return
        hook(unraisable)

    dropped._jaxdqn_closed_loop_dropped = True
    return dropped


def _os_error_code(error: BaseException) -> int | None:
    """The errno an orbax/tensorstore error carries in its text (``os_error_code='28'``)."""
    match = re.search(r"os_error_code='?(\d+)", str(error))
    return int(match.group(1)) if match else None


def remove(directory: str | Path) -> None:
    """Delete the checkpoints ``save`` wrote into ``directory`` (and it, once empty), with
    the temporary ``latest.json`` of a save killed before its rename."""
    directory = Path(directory)
    if not directory.is_dir():
        return
    for entry in directory.iterdir():
        if entry.is_symlink():
            continue
        if _STEP_DIR.fullmatch(entry.name) and entry.is_dir():
            shutil.rmtree(entry)
        elif is_interrupted_write(entry.name, "latest.json") and entry.is_file():
            entry.unlink(missing_ok=True)
    (directory / "latest.json").unlink(missing_ok=True)
    try:
        directory.rmdir()
    except OSError:
        pass  # it holds files jaxdqn did not write: they stay


def saved_group_size(directory: str | Path) -> int | None:
    """The ``seed_group_size`` the latest checkpoint in ``directory`` ran with, None where
    there is none to read (``restore`` says why, if it matters). A run that leaves the group
    to the trainer resumes in the group it started with, whatever this machine would choose."""
    try:
        latest = json.loads((Path(directory) / "latest.json").read_text())
        group = latest["config"]["seed_group_size"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return group if isinstance(group, int) and not isinstance(group, bool) and group > 0 else None


def _saved_config(saved: Any) -> Any:
    """A saved config as today's ``to_dict`` gives it: fields added since it was written take
    the value that reproduces the run it was (``DQNConfig.from_dict``)."""
    try:
        return DQNConfig.from_dict(saved).to_dict()
    except (TypeError, ValueError):
        return saved


def _difference(key: str, saved: Any, value: Any) -> str:
    """What differs, by name: the config's fields with both values, else the key."""
    if key == "config" and isinstance(saved, dict):
        changed = [k for k in value if saved.get(k) != value[k]]
        return "DQNConfig " + ", ".join(
            f"{k}: {saved.get(k)!r} there, {value[k]!r} now" for k in changed
        )
    if key == "seeds" and isinstance(saved, list):
        return f"seeds: {len(saved)} there, {len(value)} now, or other values"
    return f"{key}: {saved!r} there, {value!r} now" if key == "env_id" else f"{key} differs"


def restore(
    directory: str | Path,
    identity: RunIdentity,
    reference: Any,
    max_step: int,
) -> tuple[Any, int, dict[str, np.ndarray]] | None:
    """``(state, step, history)`` from the newest checkpoint, or ``None`` if there is none.

    ``reference`` is the state's pytree of shapes (``jax.ShapeDtypeStruct``); ``max_step``
    the run's number of iterations. Refuses (``ValueError``) a checkpoint of a different run
    (config, environment or seeds), a step outside the run and a path outside ``directory``.
    """
    import orbax.checkpoint as ocp

    directory = Path(directory).absolute()
    latest_path = directory / "latest.json"
    if not latest_path.is_file():
        if directory.is_dir() and any(directory.iterdir()):
            names = ", ".join(sorted(p.name for p in directory.iterdir())[:5])
            raise ValueError(
                f"{directory}: holds no jaxdqn checkpoint (no latest.json) but other files "
                f"({names}); refusing to resume from it"
            )
        return None
    try:
        latest = json.loads(latest_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ValueError(f"{latest_path}: not valid JSON ({error})") from error
    _validate_latest(latest_path, latest, max_step)
    expected = identity.to_json()
    for key, value in expected.items():
        if key == "env" and key not in latest:
            continue  # a checkpoint written before environments were recorded
        saved = _saved_config(latest.get(key)) if key == "config" else latest.get(key)
        if saved != value:
            raise ValueError(
                f"{latest_path}: the checkpoint is of another run ({_difference(key, saved, value)}); "
                "use a fresh checkpoint directory or the same settings"
            )
    target = directory / latest["checkpoint"]
    leaves, treedef = jax.tree.flatten(reference)
    abstract = {
        f"leaf_{i:05d}": jax.ShapeDtypeStruct(x.shape, x.dtype)
        for i, x in enumerate(leaves)
        if np.prod(x.shape)
    }
    try:
        with ocp.StandardCheckpointer() as checkpointer:
            restored = checkpointer.restore(target / "state", abstract)
        with np.load(target / "history.npz", allow_pickle=False) as npz:
            history = {k: npz[k] for k in npz.files}
    except Exception as error:
        raise ValueError(f"{target}: unreadable checkpoint ({error})") from error
    arrays = [
        np.asarray(restored[f"leaf_{i:05d}"]) if np.prod(x.shape) else np.zeros(x.shape, x.dtype)
        for i, x in enumerate(leaves)
    ]
    _check_layout(target, reference, arrays)
    state = jax.tree.unflatten(treedef, arrays)
    return state, int(latest["step"]), history


def _check_layout(target: Path, reference: Any, arrays: list[np.ndarray]) -> None:
    """Refuse saved arrays whose shape or dtype is not the state's, naming the first."""
    for (path, x), array in zip(
        jax.tree_util.tree_flatten_with_path(reference)[0], arrays, strict=True
    ):
        if array.shape != tuple(x.shape) or array.dtype != x.dtype:
            raise ValueError(
                f"{target}: the checkpoint's state{jax.tree_util.keystr(path)} is "
                f"{array.dtype}{list(array.shape)}, the run's is {x.dtype}{list(x.shape)}: "
                "a checkpoint of another jaxdqn version's state layout; resume it with the "
                "version that wrote it, or start the run afresh"
            )


def _validate_latest(path: Path, latest: Any, max_step: int) -> None:
    if not isinstance(latest, dict):
        raise ValueError(f"{path}: not a checkpoint record (a JSON object)")
    step = latest.get("step")
    if isinstance(step, bool) or not isinstance(step, int) or not 0 < step <= max_step:
        raise ValueError(f"{path}: step {step!r} is not within the run (1..{max_step})")
    name = latest.get("checkpoint")
    if name != f"step_{step:012d}":
        raise ValueError(
            f"{path}: checkpoint {name!r} is not the folder of step {step} "
            f"('step_{step:012d}' inside {path.parent})"
        )
