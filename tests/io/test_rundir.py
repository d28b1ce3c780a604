"""Output directories are the user's: jaxdqn replaces and deletes only what it wrote."""

from __future__ import annotations

import json
import os
import stat

import numpy as np
import pytest

from cli_args import TINY
from jaxdqn import TrainResult
from jaxdqn.cli import main
from jaxdqn.io import checkpoint as ckpt
from jaxdqn.io import rundir
from jaxdqn.io.rundir import (
    DirectoryLock,
    OutputError,
    atomic_write,
    foreign_entries,
    is_interrupted_write,
    prepare_output,
    remove_owned,
    staging_path,
    write_owned,
)


def _finished_run(directory):
    """A directory that looks to jaxdqn like one of its finished runs (no training)."""
    write_owned(directory, "run.json", b"{}")
    write_owned(directory, "manifest.json", b"{}")
    return directory


def test_overwrite_refuses_a_directory_with_a_foreign_file_and_keeps_it(
    tmp_path, monkeypatch, capsys
):
    notes = tmp_path / "notes.txt"
    notes.write_text("x")
    monkeypatch.chdir(tmp_path)
    argv = ["train", "--total-timesteps", "1000", "--seeds", "2", "--out", ".", "--overwrite"]
    assert main(argv) == 2
    assert notes.read_text() == "x"
    err = capsys.readouterr().err
    assert "notes.txt" in err and "not written by jaxdqn" in err


def test_overwrite_refuses_a_jaxdqn_run_holding_a_user_file(tmp_path):
    run = _finished_run(tmp_path / "run")
    (run / "mine.txt").write_text("keep")
    with pytest.raises(OutputError, match=r"mine\.txt"):
        prepare_output(run, overwrite=True, resume=False, finished="manifest.json")
    assert (run / "mine.txt").read_text() == "keep"


def test_experiment_overwrite_refuses_a_foreign_directory(tmp_path, capsys):
    out = tmp_path / "exp"
    out.mkdir()
    (out / "data.csv").write_text("1,2")
    assert main(["experiment", "tank", "--scale", "tiny", "--out", str(out), "--overwrite"]) == 2
    assert (out / "data.csv").read_text() == "1,2"
    assert "data.csv" in capsys.readouterr().err


def test_a_failed_replacement_leaves_the_old_run_intact(tmp_path, monkeypatch, capsys):
    import jaxdqn

    run = _finished_run(tmp_path / "run")
    before = {p.name: p.read_bytes() for p in run.iterdir()}

    def fails(*args, **kwargs):
        raise ValueError("the new run failed")

    monkeypatch.setattr(jaxdqn, "train", fails)
    assert main(["train", "--out", str(run), "--overwrite", *TINY]) == 2
    assert "the new run failed" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in run.iterdir() if p.name != ".jaxdqn.lock"} == before
    assert not staging_path(run).exists()


def test_overwrite_swaps_the_new_run_in_after_it_finished(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "--seeds", "2", "--out", str(run), *TINY]) == 0
    first = TrainResult.load(run)
    assert main(["train", "--seeds", "2", "--out", str(run), "--overwrite", *TINY[:-1]]) == 0
    np.testing.assert_array_equal(TrainResult.load(run).episode_returns, first.episode_returns)
    assert not staging_path(run).exists()
    assert not (run.parent / f".{run.name}.jaxdqn-old").exists()
    assert foreign_entries(run) == []
    # Files respect the umask (0644 under 022), not mkstemp's 0600.
    mode = stat.S_IMODE(os.stat(run / "summary.md").st_mode)
    assert mode == 0o666 & ~_umask()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_a_foreign_checkpoint_folder_is_not_an_interrupted_run(tmp_path, capsys):
    out = tmp_path / "out"
    (out / "checkpoint").mkdir(parents=True)
    (out / "checkpoint" / "mine.bin").write_bytes(b"1")
    for flags in ([], ["--resume"], ["--overwrite"]):
        assert main(["train", "--out", str(out), *flags, *TINY]) == 2
        assert "not written by jaxdqn" in capsys.readouterr().err
    assert (out / "checkpoint" / "mine.bin").read_bytes() == b"1"


def test_resume_refuses_a_checkpoint_folder_without_latest_json(tmp_path):
    (tmp_path / "mine.bin").write_bytes(b"1")
    with pytest.raises(ValueError, match=r"no latest\.json"):
        ckpt.restore(tmp_path, ckpt.RunIdentity(None, "Tank-v0", [0]), None, max_step=10)


@pytest.mark.parametrize(
    ("latest", "message"),
    [
        ({"step": 10**12, "checkpoint": f"step_{10**12:012d}"}, "not within the run"),
        ({"step": 5, "checkpoint": "../../other"}, "not the folder of step 5"),
        ({"step": "5", "checkpoint": "step_000000000005"}, "not within the run"),
        ([1, 2], "not a checkpoint record"),
    ],
)
def test_a_tampered_latest_json_is_refused(tmp_path, latest, message):
    (tmp_path / "latest.json").write_text(json.dumps(latest))
    with pytest.raises(ValueError, match=message):
        ckpt.restore(tmp_path, ckpt.RunIdentity(None, "Tank-v0", [0]), None, max_step=100)


