"""Checkpoints of a running ``train``: the device state through orbax, the host history as npz.

Layout of ``checkpoint_dir``: ``step_<t>/state`` (orbax, the runner state's leaves),
``step_<t>/history.npz`` and ``latest.json`` (written last, atomically: it names the newest
complete checkpoint, the run's config, environment and seeds). Older checkpoints are
removed once a newer one is complete.
"""

from __future__ import annotations

import io
import json
import shutil
from pathlib import Path
from typing import Any

import jax
import numpy as np

from jaxdqn.config import DQNConfig
from jaxdqn.results import atomic_write


def _identity(config: DQNConfig, env_id: str, seeds: np.ndarray) -> dict[str, Any]:
    return {"config": config.to_dict(), "env_id": env_id, "seeds": [int(s) for s in seeds]}


def save(
    directory: str | Path,
    state: Any,
    step: int,
    history: dict[str, np.ndarray],
    config: DQNConfig,
    env_id: str,
    seeds: np.ndarray,
) -> None:
    import orbax.checkpoint as ocp

    directory = Path(directory).absolute()
    directory.mkdir(parents=True, exist_ok=True)
    name = f"step_{step:012d}"
    target = directory / name
    if target.exists():
        shutil.rmtree(target)
    target.mkdir()
    leaves = jax.tree.leaves(jax.device_get(state))
    with ocp.StandardCheckpointer() as checkpointer:
        # orbax refuses empty arrays; restore rebuilds them from the reference shapes.
        arrays = {f"leaf_{i:05d}": np.asarray(x) for i, x in enumerate(leaves) if np.size(x)}
        checkpointer.save(target / "state", arrays)
        checkpointer.wait_until_finished()
    buffer = io.BytesIO()
    np.savez(buffer, **history)
    atomic_write(target / "history.npz", buffer.getvalue())
    latest = {"checkpoint": name, "step": step, **_identity(config, env_id, seeds)}
    atomic_write(directory / "latest.json", json.dumps(latest, indent=2).encode())
    for old in directory.glob("step_*"):
        if old.name != name:
            shutil.rmtree(old, ignore_errors=True)


def restore(
    directory: str | Path,
    config: DQNConfig,
    env_id: str,
    seeds: np.ndarray,
    reference: Any,
) -> tuple[Any, int, dict[str, np.ndarray]] | None:
    """``(state, step, history)`` from the newest checkpoint, or ``None`` if there is none.

    ``reference`` is the state's pytree of shapes (``jax.ShapeDtypeStruct``). Refuses
    (``ValueError``) a checkpoint of a different run: config, environment or seeds.
    """
    import orbax.checkpoint as ocp

    directory = Path(directory).absolute()
    latest_path = directory / "latest.json"
    if not latest_path.is_file():
        return None
    try:
        latest = json.loads(latest_path.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"{latest_path}: not valid JSON ({error})") from error
    expected = _identity(config, env_id, seeds)
    for key, value in expected.items():
        if latest.get(key) != value:
            raise ValueError(
                f"{latest_path}: the checkpoint is of another run ({key} differs); "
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
    state = jax.tree.unflatten(treedef, arrays)
    return state, int(latest["step"]), history
