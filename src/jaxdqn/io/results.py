"""``TrainResult``: what a run returns, and its directory format.

A saved run is a directory of files that load without executing code (no pickle):

- ``run.json``: environment id, seeds, the resolved ``DQNConfig``, wall time, format version;
- ``versions.json``: Python, jax, flax, optax, gymnasium and jaxdqn versions, and jaxdqn's
  source digest and git commit (``library_versions``);
- ``metrics.npz``: every per-seed array (``numpy.load(..., allow_pickle=False)``);
- ``params.msgpack``: the final network parameters of every seed (flax's msgpack);
- ``manifest.json``: the SHA-256 of each file above, written last.

Every file is written to a temporary name and renamed into place, so a crash never leaves a
half-written file; ``load`` checks the manifest and names the file that is missing,
truncated or changed.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import io
import json
import os
import platform
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from jaxdqn.config import DQNConfig
from jaxdqn.deps import source_commit, source_digest
from jaxdqn.io.rundir import atomic_write, record

FORMAT_VERSION = 1
_ARRAY_FIELDS = (
    "seeds",
    "episode_returns",
    "episode_lengths",
    "episode_end_steps",
    "log_steps",
    "loss",
    "q_mean",
    "epsilon",
    "eval_steps",
    "eval_episode_returns",
    "diverged",
    "diverged_step",
)


@dataclasses.dataclass
class TrainResult:
    """Per-seed results; every array has a leading seed axis ``[S, ...]``.

    Episode arrays are padded with ``nan`` (returns) or ``-1`` (lengths, steps) after each
    seed's last finished episode; ``episode_counts`` says how many are real.
    """

    env_id: str
    config: DQNConfig
    seeds: np.ndarray  # [S]
    episode_returns: np.ndarray  # [S, max_episodes]
    episode_lengths: np.ndarray  # [S, max_episodes]
    episode_end_steps: np.ndarray  # [S, max_episodes] env step at which each episode ended
    log_steps: np.ndarray  # [B] env step at the end of each log bin
    loss: np.ndarray  # [S, B]
    q_mean: np.ndarray  # [S, B]
    epsilon: np.ndarray  # [S, B]
    eval_steps: np.ndarray  # [E]
    eval_episode_returns: np.ndarray  # [S, E, eval_episodes]
    diverged: np.ndarray  # [S] bool
    diverged_step: np.ndarray  # [S] env step of the first non-finite update, -1 if none
    params: Any  # pytree, leaves [S, ...]
    hyperparams: dict[str, np.ndarray]  # sweepable values per seed, [S]
    wall_time: float = float("nan")
    # The environment trained on (``envs/record.py``): its record, its parameters as a state
    # dict of arrays, and (in memory only, never saved) the object itself.
    env: dict[str, Any] | None = None
    env_params: Any = None
    env_object: Any = dataclasses.field(default=None, repr=False, compare=False)

    @property
    def num_seeds(self) -> int:
        return len(self.seeds)

    def __repr__(self) -> str:
        recent = [
            np.nanmean(row[max(0, count - 10) : count]) if count else np.nan
            for row, count in zip(self.episode_returns, self.episode_counts, strict=True)
        ]
        median = float(np.nanmedian(recent)) if np.isfinite(recent).any() else float("nan")
        return (
            f"TrainResult(env={self.env_id!r}, seeds={self.num_seeds}, "
            f"steps={self.config.total_timesteps:,}, median return of the last 10 episodes="
            f"{median:.2f}, diverged={int(np.sum(self.diverged))})"
        )

    @property
    def eval_returns(self) -> np.ndarray:
        """Mean greedy return of each in-loop evaluation, ``[S, E]``."""
        if self.eval_episode_returns.size == 0:
            return np.zeros((self.num_seeds, 0), np.float32)
        return self.eval_episode_returns.mean(axis=-1)

    @property
    def episode_counts(self) -> np.ndarray:
        return np.sum(self.episode_lengths >= 0, axis=1)

    def select(self, rows: Any, config: DQNConfig | None = None) -> TrainResult:
        """The result restricted to seed rows ``rows`` (a slice, mask or index array)."""
        import jax

        changes = {
            name: np.asarray(getattr(self, name))[rows]
            for name in _ARRAY_FIELDS
            if name not in _SHARED_ARRAYS
        }
        chosen = np.atleast_1d(changes["seeds"])
        if chosen.ndim != 1 or not chosen.size:
            raise ValueError(f"select({rows!r}): selects no seed; a result holds at least one")
        if np.unique(chosen).size != chosen.size:
            raise ValueError(f"select({rows!r}): selects a seed twice; each seed is one row")
        changes["log_steps"] = self.log_steps
        changes["eval_steps"] = self.eval_steps
        changes["params"] = jax.tree.map(lambda x: np.asarray(x)[rows], self.params)
        changes["hyperparams"] = {k: np.asarray(v)[rows] for k, v in self.hyperparams.items()}
        out = dataclasses.replace(self, **changes)
        # Trim episode padding that only the dropped seeds needed.
        width = int(out.episode_counts.max(initial=0))
        for name in ("episode_returns", "episode_lengths", "episode_end_steps"):
            setattr(out, name, getattr(out, name)[:, :width])
        if config is not None:
            out.config = config
        return out

    @classmethod
    def concatenate(cls, parts: list[TrainResult]) -> TrainResult:
        """One result holding the seed rows of ``parts`` in order: more seeds for a finished
        run, trained apart (a seed's bits do not depend on its batch or device count).

        The parts must be runs of one setting: the same environment record and parameters,
        the same ``DQNConfig`` but for the seed group (which does not change a seed's bits;
        the first part's is kept), the same log and evaluation steps, the same sweepable
        fields, no seed twice; anything else is refused naming what differs. ``wall_time`` is the
        parts' sum (the training time that produced these seeds; ``nan`` if one is unknown).
        """
        import jax

        if not parts:
            raise ValueError("concatenate: no results given")
        first = parts[0]
        for i, part in enumerate(parts[1:], start=1):
            differs = [
                name
                for name, same in (
                    ("env_id", part.env_id == first.env_id),
                    ("config", _setting(part.config) == _setting(first.config)),
                    ("env", part.env == first.env),
                    ("env_params", trees_equal(part.env_params, first.env_params)),
                    ("log_steps", np.array_equal(part.log_steps, first.log_steps)),
                    ("eval_steps", np.array_equal(part.eval_steps, first.eval_steps)),
                    ("hyperparams", sorted(part.hyperparams) == sorted(first.hyperparams)),
                    ("params", _same_structure(part.params, first.params)),
                )
                if not same
            ]
            if differs:
                raise ValueError(
                    f"concatenate: result {i} differs from result 0 in {', '.join(differs)}; "
                    "only runs of one setting are joined"
                )
        seeds = np.concatenate([np.asarray(p.seeds) for p in parts])
        if np.unique(seeds).size != seeds.size:
            raise ValueError(f"concatenate: a seed is in two results (seeds {seeds.tolist()})")
        width = max(p.episode_returns.shape[1] for p in parts)
        changes = {}
        for name in _ARRAY_FIELDS:
            if name in _SHARED_ARRAYS:
                continue
            rows = [np.asarray(getattr(p, name)) for p in parts]
            if name in _EPISODE_PADDING:
                rows = [_pad_columns(r, width, _EPISODE_PADDING[name]) for r in rows]
            changes[name] = np.concatenate(rows)
        changes["params"] = jax.tree.map(
            lambda *leaves: np.concatenate([np.asarray(x) for x in leaves]),
            *[p.params for p in parts],
        )
        changes["hyperparams"] = {
            k: np.concatenate([np.asarray(p.hyperparams[k]) for p in parts])
            for k in first.hyperparams
        }
        changes["wall_time"] = float(sum(p.wall_time for p in parts))
        return dataclasses.replace(first, **changes)

    # -- saving and loading --------------------------------------------------------------

    def save(
        self, directory: str | os.PathLike, extra_files: dict[str, bytes] | None = None
    ) -> Path:
        """Write the run into ``directory``; ``extra_files`` (name -> bytes, such as the CLI's
        tables) are written beside it and covered by the manifest too."""
        from flax import serialization

        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        run = {
            "format_version": FORMAT_VERSION,
            "env_id": self.env_id,
            "config": self.config.to_dict(),
            "wall_time": self.wall_time,
            "hyperparams": sorted(self.hyperparams),
            "env": self.env,
        }
        arrays = {name: np.asarray(getattr(self, name)) for name in _ARRAY_FIELDS}
        arrays |= {f"hyper_{k}": np.asarray(v) for k, v in self.hyperparams.items()}
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        files = {
            "run.json": json.dumps(run, indent=2, sort_keys=True).encode(),
            "versions.json": json.dumps(library_versions(), indent=2, sort_keys=True).encode(),
            "metrics.npz": buffer.getvalue(),
            "params.msgpack": serialization.msgpack_serialize(_to_numpy(self.params)),
        }
        if self.env_params is not None:
            files["env_params.msgpack"] = serialization.msgpack_serialize(
                _to_numpy(self.env_params)
            )
        for name in extra_files or {}:
            if name in files or name == "manifest.json" or "/" in name:
                raise ValueError(f"extra_files: {name!r} is not a free file name of a run")
        files |= dict(extra_files or {})
        record(directory, [*files, "manifest.json"])
        for name, data in files.items():
            atomic_write(directory / name, data)
        manifest = {name: hashlib.sha256(data).hexdigest() for name, data in files.items()}
        atomic_write(directory / "manifest.json", json.dumps(manifest, indent=2).encode())
        return directory

    @classmethod
    def load(cls, directory: str | os.PathLike) -> TrainResult:
        from flax import serialization

        directory = Path(directory)
        manifest_path = directory / "manifest.json"
        if manifest_path.is_symlink():
            raise ValueError(f"{manifest_path}: is a link; a saved run's manifest is a file")
        manifest = _read_json(manifest_path)
        if not isinstance(manifest, dict) or not all(isinstance(v, str) for v in manifest.values()):
            raise ValueError(f"{manifest_path}: not a manifest (an object of SHA-256 digests)")
        unsafe = [n for n in manifest if Path(n).is_absolute() or ".." in Path(n).parts]
        if unsafe:
            raise ValueError(f"{manifest_path}: lists paths outside the run: {unsafe[:3]}")
        contents: dict[str, bytes] = {}
        for name in ("run.json", "versions.json", "metrics.npz", "params.msgpack"):
            path = directory / name
            if name not in manifest:
                raise ValueError(f"{manifest_path}: lists no {name}; not a jaxdqn result")
            if path.is_symlink() or not path.is_file():
                raise ValueError(f"{path}: missing")
            data = path.read_bytes()
            if hashlib.sha256(data).hexdigest() != manifest[name]:
                raise ValueError(
                    f"{path}: truncated or modified (SHA-256 differs from the manifest)"
                )
            contents[name] = data
        for name in sorted(set(manifest) - set(contents)):  # every other file it lists
            _verified(directory, manifest, name)
        run = _checked_run(
            directory / "run.json", _parse_json(directory / "run.json", contents["run.json"])
        )
        if run.get("format_version") != FORMAT_VERSION:
            raise ValueError(
                f"{directory / 'run.json'}: format_version {run.get('format_version')!r}, "
                f"expected {FORMAT_VERSION}"
            )
        _check_npz_sizes(directory / "metrics.npz", contents["metrics.npz"])
        try:
            with np.load(io.BytesIO(contents["metrics.npz"]), allow_pickle=False) as npz:
                arrays = {k: npz[k] for k in npz.files}
        except Exception as error:
            raise ValueError(f"{directory / 'metrics.npz'}: unreadable ({error})") from error
        try:
            params = serialization.msgpack_restore(contents["params.msgpack"])
        except Exception as error:
            raise ValueError(f"{directory / 'params.msgpack'}: unreadable ({error})") from error
        env_params = None
        if "env_params.msgpack" in manifest:
            data = _verified(directory, manifest, "env_params.msgpack")
            try:
                env_params = serialization.msgpack_restore(data)
            except Exception as error:
                raise ValueError(
                    f"{directory / 'env_params.msgpack'}: unreadable ({error})"
                ) from error
        env = run.get("env")
        if env is not None and not isinstance(env, dict):
            raise ValueError(f"{directory / 'run.json'}: env {env!r} is not a record")
        if env is not None and env.get("kind") != "object" and not isinstance(env.get("id"), str):
            raise ValueError(f"{directory / 'run.json'}: the env record names no id")
        _check_arrays(directory / "metrics.npz", arrays, run.get("hyperparams", []), params)
        try:
            config = DQNConfig.from_dict(run["config"])
        except (TypeError, ValueError) as error:
            raise ValueError(f"{directory / 'run.json'}: config: {error}") from None
        return cls(
            env_id=run["env_id"],
            config=config,
            params=params,
            hyperparams={k: arrays[f"hyper_{k}"] for k in run.get("hyperparams", [])},
            wall_time=float(run.get("wall_time", float("nan"))),
            env=env,
            env_params=env_params,
            **{name: arrays[name] for name in _ARRAY_FIELDS},
        )


def verified_file(directory: str | os.PathLike, name: str) -> bytes:
    """The bytes of ``directory/name`` if the run's manifest covers it and its SHA-256 matches
    (a link is refused: it could point anywhere)."""
    directory = Path(directory)
    return _verified(directory, _read_json(directory / "manifest.json"), name)


def _verified(directory: Path, manifest: Any, name: str) -> bytes:
    """``verified_file`` against a manifest already read (``load`` reads it once)."""
    if not isinstance(manifest, dict) or name not in manifest:
        raise ValueError(f"{directory / 'manifest.json'}: does not cover {name}")
    path = directory / name
    if path.is_symlink() or not path.is_file():
        raise ValueError(f"{path}: missing or not a regular file")
    data = path.read_bytes()
    if hashlib.sha256(data).hexdigest() != manifest[name]:
        raise ValueError(f"{path}: truncated or modified (SHA-256 differs from the manifest)")
    return data


def _to_numpy(tree: Any) -> Any:
    import jax

    return jax.tree.map(np.asarray, tree)


def _check_npz_sizes(path: Path, data: bytes) -> None:
    """jaxdqn writes its ``.npz`` files uncompressed: a member that would unpack to more bytes
    than the whole file holds (a zip bomb) is refused before anything is allocated."""
    import zipfile

    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            members = archive.infolist()
    except zipfile.BadZipFile as error:
        raise ValueError(f"{path}: unreadable ({error})") from error
    for member in members:
        if member.file_size > len(data):
            raise ValueError(
                f"{path}: {member.filename} would unpack to {member.file_size:,} bytes, more "
                f"than the file's {len(data):,}: not an array file jaxdqn wrote"
            )


def check_saved_run(directory: str | os.PathLike) -> None:
    """That ``directory`` holds a jaxdqn run, from its manifest and ``run.json`` alone (no
    array is read): what ``jaxdqn show`` needs before it prints the summary."""
    directory = Path(directory)
    run = _checked_run(
        directory / "run.json",
        _parse_json(directory / "run.json", verified_file(directory, "run.json")),
    )
    if run.get("format_version") != FORMAT_VERSION:
        raise ValueError(
            f"{directory / 'run.json'}: format_version {run.get('format_version')!r}, "
            f"expected {FORMAT_VERSION}"
        )


def _checked_run(path: Path, run: Any) -> dict[str, Any]:
    """``run.json`` as untrusted input: every field ``load`` reads has the type it needs."""
    if not isinstance(run, dict):
        raise ValueError(f"{path}: not an object")
    for key, kind in (("env_id", str), ("config", dict)):
        if not isinstance(run.get(key), kind):
            raise ValueError(f"{path}: {key} is {run.get(key)!r}, not a {kind.__name__}")
    hyper = run.get("hyperparams", [])
    if not isinstance(hyper, list) or not all(isinstance(k, str) for k in hyper):
        raise ValueError(f"{path}: hyperparams is {hyper!r}, not a list of names")
    wall = run.get("wall_time", 0.0)
    if isinstance(wall, bool) or not isinstance(wall, int | float):
        raise ValueError(f"{path}: wall_time is {wall!r}, not a number")
    try:
        huge = _huge_int(run)
    except RecursionError:
        raise ValueError(f"{path}: nested too deeply to be a jaxdqn file") from None
    if huge is not None:
        raise ValueError(f"{path}: {huge} is an int beyond 64 bits, which no run holds")
    return run


def _huge_int(value: Any, where: str = "") -> str | None:
    """The key path of the first int in ``value`` beyond 64 bits (a float of it overflows)."""
    if isinstance(value, int) and not isinstance(value, bool):
        return (where or "a value") if abs(value) >= 2**63 else None
    if isinstance(value, dict):
        items = list(value.items())
    else:
        items = list(enumerate(value)) if isinstance(value, list) else []
    for key, item in items:
        found = _huge_int(item, f"{where}.{key}" if where else str(key))
        if found is not None:
            return found
    return None


# Arrays that are not per seed: the step of each log bin and of each evaluation.
_SHARED_ARRAYS = ("log_steps", "eval_steps")
# The dimensions of the arrays whose sizes the others must match.
_REFERENCE_NDIM = {"episode_returns": 2, "log_steps": 1, "eval_steps": 1, "eval_episode_returns": 3}
# numpy's dtype kinds each array may hold (any other: numbers of any kind).
_ARRAY_KINDS = {
    "log_steps": "iu",
    "eval_steps": "iu",
    "episode_lengths": "iu",
    "episode_end_steps": "iu",
    "diverged_step": "iu",
    "episode_returns": "f",
    "loss": "f",
    "q_mean": "f",
    "epsilon": "f",
    "eval_episode_returns": "f",
    "diverged": "b",
}
_KIND_NAMES = {"iu": "ints", "f": "floats", "b": "booleans", "biuf": "numbers"}


def _check_arrays(path: Path, arrays: dict, hyper: list[str], params: Any) -> None:
    """Every array has the shape and kind of number the run's others give it (one row per
    seed; as many columns as episodes, log bins or evaluations), and the seeds are distinct
    ints a run can have: refused naming the file, before anything uses them."""
    import jax

    missing = [n for n in _ARRAY_FIELDS if n not in arrays]
    missing += [f"hyper_{k}" for k in hyper if f"hyper_{k}" not in arrays]
    if missing:
        raise ValueError(f"{path}: lacks {', '.join(missing)}")
    seeds = arrays["seeds"]
    if seeds.ndim != 1 or seeds.dtype.kind not in "iu" or not seeds.size:
        raise ValueError(f"{path}: seeds {seeds.dtype}{list(seeds.shape)} is not a list of ints")
    if seeds.min() < 0 or seeds.max() >= 2**31:
        raise ValueError(f"{path}: seeds must lie in [0, 2**31), got {seeds.min()}..{seeds.max()}")
    if np.unique(seeds).size != seeds.size:
        raise ValueError(f"{path}: seeds repeat a seed ({seeds.tolist()[:10]}); each is one row")
    per_seed = [n for n in _ARRAY_FIELDS if n not in _SHARED_ARRAYS] + [f"hyper_{k}" for k in hyper]
    for name in per_seed:
        if arrays[name].ndim < 1 or arrays[name].shape[0] != seeds.size:
            raise ValueError(
                f"{path}: {name} has shape {list(arrays[name].shape)}, not one row per seed "
                f"({seeds.size})"
            )
    for name, ndim in _REFERENCE_NDIM.items():  # the arrays the other shapes are read from
        if arrays[name].ndim != ndim:
            raise ValueError(
                f"{path}: {name} has shape {list(arrays[name].shape)}, not {ndim}-dimensional"
            )
    s, m = arrays["episode_returns"].shape
    b, e = arrays["log_steps"].size, arrays["eval_steps"].size
    k = arrays["eval_episode_returns"].shape[2]
    shapes = {
        "log_steps": (b,),
        "eval_steps": (e,),
        "episode_returns": (s, m),
        "episode_lengths": (s, m),
        "episode_end_steps": (s, m),
        "loss": (s, b),
        "q_mean": (s, b),
        "epsilon": (s, b),
        "eval_episode_returns": (s, e, k),
        "diverged": (s,),
        "diverged_step": (s,),
    } | {f"hyper_{h}": (s,) for h in hyper}
    for name, shape in shapes.items():
        array = arrays[name]
        if array.shape != shape:
            raise ValueError(f"{path}: {name} has shape {list(array.shape)}, not {list(shape)}")
        kinds = _ARRAY_KINDS.get(name, "biuf")
        if array.dtype.kind not in kinds:
            raise ValueError(f"{path}: {name} holds {array.dtype}, not {_KIND_NAMES[kinds]}")
    for leaf in jax.tree.leaves(params):
        if np.ndim(leaf) < 1 or np.shape(leaf)[0] != seeds.size:
            raise ValueError(
                f"{path.parent / 'params.msgpack'}: a parameter of shape {list(np.shape(leaf))} "
                f"has no row per seed ({seeds.size})"
            )


def _read_json(path: Path) -> Any:
    if not path.is_file():
        raise ValueError(f"{path}: missing; not a saved jaxdqn run")
    return _parse_json(path, path.read_bytes())


def _parse_json(path: Path, data: bytes) -> Any:
    try:
        return json.loads(data)
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ValueError(f"{path}: not valid JSON ({error})") from error
    except RecursionError:
        raise ValueError(f"{path}: nested too deeply to be a jaxdqn file") from None


def library_versions() -> dict[str, str]:
    """The versions a saved run records: Python, the platform, the CPU, the libraries, and
    jaxdqn's source itself (``jaxdqn_source``: the digest the program store keys on, which
    tells two checkouts of one version apart; ``jaxdqn_commit``: the git commit where jaxdqn
    is imported from a checkout, with ``+modified`` where its files differ from that
    commit)."""
    versions = {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu": cpu_name(),
    }
    for package in ("jaxdqn", "jax", "jaxlib", "flax", "optax", "chex", "gymnasium", "numpy"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = "not installed"
    versions["jaxdqn_source"] = source_digest()
    commit = source_commit()
    if commit is not None:
        versions["jaxdqn_commit"] = commit
    return versions


@functools.cache
def cpu_name() -> str:
    """The CPU's model name (``/proc/cpuinfo`` where there is one): results promised equal
    bit for bit on one machine may differ in the last bits on another CPU."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _setting(config: DQNConfig) -> dict[str, Any]:
    """What ``concatenate`` compares of two configs: all but the seed group."""
    return {k: v for k, v in config.to_dict().items() if k != "seed_group_size"}


