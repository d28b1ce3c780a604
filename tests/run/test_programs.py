"""The program store: a run's programs lowered once on disk, run the same from there."""

from __future__ import annotations

import logging
import os

import jax
import numpy as np
import pytest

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
    ``jit``, with the same bits. Each file written has the cache folder trimmed to its bound
    around it, and each file read is marked used (its time renewed) for that trim."""
    from jax._src import compiler

    from jaxdqn import process

    store = tmp_path / "programs"
    monkeypatch.setattr(programs, "store_dir", lambda: store)
    _new_process()
    trimmed = []
    with monkeypatch.context() as patch:  # a fresh compile, as with an empty compilation cache
        patch.setattr(compiler, "_cache_read", lambda *args, **kwargs: (None, None))
        patch.setattr(process, "trim_applied_cache", lambda keep=None: trimmed.append(keep))
        first = jaxdqn.train(CONFIG, "Tank-v0", seeds=2, progress=False)
    files = sorted(store.iterdir())
    assert sorted(trimmed) == files  # each file written, kept by the trim that follows it
    assert {f.name.split("-")[0] for f in files} == {"init_groups", "run_groups"}, files
    exported, executables = sorted(store.glob("*.exported")), sorted(store.glob("*.executable"))
    assert len(exported) == 2 and len(executables) == 2, files  # one device: 2 seeds, 1 group

    for f in files:
        os.utime(f, (1, 1))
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
    assert all(f.stat().st_mtime > 1 for f in executables)  # read: marked used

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


def test_two_cpu_devices_compile_each_program_once_and_run_the_same_bits(tmp_path, monkeypatch):
    """Two seeds in groups of one, one per CPU device: each program is compiled once, for
    the first device, and loaded for the second (from the store's executable, or
    ``programs.load_for`` with the compilation cache off); every way gives the bits of both
    seeds trained on the first device alone (no executable loaded elsewhere)."""
    from jax._src import compiler

    if len(jax.devices()) < 2 or jax.devices()[0].platform != "cpu":
        pytest.skip("needs two CPU devices")
    config = CONFIG.replace(seed_group_size=1)
    compiled = []
    compile_lowered = jax.stages.Lowered.compile

    def counted(self, *args, **kwargs):
        out = compile_lowered(self, *args, **kwargs)
        compiled.append(self.as_text().count("\n"))  # which program: its length
        return out

    monkeypatch.setattr(jax.stages.Lowered, "compile", counted)
    monkeypatch.setattr(compiler, "_cache_read", lambda *args, **kwargs: (None, None))

    with monkeypatch.context() as patch:  # one device, the plain jit
        patch.setattr(programs, "plan_key", lambda *args: None)
        alone = jaxdqn.train(config, "Tank-v0", seeds=2, progress=False, devices=jax.devices()[:1])

    store = tmp_path / "programs"
    monkeypatch.setattr(programs, "store_dir", lambda: store)
    _new_process()
    compiled.clear()
    stored = jaxdqn.train(config, "Tank-v0", seeds=2, progress=False)
    assert len(compiled) == len(set(compiled)) == 2, compiled  # init and chunk, once each
    # One executable per program, which a later process loads for either device.
    assert len(list(store.glob("*.executable"))) == 2
    _new_process()
    compiled.clear()
    again = jaxdqn.train(config, "Tank-v0", seeds=2, progress=False)
    assert compiled == []

    monkeypatch.setattr(programs, "store_dir", lambda: None)  # the compilation cache off
    device._init_once.cache_clear()
    device._chunk_once.cache_clear()
    loaded = []
    load_for = programs.load_for
    monkeypatch.setattr(programs, "load_for", lambda c, d: loaded.append(d.id) or load_for(c, d))
    uncached = jaxdqn.train(config, "Tank-v0", seeds=2, progress=False)
    assert len(compiled) == len(set(compiled)) == 2 and loaded == [1, 1], (compiled, loaded)
    for result in (stored, again, uncached):
        _assert_same(alone, result)


FOUR_DEVICES = r"""
import json
import jax, numpy as np
import jaxdqn
from jaxdqn.run import device, programs

assert len(jax.devices()) == 4, jax.devices()
config = jaxdqn.DQNConfig(total_timesteps=300, learning_starts=100, net_arch=(6,),
                          seed_group_size=1)
from jax.experimental import serialize_executable
loaded, load_for = [], programs.load_for
programs.load_for = lambda c, d: (lambda out: loaded.append([d.id, out is not None]) or out)(
    load_for(c, d))
serialized, serialize = [], serialize_executable.serialize
serialize_executable.serialize = lambda c: serialized.append(1) or serialize(c)
once = jaxdqn.train(config, "Tank-v0", seeds=4, progress=False)
device._per_device = lambda program, once: program  # each device compiles its own
own = jaxdqn.train(config, "Tank-v0", seeds=4, progress=False)
same = all(np.array_equal(a, b, equal_nan=True) for a, b in zip(
    jax.tree.leaves((once.params, once.loss)), jax.tree.leaves((own.params, own.loss))))
print("RESULT" + json.dumps({"loaded": sorted(loaded), "serialized": len(serialized),
                             "same": same}))
"""


# A process of its own with four devices: in the slow part of the suite, which CI runs.
@pytest.mark.slow
def test_four_cpu_devices_run_the_first_ones_executable_with_the_same_bits():
    import json
    import os
    import subprocess
    import sys

    from xla_flags import suite_flags

    env = {**os.environ, "XLA_FLAGS": suite_flags("--xla_force_host_platform_device_count=4")}
    env.pop("JAXDQN_CPU_DEVICES", None)
    env["JAXDQN_CACHE_DIR"] = "off"  # no store, no cache: programs.CompiledOnce
    proc = subprocess.run(
        [sys.executable, "-c", FOUR_DEVICES], env=env, capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = next(x for x in proc.stdout.splitlines() if x.startswith("RESULT"))
    seen = json.loads(line[len("RESULT") :])
    assert seen["loaded"] == [[d, True] for d in (1, 1, 2, 2, 3, 3)]  # init and chunk
    assert seen["serialized"] == 2  # each program once, not once per further device
    assert seen["same"]


def test_a_failed_write_leaves_no_temporary_file(tmp_path, monkeypatch, caplog):
    from jax.experimental import serialize_executable

    class Exported:
        def serialize(self):
            return b"program"

    def refuse(source, target):
        raise OSError("no space left on device")

    monkeypatch.setattr(programs.os, "replace", refuse)
    monkeypatch.setattr(serialize_executable, "serialize", lambda compiled: (b"x", None, None))
    programs._write(tmp_path / "programs" / "a.exported", Exported(), None)
    programs._write_executable(tmp_path / "programs" / "a.executable", object(), None)
    assert list((tmp_path / "programs").iterdir()) == []
    assert caplog.text.count("no space left on device") == 2
