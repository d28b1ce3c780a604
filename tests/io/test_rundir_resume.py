"""What ``prepare_output`` lets a command continue, and what it refuses before any work."""

from __future__ import annotations

import json

import pytest

from jaxdqn.cli import main
from jaxdqn.io.rundir import OutputError, prepare_output, record, write_owned


def _snapshot(directory):
    return {
        p.relative_to(directory).as_posix(): p.read_bytes() if p.is_file() else None
        for p in sorted(directory.rglob("*"))
    }


def _finished_experiment(directory):
    write_owned(directory, "experiment.json", json.dumps({"experiment": "tank"}).encode())
    write_owned(directory, "summary.md", b"# the tank experiment\n")
    return directory


def _interrupted_run(directory):
    """A train run killed after its first checkpoint (what jaxdqn records of one)."""
    (directory / "checkpoint").mkdir(parents=True)
    record(directory, ["checkpoint/"])
    (directory / "checkpoint" / "latest.json").write_text("{}")
    return directory


@pytest.mark.parametrize("flags", [[], ["--resume"]])
def test_train_into_an_experiment_is_refused_naming_what_it_holds(tmp_path, flags, capsys):
    """R2: a finished experiment was called an interrupted run, and --resume replaced its
    summary.md with a Tank run's."""
    out = _finished_experiment(tmp_path / "exp")
    before = _snapshot(out)
    assert main(["train", "--out", str(out), "--quiet", *flags]) == 2
    assert "holds a jaxdqn experiment, not a run" in capsys.readouterr().err
    assert _snapshot(out) == before


def test_an_experiment_does_not_resume_a_train_run(tmp_path):
    """R2: the other way round, an experiment's --resume into a train run's directory."""
    out = _interrupted_run(tmp_path / "run")
    with pytest.raises(OutputError, match="holds a jaxdqn run, not a experiment"):
        prepare_output(out, overwrite=False, resume=True, finished="summary.md", kind="experiment")


def test_resume_refuses_a_user_file_added_to_an_interrupted_run(tmp_path, capsys):
    """R3: --resume looked for files jaxdqn did not write only under --overwrite, so a
    user's summary.md in an interrupted run was replaced by the run's."""
    out = _interrupted_run(tmp_path / "run")
    (out / "summary.md").write_text("my notes")
    before = _snapshot(out)
    assert main(["train", "--out", str(out), "--resume", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "'summary.md'" in err and "did not write" in err
    assert _snapshot(out) == before


def test_resume_refuses_a_checkpoint_that_is_a_link_to_another_run(tmp_path, capsys):
    """R4: a planted ``checkpoint`` link made run A resume from run B's checkpoint, then
    delete it."""
    other = _interrupted_run(tmp_path / "other")
    out = tmp_path / "run"
    out.mkdir()
    record(out, ["checkpoint/"])
    (out / "checkpoint").symlink_to(other / "checkpoint", target_is_directory=True)
    assert main(["train", "--out", str(out), "--resume", "--quiet"]) == 2
    assert "'checkpoint'" in capsys.readouterr().err
    assert (other / "checkpoint" / "latest.json").read_text() == "{}"


def test_a_linked_latest_json_inside_a_checkpoint_is_a_foreign_entry(tmp_path):
    """R4: a link under one of orbax's names inside ``checkpoint/`` is not jaxdqn's."""
    other = _interrupted_run(tmp_path / "other")
    out = tmp_path / "run"
    (out / "checkpoint").mkdir(parents=True)
    record(out, ["checkpoint/"])
    (out / "checkpoint" / "latest.json").symlink_to(other / "checkpoint" / "latest.json")
    with pytest.raises(OutputError, match=r"checkpoint/latest\.json"):
        prepare_output(out, overwrite=False, resume=True, finished="manifest.json")


def test_resume_continues_a_checkpoint_per_named_call(tmp_path):
    """An interrupted ``minatar-sweep`` checkpoints into ``checkpoint/alphas9_10_11_12_13/``
    (named for its call); its --resume was refused as holding a file jaxdqn did not write."""
    out = tmp_path / "exp"
    write_owned(out, "experiment.json", json.dumps({"experiment": "minatar-sweep"}).encode())
    record(out, ["checkpoint/"])
    call = out / "checkpoint" / "alphas9_10_11_12_13"
    (call / "step_000000250000").mkdir(parents=True)
    (call / "latest.json").write_text("{}")
    output = prepare_output(
        out, overwrite=False, resume=True, finished="summary.md", kind="experiment"
    )
    assert output.resume
    output.release()
    (call / "mine.txt").write_text("notes")
    (out / "checkpoint" / "other").mkdir()
    with pytest.raises(OutputError, match=r"checkpoint/alphas9_10_11_12_13/mine\.txt"):
        prepare_output(out, overwrite=False, resume=True, finished="summary.md", kind="experiment")


def test_resume_continues_an_arms_checkpoint_and_refuses_a_file_added_to_it(tmp_path):
    """``rainbow-minatar`` checkpoints each arm into ``checkpoints/<arm>/``: orbax's layout
    there is jaxdqn's, a user's file is not."""
    out = tmp_path / "exp"
    write_owned(out, "experiment.json", json.dumps({"experiment": "rainbow-minatar"}).encode())
    record(out, ["checkpoints/rainbow/"])
    arm = out / "checkpoints" / "rainbow"
    (arm / "step_000000001000").mkdir(parents=True)
    (arm / "latest.json").write_text("{}")
    output = prepare_output(
        out, overwrite=False, resume=True, finished="summary.md", kind="experiment"
    )
    assert output.resume
    output.release()
    (arm / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match=r"checkpoints/rainbow/notes\.txt"):
        prepare_output(out, overwrite=False, resume=True, finished="summary.md", kind="experiment")
