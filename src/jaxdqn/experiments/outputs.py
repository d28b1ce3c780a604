"""Where an experiment writes: atomic files, cached sub-runs, figures, GIFs, TensorBoard."""

from __future__ import annotations

import gzip
import io
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from jaxdqn.io.results import TrainResult, library_versions
from jaxdqn.io.rundir import (
    OutputError,
    atomic_write,
    owned_paths,
    record,
    remove_owned,
    write_owned,
)


class Outputs:
    """An experiment's output directory. Every write is atomic (temporary file + rename) and
    recorded as jaxdqn's (``io/rundir.py``), so a replacement deletes only what was written."""

    def __init__(
        self,
        directory: str | Path,
        tensorboard: str | Path | None = None,
        replaces: str | Path | None = None,
    ):
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.tensorboard = None if tensorboard is None else Path(tensorboard)
        #: The experiment this one is written to replace (``--overwrite``), while it stands:
        #: an experiment may read its finished sub-runs (only ``minatar-sweep`` does).
        self.replaces = None if replaces is None else Path(replaces)
        self.record: dict[str, Any] | None = None  # experiment.json, once ``describe`` wrote it
        self._tensorboard_run: Path | None = None

    def describe(self, record: dict[str, Any], resume: bool = False) -> None:
        """Write ``experiment.json`` (``record`` and the library versions); every sub-run
        ``train_run`` then trains or loads adds its resolved settings under ``"runs"``. A
        resumed experiment keeps the file it has (``check_same_experiment`` compared it)
        until a sub-run adds to it; then ``versions`` is this process's, and the earlier
        processes' that differ are listed in ``earlier_versions``."""
        saved = _saved_record(self.dir / "experiment.json") if resume else None
        runs = saved.get("runs") if isinstance(saved, dict) else None
        self.record = {**record, "runs": runs if isinstance(runs, dict) else {}}
        if isinstance(saved, dict) and isinstance(saved.get("reused"), dict):
            self.record["reused"] = saved["reused"]  # sub-runs' seeds from a replaced run
        if isinstance(saved, dict):
            # ``versions`` is the last process's; each earlier process whose versions (or
            # source) differ is kept, so a run resumed across versions says so
            earlier = [v for v in saved.get("earlier_versions", []) if isinstance(v, dict)]
            last = saved.get("versions")
            if isinstance(last, dict) and last != library_versions() and last not in earlier:
                earlier.append(last)
            if earlier:
                self.record["earlier_versions"] = earlier
        if saved is None:
            self.write_json("experiment.json", self.record, with_versions=True)

    def _add_run(self, name: str, result: TrainResult) -> None:
        if self.record is None:
            return
        entry = {
            "env_id": result.env_id,
            "seeds": [int(s) for s in result.seeds],
            "config": result.config.to_dict(),
        }
        if self.record["runs"].get(name) == entry:
            return  # a resumed sub-run the file already describes
        self.record["runs"][name] = entry
        self.write_json("experiment.json", self.record, with_versions=True)

    def path(self, name: str) -> Path:
        """``dir/name``, its folder made and the path recorded as jaxdqn's (for a writer
        outside this class, such as a saved tabular result)."""
        path = self.dir / name
        path.parent.mkdir(parents=True, exist_ok=True)
        record(self.dir, [name])
        return path

    def write_bytes(self, name: str, data: bytes) -> Path:
        return write_owned(self.dir, name, data)

    def write_text(self, name: str, text: str) -> Path:
        return self.write_bytes(name, text.encode())

    def write_json(self, name: str, obj: Any, with_versions: bool = False) -> Path:
        if with_versions:
            obj = {**obj, "versions": library_versions()}
        return self.write_text(name, json.dumps(obj, indent=2, sort_keys=True, default=str))

    def write_csv(self, name: str, frame) -> Path:
        """A pandas DataFrame as CSV."""
        return self.write_text(name, frame.to_csv(index=False))

    def write_csv_gz(self, name: str, frame) -> Path:
        """A pandas DataFrame as gzip-compressed CSV, the same bytes for the same table (no
        time stamp in the gzip header)."""
        return self.write_bytes(name, gzip.compress(frame.to_csv(index=False).encode(), mtime=0))

    def write_npz(self, name: str, **arrays: np.ndarray) -> Path:
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        return self.write_bytes(name, buffer.getvalue())

    def save_figure(self, figure, name: str) -> Path:
        """A matplotlib figure as PNG (then closed)."""
        return self.write_bytes(name, png_bytes(figure))

    def save_gif(self, frames: Sequence[np.ndarray] | np.ndarray, name: str, fps: int = 10) -> Path:
        """uint8 RGB frames ``[T, H, W, 3]`` as an animated GIF, with a time bar.

        The bar along the bottom edge (two pixel rows, ``(t + 1) / T`` of the width, grey)
        shows how far the episode has run. It also keeps consecutive frames distinct: Pillow
        merges identical frames (an agent that holds still) into one.
        """
        from PIL import Image

        frames = [np.array(f, np.uint8) for f in frames]
        for t, frame in enumerate(frames):
            frame[-2:, : max(1, round(frame.shape[1] * (t + 1) / len(frames)))] = 128
        images = [Image.fromarray(f) for f in frames]
        if not images:
            raise ValueError(f"{name}: no frames")
        buffer = io.BytesIO()
        images[0].save(
            buffer,
            format="GIF",
            save_all=True,
            append_images=images[1:],
            duration=max(1, int(1000 / fps)),
            loop=0,
        )
        return self.write_bytes(name, buffer.getvalue())

    def train_run(self, name: str, train: Callable[[], TrainResult]) -> TrainResult:
        """The sub-run ``runs/<name>``: loaded if a finished copy is there, else trained and saved.

        This is what lets an interrupted experiment resume: finished sub-runs are kept.
        """
        directory = self.dir / "runs" / name
        if (directory / "manifest.json").exists():
            result = TrainResult.load(directory)
            self._add_run(name, result)
            return result
        result = train()
        record(self.dir, [f"runs/{name}/"])
        result.save(directory)
        if self.tensorboard is not None:
            write_tensorboard(result, self.tensorboard_dir() / name)
        self._add_run(name, result)
        return result

    def tensorboard_dir(self) -> Path:
        """This experiment's own TensorBoard folder, ``LOGDIR/<experiment>_<n>`` (the first
        ``n`` not taken, chosen at its first log): experiments sharing a log directory are
        runs of their own in TensorBoard, not one merged run."""
        if self._tensorboard_run is None:
            from jaxdqn.io.tblog import next_run_dir

            name = (self.record or {}).get("experiment", "experiment")
            self._tensorboard_run = next_run_dir(self.tensorboard, prefix=str(name))
        return self._tensorboard_run

    def remove_checkpoint(self, name: str = "checkpoint") -> None:
        """Delete the training checkpoint in ``dir/name`` once its run is saved, keeping any
        file in it that jaxdqn did not write (``io/checkpoint.remove``)."""
        from jaxdqn.io import checkpoint

        checkpoint.remove(self.dir / name)


