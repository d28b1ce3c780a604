"""A crafted output directory cannot make jaxdqn write or delete a file outside it.

Each test is named after the defect it pins (D1, D2, D18 of the adversarial review): a planted
link, a crafted ``.jaxdqn-files``, a lock file swapped under a waiting process.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from jaxdqn.cli import main
from jaxdqn.rundir import OWNED_LIST, DirectoryLock, OutputError, remove_owned


@pytest.fixture
def victim(tmp_path):
    """A user's file outside any run directory."""
    folder = tmp_path / "user"
    folder.mkdir()
    path = folder / "victim.txt"
    path.write_text("precious")
    return path


def test_d1_a_planted_lock_link_is_never_opened(tmp_path, victim, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / ".jaxdqn.lock").symlink_to(victim)
    assert main(["train", "--total-timesteps", "400", "--quiet", "--out", str(out)]) == 2
    assert victim.read_text() == "precious"
    assert ".jaxdqn.lock" in capsys.readouterr().err


def test_d1_the_lock_refuses_a_link_in_its_place(tmp_path, victim):
    (tmp_path / ".jaxdqn.lock").symlink_to(victim)
    with pytest.raises(OutputError, match="symbolic link"):
        DirectoryLock(tmp_path).acquire()
    assert victim.read_text() == "precious"


def _crafted_run(tmp_path, victim):
    """A directory whose owned list names ``sub/victim.txt``, ``sub`` a link to the user's
    folder: an interrupted run as a hostile archive could leave it."""
    out = tmp_path / "run"
    out.mkdir()
    (out / "sub").symlink_to(victim.parent, target_is_directory=True)
    (out / "run.json").write_text("{}")
    (out / OWNED_LIST).write_text(json.dumps(["run.json", "sub/victim.txt", "sub/"]))
    return out


def test_d2_remove_owned_does_not_follow_a_linked_folder(tmp_path, victim):
    out = _crafted_run(tmp_path, victim)
    remove_owned(out)
    assert victim.read_text() == "precious"
    assert not (out / "run.json").exists()


def test_d2_a_resume_that_fails_early_deletes_nothing(tmp_path, victim, capsys):
    out = _crafted_run(tmp_path, victim)
    argv = ["train", "--total-timesteps", "400", "--quiet", "--out", str(out), "--resume"]
    argv += ["--batch-size", str(10**7), "--buffer-size", str(10**7), "--seeds", "64"]
    assert main(argv) == 2
    capsys.readouterr()
    assert victim.read_text() == "precious"
    assert (out / "run.json").exists()  # the run it was asked to resume is left as found


def test_d18_a_lock_on_a_file_its_holder_unlinked_is_taken_again(tmp_path, monkeypatch):
    path = tmp_path / ".jaxdqn.lock"
    path.write_text("")
    stale = os.open(path, os.O_RDWR)  # a waiter opened the old holder's file, ...
    path.unlink()  # ... which the old holder then released and unlinked,
    holder = DirectoryLock(tmp_path)
    holder.acquire()  # and a new holder locked a new file under the same name.
    real_open = os.open

    def open_stale_first(name, flags, *args, **kwargs):
        if Path(name) == path and stale not in handed:
            handed.append(stale)
            return stale
        return real_open(name, flags, *args, **kwargs)

    handed: list[int] = []
    monkeypatch.setattr(os, "open", open_stale_first)
    try:
        with pytest.raises(OutputError, match="another jaxdqn process"):
            DirectoryLock(tmp_path).acquire()  # the stale file locks, but is not the path's
    finally:
        monkeypatch.undo()
        holder.release()
    assert handed == [stale]