# The value that pads each episode array after a seed's last finished episode.
_EPISODE_PADDING = {
    "episode_returns": np.nan,
    "episode_lengths": -1,
    "episode_end_steps": -1,
}


def _pad_columns(array: np.ndarray, width: int, value: Any) -> np.ndarray:
    """``array`` ``[S, m]`` widened to ``[S, width]`` with ``value``."""
    extra = width - array.shape[1]
    if not extra:
        return array
    return np.concatenate([array, np.full((array.shape[0], extra), value, array.dtype)], axis=1)


def _same_structure(a: Any, b: Any) -> bool:
    """Whether two parameter trees have one structure and each leaf one shape past the seeds."""
    import jax

    leaves_a, tree_a = jax.tree.flatten(a)
    leaves_b, tree_b = jax.tree.flatten(b)
    return tree_a == tree_b and all(
        np.shape(x)[1:] == np.shape(y)[1:] and np.asarray(x).dtype == np.asarray(y).dtype
        for x, y in zip(leaves_a, leaves_b, strict=True)
    )


def same_bits(a: TrainResult, b: TrainResult) -> bool:
    """Whether two results hold the same seeds with the same bits: every per-seed array
    (``nan`` equal to ``nan``) and every parameter; wall time and settings not compared."""
    if a.seeds.tolist() != b.seeds.tolist():
        return False
    for name in _ARRAY_FIELDS:
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        if x.shape != y.shape or not np.array_equal(x, y, equal_nan=x.dtype.kind == "f"):
            return False
    return trees_equal(a.params, b.params)


def trees_equal(a: Any, b: Any) -> bool:
    """Whether two trees of arrays (or ``None``) are equal leaf for leaf."""
    import jax

    if a is None or b is None:
        return a is None and b is None
    leaves_a, tree_a = jax.tree.flatten(a)
    leaves_b, tree_b = jax.tree.flatten(b)
    return tree_a == tree_b and all(
        np.array_equal(np.asarray(x), np.asarray(y), equal_nan=np.asarray(x).dtype.kind == "f")
        for x, y in zip(leaves_a, leaves_b, strict=True)
    )
