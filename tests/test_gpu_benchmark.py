"""benchmarks/gpu.py's logic on the CPU at tiny sizes: its JSON's rows, a row stopped at its
time budget, and a size the memory check refuses recorded as skipped before compiling."""

from __future__ import annotations

import json

import pytest

import benchmark_module

# An experiment (or benchmark) run end to end: in the slow part of the suite, which CI runs.
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def gpu():
    return benchmark_module.load("gpu")


def test_the_json_has_a_row_per_size_with_rates_and_wall_times(gpu, tmp_path, monkeypatch):
    monkeypatch.setattr(gpu, "CARTPOLE_SEEDS", (2,))
    out = tmp_path / "gpu.json"
    argv = ["--sizes", "1", "2", "--steps", "400", "--rows", "tank", "cartpole_cleanrl"]
    assert gpu.main([*argv, "--out", str(out)]) == 0
    record = json.loads(out.read_text())
    assert [(r["row"], r["seeds"]) for r in record["rows"]] == [
        ("tank", 1), ("tank", 2), ("cartpole_cleanrl", 2),
    ]  # fmt: skip
    for row in record["rows"]:
        assert row["env_steps_per_s"] > 0 and row["steps_done_per_seed"] == 400
        assert row["wall_s_with_compilation"] > row["wall_s_without_compilation"] > 0
        assert row["stopped_at_budget"] is False
    assert record["rejax_published"]["agent_steps_per_s_in_all"] == 1_350
    assert "read from their figure" in record["rejax_published"]["source"]


def test_a_row_past_its_budget_stops_with_the_rate_of_its_chunks(gpu):
    row = gpu.measure("tank", 1, 4_000, budget_s=0.0)
    assert row["stopped_at_budget"] is True and row["steps_done_per_seed"] < 4_000
    assert row["env_steps_per_s"] > 0


def test_a_size_the_memory_check_refuses_is_skipped_before_compiling(gpu, tmp_path, monkeypatch):
    from jaxdqn.run import memory

    def available(device):  # 1 KiB left for sizes above one seed's row
        return 1_024, "test memory"

    monkeypatch.setattr(memory, "available_memory", available)
    out = tmp_path / "gpu.json"
    gpu.main(["--sizes", "1024", "--steps", "400", "--rows", "minatar_breakout", "--out", str(out)])
    (row,) = json.loads(out.read_text())["rows"]
    assert row["row"] == "minatar_breakout" and row["seeds"] == 1_024
    assert (
        row["skipped"].startswith("skipped: this run needs about")
        and "test memory" in row["skipped"]
    )
