"""An experiment's writes keep what jaxdqn did not write: a note in its checkpoint, a
user's ``summary.md`` beside an overview; and a resumed one says which versions ran before."""

from __future__ import annotations

import json

import pytest

from jaxdqn.experiments import minatar
from jaxdqn.experiments.outputs import Outputs
from jaxdqn.io.rundir import OutputError, write_owned


class _Stop(Exception):
    pass


def test_minatar_keeps_a_users_note_in_its_checkpoint_folder(tmp_path, monkeypatch):
    """R5: ``experiment minatar`` ended with ``shutil.rmtree(checkpoint)``, deleting a note
    that docs/design.md says is kept."""
    out = Outputs(tmp_path / "exp")
    out.describe({"experiment": "minatar", "seeds": 2, "scale": "tiny", "game": "breakout"})

    def train_run(name, train):  # the run trained and saved; its checkpoint still there
        (out.dir / "checkpoint" / "step_000000000100").mkdir(parents=True)
        (out.dir / "checkpoint" / "latest.json").write_text("{}")
        (out.dir / "checkpoint" / "note.txt").write_text("mine")

    def moving_average_curves(result):  # the rest of run has nothing to prove here
        raise _Stop

    monkeypatch.setattr(out, "train_run", train_run)
    monkeypatch.setattr(minatar, "moving_average_curves", moving_average_curves)
    with pytest.raises(_Stop):
        minatar.run(out, seeds=2, scale="tiny", progress=False)
    assert sorted(p.name for p in (out.dir / "checkpoint").iterdir()) == ["note.txt"]


def test_the_overview_does_not_replace_a_users_summary(tmp_path):
    """R7: ``minatar.overview(DIR)`` overwrote a user's summary.md with no check."""
    (tmp_path / "summary.md").write_text("# my own notes\n")
    with pytest.raises(OutputError, match="not an overview jaxdqn wrote"):
        minatar.overview(tmp_path)
    assert (tmp_path / "summary.md").read_text() == "# my own notes\n"


def test_the_overview_is_refused_in_a_games_directory(tmp_path):
    """R7: run on one game's directory, the overview replaced that game's summary.md."""
    game = tmp_path / "breakout"
    write_owned(game, "experiment.json", b"{}")
    write_owned(game, "summary.md", b"# Breakout\n")
    with pytest.raises(OutputError, match="holds one experiment"):
        minatar.overview(game)
    assert (game / "summary.md").read_text() == "# Breakout\n"


def test_the_overview_rewrites_its_own_summary(tmp_path):
    """R7: what the check still lets through: an overview written before is rewritten."""
    first = minatar.overview(tmp_path)
    (tmp_path / "summary.md").write_text(first + "an older table\n")
    assert minatar.overview(tmp_path) == first
    assert (tmp_path / "summary.md").read_text() == first


def test_a_resumed_experiment_keeps_the_versions_of_earlier_processes(tmp_path):
    from jaxdqn.io.results import library_versions

    record = {"experiment": "tank", "seeds": 2, "scale": "tiny"}
    Outputs(tmp_path).describe(record)
    path = tmp_path / "experiment.json"
    first = json.loads(path.read_text())
    assert first["versions"] == library_versions() and "earlier_versions" not in first
    older = {**first["versions"], "jaxdqn_source": "0" * 64}
    path.write_text(json.dumps({**first, "versions": older}))
    for _ in range(2):  # resumed twice: the earlier process is listed once
        out = Outputs(tmp_path)
        out.describe(record, resume=True)
        out.write_json("experiment.json", out.record, with_versions=True)
    saved = json.loads(path.read_text())
    assert saved["versions"] == library_versions()
    assert saved["earlier_versions"] == [older]


def test_a_gzip_csv_is_the_same_bytes_for_the_same_table(tmp_path):
    """Committed ``episodes.csv.gz`` files change in git only when their table does: no time
    stamp in the gzip header, and the table reads back as written."""
    import time

    import pandas as pd

    frame = pd.DataFrame({"seed": [0, 0, 1], "return": [1.5, 2.0, -0.25]})
    first = Outputs(tmp_path / "a").write_csv_gz("episodes.csv.gz", frame).read_bytes()
    time.sleep(1.1)  # gzip's header stamps whole seconds
    second = Outputs(tmp_path / "b").write_csv_gz("episodes.csv.gz", frame).read_bytes()
    assert first == second
    assert pd.read_csv(tmp_path / "a" / "episodes.csv.gz").equals(frame)
