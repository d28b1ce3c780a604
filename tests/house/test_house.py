"""The package's shape: which rooms may import which, and the sweepable fields."""

from __future__ import annotations

import dataclasses

import imports
import pytest

#: The floors of the house, lowest first: a module imports only from lower floors or from
#: its own room. ``cli`` is the front door of the command line, the one module above the
#: experiments it dispatches to.
FLOORS: tuple[tuple[str, ...], ...] = (
    ("config", "deps", "devices", "prng", "interrupts", "stats", "plots"),
    ("process",),
    ("presets", "envs"),
    ("inputs",),
    ("options", "dqn", "io"),
    ("tabular", "run"),
    ("api",),
    ("jaxdqn",),
    ("experiments",),
    ("cli",),
)


def floor(room: str) -> int:
    for level, rooms in enumerate(FLOORS):
        if room in rooms:
            return level
    raise AssertionError(f"room {room!r} of src/jaxdqn is on no floor of FLOORS")


def test_every_import_runs_down_the_house():
    arrows = imports.room_graph()
    up = [
        f"{source} -> {target}"
        for source, targets in sorted(arrows.items())
        for target in sorted(targets)
        if floor(target) >= floor(source)
    ]
    assert not up, f"imports that run up or sideways: {up}"


def test_nothing_but_the_command_line_imports_the_experiments():
    importers = sorted(
        module
        for module, targets in imports.import_graph().items()
        if imports.room(module) not in ("experiments", "cli")
        and any(imports.room(t) == "experiments" for t in targets)
    )
    assert importers == []


def test_the_experiments_use_no_single_seed_or_run_layer_internals():
    """Experiments are clients: they train through ``jaxdqn``'s public names, never through
    the agent's or the run layer's modules."""
    reached = sorted(
        f"{module} -> {target}"
        for module, targets in imports.import_graph().items()
        if imports.room(module) == "experiments"
        for target in targets
        if imports.room(target) in ("dqn", "run", "api")
    )
    assert reached == []


def test_no_module_imports_itself_through_others():
    assert imports.cycles(imports.import_graph()) == []


def test_the_house_checks_see_a_planted_upward_import(tmp_path, monkeypatch):
    """The checks above read real imports: an arrow from dqn up to run is reported."""
    fake = tmp_path / "src" / "jaxdqn"
    (fake / "dqn").mkdir(parents=True)
    (fake / "run").mkdir()
    (fake / "dqn" / "agent.py").write_text("from jaxdqn.run import loop\n")
    (fake / "run" / "loop.py").write_text("from jaxdqn.dqn import agent\n")
    monkeypatch.setattr(imports, "SRC", tmp_path / "src")
    assert imports.room_graph()["dqn"] == {"run"}
    assert imports.cycles(imports.import_graph())


def test_hyper_holds_exactly_the_sweepable_fields():
    from jaxdqn.config import SWEEPABLE_FIELDS, DQNConfig
    from jaxdqn.dqn.update import Hyper

    assert tuple(f.name for f in dataclasses.fields(Hyper)) == SWEEPABLE_FIELDS
    types = {f.name: f.type for f in dataclasses.fields(DQNConfig)}
    assert all(types[name] == "float" for name in SWEEPABLE_FIELDS)
    hyper = Hyper.from_config(DQNConfig(learning_rate=3e-4))
    assert float(hyper.learning_rate) == pytest.approx(3e-4)


@pytest.mark.parametrize("env_id", ["Tank-v0", "ReachImage-v0"])
def test_a_sweepable_field_changes_neither_shapes_nor_the_schedule(env_id):
    """What makes a field sweepable: the static plan of a run (shapes, buffer rows, the step
    schedule) is the same whatever its value, so one compilation serves every value."""
    import jaxdqn
    from jaxdqn.config import SWEEPABLE_FIELDS, DQNConfig
    from jaxdqn.dqn.agent import make_plan

    env, params = jaxdqn.make(env_id)
    config = DQNConfig(total_timesteps=1_000, buffer_size=500, eval_freq=100)
    base = dataclasses.replace(make_plan(config, env, params), config=None)
    for name in SWEEPABLE_FIELDS:
        changed = config.replace(**{name: getattr(config, name) * 0.5})
        plan = dataclasses.replace(make_plan(changed, env, params), config=None)
        assert plan == base, name
