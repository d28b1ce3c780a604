"""The reach-er-tn experiment end to end at the "tiny" scale, with 2 seeds."""

from __future__ import annotations

import pytest

from experiment_files import (
    check_figures_open,
    check_finished_sub_runs_are_kept,
    check_per_seed_csv,
    check_summary_has_table_and_finding,
    run_tiny,
)

NAME = "reach-er-tn"


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    return run_tiny(NAME, tmp_path_factory)


def test_figures_and_animations_open(out):
    check_figures_open(NAME, out)


def test_per_seed_csv(out):
    check_per_seed_csv(NAME, out)


def test_summary_has_table_and_finding(out):
    check_summary_has_table_and_finding(out)


def test_finished_sub_runs_are_kept(out):
    check_finished_sub_runs_are_kept(NAME, out)