def test_a_checkpoint_of_another_state_layout_is_refused_naming_the_array(tmp_path):
    """A checkpoint whose arrays have other shapes than the run's state (one written by a
    jaxdqn with another buffer layout, say) is a ValueError naming the array, not a
    failure later in the run."""
    import jax

    from jaxdqn import DQNConfig

    config = DQNConfig(total_timesteps=100)
    state = {"buffer": {"obs": np.zeros((4, 1, 3), np.float32)}, "step": np.ones(2, np.int32)}
    identity = ckpt.RunIdentity(config, "Tank-v0", np.array([0]))
    ckpt.save(tmp_path, state, 5, {}, identity)
    now = {"buffer": {"obs": jax.ShapeDtypeStruct((4, 3), np.float32)}, "step": state["step"]}
    with pytest.raises(ValueError, match=r"state\['buffer'\]\['obs'\] is float32\[4, 1, 3\]"):
        ckpt.restore(tmp_path, identity, now, max_step=100)
    same = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), state)
    restored, step, _ = ckpt.restore(tmp_path, identity, same, 100)
    assert step == 5 and restored["buffer"]["obs"].shape == (4, 1, 3)


def test_checkpoint_remove_keeps_files_it_did_not_write(tmp_path):
    (tmp_path / "step_000000000001").mkdir()
    (tmp_path / "latest.json").write_text("{}")
    (tmp_path / "step_mine").mkdir()
    ckpt.remove(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["step_mine"]


def test_checkpoint_remove_deletes_the_temporary_of_a_save_killed_before_its_rename(tmp_path):
    """A SIGKILL inside ``atomic_write`` of ``latest.json`` leaves ``.latest.json.<8>.tmp``;
    the finished run's ``remove`` must take it, or the checkpoint folder stays
    (tests/cli/test_sigkill_resume.py found one under load)."""
    (tmp_path / "step_000000000250").mkdir()
    (tmp_path / "latest.json").write_text("{}")
    (tmp_path / ".latest.json.2uojk1pz.tmp").write_text("{")
    ckpt.remove(tmp_path)
    assert not tmp_path.exists()


def test_an_interrupted_write_is_known_by_the_name_atomic_write_gives_it(tmp_path, monkeypatch):
    """The temporary file a kill leaves inside ``atomic_write`` is skipped as jaxdqn's own;
    a user's file that merely ends in ``.tmp`` is not."""
    temporaries = []

    def killed(source, destination):
        temporaries.append(os.path.basename(source))
        raise KeyboardInterrupt

    monkeypatch.setattr(rundir.os, "replace", killed)
    with pytest.raises(KeyboardInterrupt):
        atomic_write(tmp_path / "results.json", b"{}")
    monkeypatch.undo()
    (name,) = temporaries
    assert is_interrupted_write(name) and is_interrupted_write(name, "results.json")
    assert not is_interrupted_write(name, "latest.json")
    _finished_run(tmp_path)
    (tmp_path / name).write_text("{")  # what the kill left (atomic_write removed its own)
    (tmp_path / ".notes.tmp").write_text("mine")
    assert foreign_entries(tmp_path) == [".notes.tmp"]


def test_removing_a_run_takes_the_temporary_files_a_kill_left(tmp_path):
    """A run killed inside ``atomic_write`` leaves ``.NAME.<8>.tmp``; deleting the run (an
    overwrite's old copy, a failed replacement) must take it, or the folder stays."""
    run = tmp_path / "run"
    _finished_run(run)
    write_owned(run, "plots/curve.png", b"png")
    (run / ".results.json.abcd1234.tmp").write_text("{")
    (run / "plots" / ".curve.png.x1y2z3w4.tmp").write_text("p")
    assert remove_owned(run) == []
    assert not run.exists()


def test_a_second_writer_is_refused_naming_the_holder(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    lock = DirectoryLock(out)
    lock.acquire()
    try:
        with pytest.raises(OutputError, match=f"PID {os.getpid()}"):
            prepare_output(out, overwrite=False, resume=False, finished="manifest.json")
    finally:
        lock.release()
    prepare_output(out, overwrite=False, resume=False, finished="manifest.json").release()


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        ({"overwrite": False, "resume": False}, "--overwrite"),
        ({"overwrite": False, "resume": True}, "nothing to resume"),
        ({"overwrite": True, "resume": True}, "no interrupted replacement"),
    ],
)
def test_a_finished_run_needs_overwrite(tmp_path, flags, message):
    run = _finished_run(tmp_path / "run")
    with pytest.raises(OutputError, match=message):
        prepare_output(run, finished="manifest.json", **flags)


def test_out_that_is_a_file_or_inside_one_is_refused(tmp_path):
    afile = tmp_path / "file"
    afile.write_text("x")
    for out in (afile, afile / "run"):
        with pytest.raises(OutputError, match="file"):
            prepare_output(out, overwrite=False, resume=False, finished="manifest.json")
    assert afile.read_text() == "x"


def test_remove_owned_deletes_only_recorded_paths(tmp_path):
    write_owned(tmp_path, "a.txt", b"a")
    write_owned(tmp_path, "sub/b.txt", b"b")
    (tmp_path / "sub" / "user.txt").write_text("u")
    (tmp_path / "empty_user_folder").mkdir()
    assert remove_owned(tmp_path) == ["sub/user.txt"]
    assert sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*")) == [
        "empty_user_folder",
        "sub",
        "sub/user.txt",
    ]
