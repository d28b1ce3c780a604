"""A saved run is read as untrusted input: every array's shape and kind, run.json's numbers
and the environment record are checked by ``load``, which names the file."""

from __future__ import annotations

import hashlib
import io
import json
import shutil

import numpy as np
import pytest

from jaxdqn.envs import record as env_record
from jaxdqn.io import results
from jaxdqn.io.results import TrainResult

SAVED_RUN = "tests/data/run_before_redesign"


@pytest.fixture
def saved(tmp_path):
    directory = tmp_path / "run"
    shutil.copytree(SAVED_RUN, directory)
    return directory


def _rewrite(directory, name, data: bytes) -> None:
    """Replace ``name`` and its digest in the manifest, as a careful forger would."""
    (directory / name).write_bytes(data)
    manifest = json.loads((directory / "manifest.json").read_text())
    manifest[name] = hashlib.sha256(data).hexdigest()
    (directory / "manifest.json").write_text(json.dumps(manifest))


def _with_arrays(directory, **changes) -> None:
    with np.load(directory / "metrics.npz") as npz:
        arrays = {k: npz[k] for k in npz.files} | changes
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    _rewrite(directory, "metrics.npz", buffer.getvalue())


def _with_run(directory, change) -> None:
    run = json.loads((directory / "run.json").read_text())
    change(run)
    _rewrite(directory, "run.json", json.dumps(run).encode())


ARRAYS = {
    "returns as text": ({"episode_returns": np.full((2, 6), "x")}, "episode_returns holds <U1"),
    "returns 1-D": ({"episode_returns": np.zeros(2, np.float32)}, "not 2-dimensional"),
    "end steps cut short": (
        {"episode_end_steps": np.zeros((2, 5), np.int64)},
        r"episode_end_steps has shape \[2, 5\], not \[2, 6\]",
    ),
    "loss of other bins": ({"loss": np.zeros((2, 7))}, r"loss has shape \[2, 7\], not \[2, 300\]"),
    "repeated seeds": ({"seeds": np.array([0, 0])}, "repeat a seed"),
    "diverged as floats": ({"diverged": np.zeros(2)}, "diverged holds float64"),
}


@pytest.mark.parametrize("case", sorted(ARRAYS))
def test_an_array_of_the_wrong_shape_or_kind_is_refused_naming_it(saved, case):
    """R20: only the first dimension of each array was checked."""
    changes, message = ARRAYS[case]
    _with_arrays(saved, **changes)
    with pytest.raises(ValueError, match=message):
        TrainResult.load(saved)


RUN_JSON = {
    "a 400-digit wall time": (lambda run: run.update(wall_time=10**400), "wall_time is an int"),
    "a 400-digit config value": (
        lambda run: run["config"].update(buffer_size=10**400),
        "config.buffer_size is an int",
    ),
    "an env record without id": (
        lambda run: run.update(env={"kind": "jaxdqn", "options": {}}),
        "the env record names no id",
    ),
}


@pytest.mark.parametrize("case", sorted(RUN_JSON))
def test_a_run_json_beyond_what_a_run_holds_is_refused_naming_it(saved, case):
    """R20 (a 400-digit int in run.json was an OverflowError) and R21 (an env record
    without ``id`` a KeyError)."""
    change, message = RUN_JSON[case]
    _with_run(saved, change)
    with pytest.raises(ValueError, match=message) as raised:
        TrainResult.load(saved)
    assert "run.json" in str(raised.value)


@pytest.mark.parametrize(
    ("record", "message"),
    [
        ({"kind": "jaxdqn", "options": {}}, "names no id"),
        ({"kind": "gymnasium", "kwargs": {}}, "names no id"),
        ({"kind": "jaxdqn", "id": "Tank-v0", "options": {"env_id": "Maze-v0"}}, "env_id"),
    ],
)
def test_an_env_record_that_cannot_name_an_environment_is_a_value_error(record, message):
    """R21: an env record without ``id``, or options holding ``env_id``: KeyError and
    TypeError from ``rebuild``."""
    with pytest.raises(ValueError, match=message):
        env_record.rebuild(record, None)


def test_load_reads_the_manifest_once(saved, monkeypatch):
    """R22: ``load`` read the manifest again for every file it lists (4,000 entries: 8 s)."""
    for i in range(20):
        _rewrite(saved, f"extra_{i}.txt", b"x")
    reads = []
    read_json = results._read_json
    monkeypatch.setattr(results, "_read_json", lambda path: reads.append(path) or read_json(path))
    TrainResult.load(saved)
    assert reads == [saved / "manifest.json"]


def test_select_refuses_a_selection_load_would_refuse(saved, tmp_path):
    """R26: ``select(slice(0, 0)).save()`` wrote a run that ``load`` refuses; so would a
    selection that repeats a seed."""
    result = TrainResult.load(saved)
    for rows in (slice(0, 0), np.array([0, 0])):
        with pytest.raises(ValueError, match="select"):
            result.select(rows)
    one = result.select(slice(0, 1)).save(tmp_path / "one")
    assert TrainResult.load(one).num_seeds == 1


def test_concatenate_rejoins_selected_seeds_and_refuses_other_settings(saved):
    """Seeds trained apart join into the run that trained them together: every per-seed array
    and parameter equal (episode padding widened); a seed twice or another config refused."""
    import dataclasses

    import jax

    whole = TrainResult.load(saved)
    parts = [whole.select(np.array([0])), whole.select(np.array([1]))]
    joined = TrainResult.concatenate(parts)
    for name in results._ARRAY_FIELDS:
        np.testing.assert_array_equal(getattr(joined, name), getattr(whole, name), err_msg=name)
    assert jax.tree.structure(joined.params) == jax.tree.structure(whole.params)
    for a, b in zip(jax.tree.leaves(joined.params), jax.tree.leaves(whole.params), strict=True):
        np.testing.assert_array_equal(a, b)
    assert joined.wall_time == pytest.approx(2 * whole.wall_time)
    assert TrainResult.concatenate(parts[::-1]).seeds.tolist() == whole.seeds[::-1].tolist()
    with pytest.raises(ValueError, match="a seed is in two results"):
        TrainResult.concatenate([whole, parts[0]])
    other = dataclasses.replace(
        parts[1], config=dataclasses.replace(whole.config, learning_rate=0.5)
    )
    with pytest.raises(ValueError, match="result 1 differs from result 0 in config"):
        TrainResult.concatenate([parts[0], other])
    grouped = dataclasses.replace(
        parts[1], config=dataclasses.replace(whole.config, seed_group_size=1)
    )  # another seed group: the same bits, so the same setting
    assert TrainResult.concatenate([parts[0], grouped]).config == whole.config


def test_the_versions_name_the_source_that_ran():
    """A saved run's versions name jaxdqn's source: its digest, and in a git checkout the
    commit it is imported from, so a result can be traced to the code that made it."""
    import subprocess
    from pathlib import Path

    from jaxdqn.deps import source_digest

    versions = results.library_versions()
    assert versions["jaxdqn_source"] == source_digest()
    package = Path(results.__file__).resolve().parents[1]
    tracked = subprocess.run(
        ["git", "-C", str(package), "ls-files", "--error-unmatch", "__init__.py"],
        capture_output=True,
    )
    if tracked.returncode != 0:
        assert "jaxdqn_commit" not in versions
        return
    head = subprocess.run(
        ["git", "-C", str(package), "rev-parse", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    assert versions["jaxdqn_commit"] in (head, head + "+modified")