def png_bytes(figure) -> bytes:
    """A matplotlib figure as PNG bytes, at the experiments' resolution; the figure is closed."""
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    plt.close(figure)
    return buffer.getvalue()


def write_overview(directory: str | Path, text: str) -> Path:
    """Write ``directory/summary.md``, an overview of the experiments in ``directory``'s
    folders. Refused where ``directory`` is one experiment's own directory (its
    ``experiment.json``), and over a ``summary.md`` that is neither recorded as jaxdqn's nor
    an overview of the same title (its first line): that one is a user's file."""
    directory = Path(directory)
    if (directory / "experiment.json").exists():
        raise OutputError(
            f"{directory}: holds one experiment (its experiment.json), whose summary.md an "
            "overview would replace; pass the folder that holds the experiments' directories"
        )
    path = directory / "summary.md"
    if path.is_symlink() or (path.exists() and not path.is_file()):
        raise OutputError(f"{path}: not a regular file; jaxdqn writes no overview over it")
    if path.is_file() and "summary.md" not in owned_paths(directory):
        title = text.split("\n", 1)[0]
        if path.read_bytes().split(b"\n", 1)[0] != title.encode():
            raise OutputError(
                f"{path}: not an overview jaxdqn wrote (its first line is not {title!r}); "
                "move it away first"
            )
    atomic_write(path, text.encode())
    return path


def _saved_record(path: Path) -> dict[str, Any] | None:
    """``experiment.json`` as written, or None if there is none."""
    if not path.is_file():
        return None
    try:
        saved = json.loads(path.read_bytes())
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as error:
        raise OutputError(f"{path}: not valid JSON ({error})") from None
    if not isinstance(saved, dict):
        raise OutputError(f"{path}: not an object")
    return saved


def check_same_experiment(directory: Path, record: dict[str, Any]) -> None:
    """Refuse to resume the experiment in ``directory`` with settings other than those it
    was started with (its ``experiment.json``): finished sub-runs would be mixed with new."""
    saved = _saved_record(Path(directory) / "experiment.json")
    if saved is None:
        return  # interrupted before it described itself: nothing of it is kept
    changed = [k for k in record if saved.get(k) != record[k]]
    if changed:
        differences = ", ".join(
            f"{k}: {saved.get(k)!r} there, {record.get(k)!r} now" for k in changed
        )
        raise OutputError(
            f"--resume {directory}: the interrupted experiment was started with other "
            f"settings ({differences}); resume it with the same ones, or pass --overwrite "
            "to replace it"
        )


def remove_if_untrained(directory: Path) -> None:
    """After a refusal: delete what jaxdqn wrote in ``directory`` unless a sub-run or a
    checkpoint holds finished training (then ``--resume`` keeps it)."""
    owned = owned_paths(Path(directory)) if Path(directory).is_dir() else set()
    trained = any(n.startswith("runs/") for n in owned)
    if trained or (Path(directory) / "checkpoint" / "latest.json").exists():
        return
    remove_owned(Path(directory))


def write_tensorboard(result: TrainResult, log_dir: str | Path) -> Path:
    """Every scalar of ``result`` as TensorBoard logs in ``log_dir`` (``tblog.py``'s names and
    intervals)."""
    from jaxdqn.io.tblog import TensorBoardLog

    log = TensorBoardLog(log_dir, exact=True)
    try:
        log.write_result(result)
    finally:
        log.close()
    return Path(log_dir)
