"""The program store: a run's programs lowered once on disk, run the same from there."""

from __future__ import annotations

import logging

import jax
import numpy as np

import jaxdqn
from jaxdqn.envs import record
from jaxdqn.envs.resolve import resolve
from jaxdqn.run import device, programs

# A network no other test trains, so that this module's runs start from no kept program.
CONFIG = jaxdqn.DQNConfig(total_timesteps=300, learning_starts=100, net_arch=(5,))


def _outputs(result):
    return [np.asarray(x) for x in jax.tree.leaves((result.params, result.loss, result.q_mean))]


def _assert_same(a, b):
    for x, y in zip(_outputs(a), _outputs(b), strict=True):
        np.testing.assert_array_equal(x, y)


def _new_process():
    """What a new process starts without: the stored programs it loaded."""
    device._stored_init.cache_clear()
    device._stored_chunk.cache_clear()


def test_a_stored_program_runs_without_tracing_and_bit_identically(tmp_path, monkeypatch, caplog):
    """The first run exports its programs and keeps each device's executable; a later
    process loads the executables, traces and lowers nothing, and gives the same bits; a
    compile the compilation cache served keeps no executable (XLA:CPU cannot serialize such a
    copy again); torn files are made again; a program export refuses runs as the plain
    ``jit``, with the same bits."""
    from jax._src import compiler

    store = tmp_path / "programs"
    monkeypatch.setattr(programs, "store_dir", lambda: store)
    _new_process()
    with monkeypatch.context() as patch:  # a fresh compile, as with an empty compilation cache
        patch.setattr(compiler, "_cache_read", lambda *args, **kwargs: (None, None))
        first = jaxdqn.train(CONFIG, "Tank-v0", seeds=2, progress=False)
    files = sorted(store.iterdir())
    assert {f.name.split("-")[0] for f in files} == {"init_groups", "run_groups"}, files
    exported, executables = sorted(store.glob("*.exported")), sorted(store.glob("*.executable"))
    assert len(exported) == 2 and len(executables) == 2, files  # one device: 2 seeds, 1 group

    _new_process()
    traced = []
    original = device.iteration
    monkeypatch.setattr(device, "iteration", lambda *a: traced.append(1) or original(*a))

    def no_export(*args, **kwargs):
        raise AssertionError("exported again although the store holds the program")

    def no_lowering(path):
        raise AssertionError(f"read {path.name} although its executable is kept")

    with monkeypatch.context() as patch:
        patch.setattr(jax.export, "export", no_export)
        patch.setattr(programs, "_read", no_lowering)
        loaded = jaxdqn.train(CONFIG, "Tank-v0", seeds=2, progress=False)
    assert not traced
    _assert_same(first, loaded)

    # A compile the compilation cache serves (reported as JAX reports a hit; the first run
    # filled the cache): its program is kept, its executable is not.
    served = tmp_path / "served"
    monkeypatch.setattr(programs, "store_dir", lambda: served)
    compile_lowered = jax.stages.Lowered.compile

    def from_the_cache(self, *args, **kwargs):
        jax.monitoring.record_event("/jax/compilation_cache/cache_hits")
        return compile_lowered(self, *args, **kwargs)

    with monkeypatch.context() as patch:
        patch.setattr(jax.stages.Lowered, "compile", from_the_cache)
        _new_process()
        cached = jaxdqn.train(CONFIG, "Tank-v0", seeds=2, progress=False)
    assert len(list(served.glob("*.exported"))) == 2 and not list(served.glob("*.executable"))
    _assert_same(first, cached)

    # Torn files: the program exported again, the executable deleted (and kept again where
    # its compile is fresh); none is left torn.
    monkeypatch.setattr(programs, "store_dir", lambda: store)
    for f in files:
        f.write_bytes(f.read_bytes()[:100])
    _new_process()
    with caplog.at_level(logging.WARNING, logger="jaxdqn"):
        again = jaxdqn.train(CONFIG, "Tank-v0", seeds=2, progress=False)
    assert "exporting it again" in caplog.text and "compiling it again" in caplog.text
    assert all(f.stat().st_size > 100 for f in exported)
    assert all(not f.exists() or f.stat().st_size > 100 for f in executables)
    _assert_same(first, again)

    # What jax.export refuses runs as the plain jit, and leaves nothing in the store.
    refused = tmp_path / "refused"
    monkeypatch.setattr(programs, "store_dir", lambda: refused)
    monkeypatch.setattr(jax.export, "export", lambda *a, **k: _refuse)
    _new_process()
    traced.clear()
    plain = jaxdqn.train(CONFIG, "Tank-v0", seeds=2, progress=False)
    assert traced, "the plain jit traced the step"
    assert not refused.exists()
    _assert_same(first, plain)


def _refuse(*args, **kwargs):
    raise ValueError("a custom call without a stability guarantee")


def test_the_key_is_the_config_and_the_environment_and_none_for_unknown_code(tmp_path, monkeypatch):
    monkeypatch.setattr(programs, "store_dir", lambda: tmp_path)

    def identity(env):
        env = resolve(env)
        made, params = record.describe(env.env_id, env.environment, env.env_params)
        return record.identity(made, params)

    tank = identity("Tank-v0")
    key = programs.plan_key(CONFIG, tank)
    assert key == programs.plan_key(CONFIG, identity("Tank-v0"))
    assert key != programs.plan_key(CONFIG.replace(learning_rate=3e-4), tank)
    assert key != programs.plan_key(CONFIG, identity(jaxdqn.make("Tank-v0", set_point=50.0)))
    env, params = jaxdqn.make("Tank-v0")
    other_params = jax.tree.map(lambda x: x + 1 if np.ndim(x) == 0 else x, params)
    assert key != programs.plan_key(CONFIG, identity((env, other_params)))
    # An environment object jaxdqn.make did not build: its code is not in the key.
    assert programs.plan_key(CONFIG, {"kind": "object", "id": "Chain"}) is None
    assert programs.plan_key(CONFIG, None) is None
    monkeypatch.setattr(programs, "store_dir", lambda: None)
    assert programs.plan_key(CONFIG, tank) is None
