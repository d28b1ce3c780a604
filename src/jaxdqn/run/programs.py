"""The device driver's programs kept lowered on disk, so that a new process skips tracing and
lowering them.

JAX's persistent compilation cache skips only XLA's compile: every new process still traces
and lowers each program (for a small Tank run, about 0.75 s and 0.65 s of a 2.2 s first
call; docs/benchmarks.md, *The import and the first call*). Here each program is exported
once (``jax.export``: its StableHLO, serialized) into ``programs/`` beside the compilation
cache, and every later process with the same key loads it and runs it through
``Exported.call``, whose compile the compilation cache then serves. Beside it each device's
executable of ``Exported.call`` is kept (``serialize_executable``) when it was compiled
fresh, and a later process loads and calls that, lowering nothing.

The key is everything the lowered program depends on: jaxdqn's own source (a digest of every
module), the versions of the libraries whose code is traced into it, the platform and kind of
the device its arguments are on, jaxdqn's process settings that change the lowering (the
unrolled threefry) and JAX's numerics and PRNG flags, the config, the environment (only one ``jaxdqn.make`` builds from its id and options, with a
digest of its parameters; any other environment object's code is not known, so its runs
do not use the store) and the arguments' structure, shapes and dtypes. A run whose program
comes from the store and one that exports it run the same executable: both call
``Exported.call`` (tests/run/test_programs.py holds them bit-identical, and to the plain
``jit``).

XLA's executable names the device it runs on, so each device of a process would compile every
program for itself. On the CPU, where every device of a process is the same processor, a
program is compiled once and its executable loaded for each further device (``load_for``): a
cold run on two devices compiles each program once, not twice (64 Tank seeds: XLA's compiles
summed 7.7-8.4 s against 23.5-24.7 s; docs/benchmarks.md, *Against Stable-Baselines3*).
``CompiledOnce`` does it for a plain ``jit``; ``StoredProgram`` keeps one executable per
program on the CPU, which the next device (under the same lock) reads and loads;
every device runs the same machine code, so a seed's numbers stay those of a per-device
compile (tests/run/test_programs.py).

The store shares the cache folder's bound (``JAXDQN_CACHE_MAX_BYTES``): after each file it
writes, the folder's least recently used files are deleted until it fits
(``process.trim_cache``); a read renews a file's time. A file deleted under another process
is exported or compiled again there, as a missing one is.

The files are the user's own cache, as trusted as the compilation cache's: a program and
its output's tree structure, an executable and its trees (``pickle``). A program that cannot
be read is exported again, an executable that cannot be loaded deleted and compiled again.
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import os
import pickle
import platform as machine
import threading
import weakref
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import Any

import jax

from jaxdqn.deps import source_digest

log = logging.getLogger("jaxdqn")

#: Changes when the file layout does: a file of another version is never read.
FORMAT = 1
#: Libraries whose code a program can hold (an environment's included).
LIBRARIES = ("jax", "jaxlib", "flax", "optax", "chex", "numpy", "gymnax", "brax", "mujoco-mjx")
#: JAX's settings that change what a program computes.
JAX_FLAGS = (
    "jax_enable_x64",
    "jax_default_matmul_precision",
    "jax_threefry_partitionable",
    "jax_default_prng_impl",
    "jax_numpy_dtype_promotion",
)


def store_dir() -> Path | None:
    """``programs/`` in JAX's compilation cache folder, or None when the cache is off."""
    directory = jax.config.jax_compilation_cache_dir
    if not directory or not jax.config.jax_enable_compilation_cache:
        return None
    return Path(directory) / "programs"


@functools.cache
def _version(name: str) -> str:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "none"


def plan_key(config: Any, env_identity: dict[str, Any] | None) -> str | None:
    """The part of a program's key its run fixes, or None where its programs are not stored:
    the store is off, or the environment is not one ``jaxdqn.make`` built (``env_identity``:
    ``envs.record.identity``'s, its kind ``"jaxdqn"``)."""
    if store_dir() is None or not env_identity or env_identity.get("kind") != "jaxdqn":
        return None
    from jaxdqn import prng

    parts = {
        "format": FORMAT,
        "jaxdqn": source_digest(),
        "libraries": {name: _version(name) for name in LIBRARIES},
        "jax_flags": {flag: str(getattr(jax.config, flag)) for flag in JAX_FLAGS},
        "unrolled_threefry": bool(prng.status()["unrolled"]),
        "config": repr(config),
        "env": env_identity,
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()


class StoredProgram:
    """``jitted`` (a ``jax.jit`` of ``fn``), run from its exported form: loaded from the
    store when a file with its key is there, else exported and written. One exported program
    per argument structure and shapes, kept for the process. ``donate`` donates the first
    argument, as ``jitted`` does."""

    def __init__(self, jitted: Callable, name: str, base_key: str, donate: bool):
        self.jitted, self.name, self.base_key, self.donate = jitted, name, base_key, donate
        self._calls: dict[tuple, Callable] = {}
        self._lock = threading.Lock()  # each device's thread calls it (devices.on_each_device)

    def __call__(self, *args: Any) -> Any:
        leaves, in_tree = jax.tree.flatten(args)
        # The device the arguments are on: what the program is lowered for (the default
        # backend may be another, when a run is given other devices).
        device = next(iter(leaves[0].devices()))
        signature = (
            device.platform,
            device.device_kind,
            in_tree,
            tuple((x.shape, x.dtype) for x in leaves),
        )
        with self._lock:
            call = self._calls.get((signature, device))
            if call is None:
                call = self._calls[signature, device] = self._load_or_export(
                    signature, args, in_tree, device
                )
        return call(leaves)

    def _load_or_export(self, signature: tuple, args: Any, in_tree: Any, device: Any) -> Callable:
        """``leaves -> output`` for one argument signature on one device (once per process):
        the device's executable if the store holds it, else the exported program compiled
        (``Exported.call``, served by the compilation cache) and its executable kept."""
        platform, kind, _, specs = signature
        text = repr((self.base_key, self.name, platform, kind, str(in_tree), specs))
        key = hashlib.sha256(text.encode()).hexdigest()
        path = store_dir() / f"{self.name}-{key}.exported"
        executable = _executable_path(path, device)
        kept = _read_executable(executable, device)
        if kept is not None:
            return _calling(*kept)
        loaded = _read(path)
        if loaded is None:
            try:
                exported, out_tree = self._export(args, in_tree, platform)
            except Exception as error:  # what export refuses, the jit runs
                # jax.export refuses some programs the jit runs (a custom call without a
                # stability guarantee, a host callback); a program it cannot trace fails
                # the same way in the jit, which then raises it.
                log.info(
                    "jaxdqn: %s runs as a plain jit: jax.export refused it (%s)", path.name, error
                )
                return lambda leaves: self.jitted(*jax.tree.unflatten(in_tree, leaves))
            _write(path, exported, out_tree)
        else:
            exported, out_tree = loaded
        donated = len(jax.tree.leaves(args[0])) if self.donate else 0
        run = jax.jit(exported.call, donate_argnums=tuple(range(donated)))
        _watch_cache_hits()
        _compiling.cache_hit = False
        compiled = run.lower(*jax.tree.leaves(args)).compile()
        # XLA:CPU cannot serialize again an executable it loaded from the compilation cache
        # (its kernels are missing when that copy is loaded): only a fresh compile is kept.
        if not _compiling.cache_hit:
            _write_executable(executable, compiled, out_tree)
        return _calling(compiled, out_tree)

    def _export(self, args: Any, in_tree: Any, platform: str) -> tuple[Any, Any]:
        """The program over its arguments' leaves (``jax.export`` serializes no custom pytree
        node without registering it), and its output's tree structure."""
        fn, out = self.jitted.__wrapped__, {}

        def flat(*leaves):
            outputs, out["tree"] = jax.tree.flatten(fn(*jax.tree.unflatten(in_tree, leaves)))
            return outputs

        specs = [jax.ShapeDtypeStruct(x.shape, x.dtype) for x in jax.tree.leaves(args)]
        exported = jax.export.export(jax.jit(flat), platforms=[platform])(*specs)
        return exported, out["tree"]


def _used(path: Path) -> None:
    """Mark a file used now, for the cache folder's least-recently-used trim."""
    try:
        os.utime(path)
    except OSError:
        pass


def _discard(temporary: Path) -> None:
    """A failed write's temporary file removed (one a killed writer left goes with the trim)."""
    try:
        temporary.unlink(missing_ok=True)
    except OSError:
        pass


def _kept(path: Path) -> None:
    """After ``path`` is written: the cache folder trimmed to its bound, ``path`` kept."""
    from jaxdqn.process import trim_applied_cache

    trim_applied_cache(keep=path)


def _read(path: Path) -> tuple[Any, Any] | None:
    try:
        with open(path, "rb") as file:
            blob, out_tree = pickle.load(file)
        _used(path)
        return jax.export.deserialize(blob), out_tree
    except FileNotFoundError:
        return None
    except Exception as error:  # a torn or foreign file: export it again
        log.warning("jaxdqn: %s could not be read (%s); exporting it again", path, error)
        return None


def _write(path: Path, exported: Any, out_tree: Any) -> None:
    """The exported program and its output tree, kept for the next process."""
    _store(path, lambda: (exported.serialize(), out_tree), "lowered program")


def _store(path: Path, record: Callable[[], tuple], what: str) -> None:
    """``record()`` pickled to ``path`` whole or not at all (a temporary file renamed); a
    store that cannot be written costs the next process its tracing or compile, nothing
    else."""
    temporary = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(temporary, "wb") as file:
            pickle.dump(record(), file)
        os.replace(temporary, path)
    except Exception as error:
        log.warning("jaxdqn: could not keep the %s in %s (%s)", what, path, error)
        _discard(temporary)
    else:
        _kept(path)


#: Per compiling thread (each device compiles in its own): whether its last compile was
#: served by the persistent compilation cache.
_compiling = threading.local()


@functools.cache
def _watch_cache_hits() -> None:
    """Listen, once per process, for the compilation cache's hits (``jax.monitoring``
    calls a listener in the thread that compiles)."""

    def listen(event: str, **kwargs: Any) -> None:
        if event == "/jax/compilation_cache/cache_hits":
            _compiling.cache_hit = True

    jax.monitoring.register_event_listener(listen)


def _calling(compiled: Any, out_tree: Any) -> Callable:
    """``leaves -> output`` of a compiled ``Exported.call``."""
    return lambda leaves: jax.tree.unflatten(out_tree, compiled(*leaves))


@functools.cache
def _cpu_flags() -> str:
    """The processor's instruction-set flags (``/proc/cpuinfo``), read once per process."""
    try:
        flags = [line for line in Path("/proc/cpuinfo").read_text().splitlines()
                 if line.startswith(("flags", "Features"))]  # fmt: skip
    except OSError:
        return machine.processor()
    return flags[0] if flags else machine.processor()


def _executable_path(exported_path: Path, device: Any) -> Path:
    """Where an exported program's executable is kept. An executable is machine code for one
    machine: the name holds the backend's version, ``XLA_FLAGS`` and (on a CPU) the
    processor's instruction set, so that a store shared between machines never runs another's
    code, and, off the CPU, the device (a CPU's executable is loaded for any of its devices:
    ``load_for``)."""
    if device.platform == "cpu":
        host, where = _cpu_flags(), ()
    else:
        host, where = "", (device.process_index, device.id)
    text = repr((
        exported_path.name, *where, device.client.platform_version,
        os.environ.get("XLA_FLAGS", ""), host, machine.machine(),
    ))  # fmt: skip
    digest = hashlib.sha256(text.encode()).hexdigest()[:32]
    return exported_path.with_name(f"{exported_path.stem}-{digest}.executable")


def _read_executable(path: Path, device: Any) -> tuple[Any, Any] | None:
    """``(compiled, out_tree)`` kept for ``device``, or None (not kept, or unreadable: it is
    compiled again)."""
    from jax.experimental import serialize_executable

    try:
        with open(path, "rb") as file:
            blob, in_tree, flat_out_tree, out_tree = pickle.load(file)
        if device.platform == "cpu":
            compiled = _load_serialized(blob, in_tree, flat_out_tree, device)
        else:
            compiled = serialize_executable.deserialize_and_load(
                blob, in_tree, flat_out_tree, backend=device.client, execution_devices=[device]
            )
        _used(path)
        return compiled, out_tree
    except FileNotFoundError:
        return None
    except Exception as error:
        log.warning("jaxdqn: %s could not be loaded (%s); compiling it again", path, error)
        path.unlink(missing_ok=True)
        return None


def _write_executable(path: Path, compiled: Any, out_tree: Any) -> None:
    """One device's executable, beside its exported program (written as ``_write`` does)."""
    from jax.experimental import serialize_executable

    _store(path, lambda: (*serialize_executable.serialize(compiled), out_tree), "executable")


# -- one compile for every CPU device of a process ----------------------------------------------


#: Each first compile's serialized form, made once however many devices load it (0.15 s a
#: device for a small Tank chunk program).
_serialized: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def load_for(compiled: Any, device: Any) -> Any | None:
    """``compiled`` (a fresh compile for one CPU device) loaded to run on ``device``, another
    CPU device of the same process: the same machine code, retargeted, no compile. None off
    the CPU, or where it cannot be done (a JAX whose serialized form differs): the caller
    compiles then."""
    if device.platform != "cpu":
        return None
    from jax.experimental import serialize_executable

    try:
        form = _serialized.get(compiled)
        if form is None:
            form = _serialized[compiled] = serialize_executable.serialize(compiled)
        return _load_serialized(*form, device)
    except Exception as error:  # a JAX whose private form changed: compile instead
        log.info("jaxdqn: an executable could not be loaded for %s (%s); compiling", device, error)
        return None


def _load_serialized(blob: bytes, in_tree: Any, out_tree: Any, device: Any) -> Any:
    """``serialize_executable.deserialize_and_load`` for one CPU device, whichever device the
    executable was compiled for. XLA bakes the compile's device into the executable, and
    ``deserialize_and_load`` keeps it (a buffer on ``cpu:1`` is then refused by the replica
    "assigned to device cpu:0"), so the executable is loaded with a device assignment of
    ``device`` and every device the pickled form names becomes ``device``. Written against
    ``serialize_executable``'s own unpickler (jax 0.10); ``load_for`` falls back to a compile
    where that changes, and tests/run/test_programs.py fails so that it is seen."""
    import io

    import numpy as np
    from jax._src.lib import xla_client
    from jax.experimental import serialize_executable

    class OnDevice(serialize_executable._JaxPjrtUnpickler):
        def persistent_load(self, pid: Any) -> Any:
            if pid[0] == "device":
                return device
            if pid[0] == "exec":
                options = xla_client.CompileOptions()
                options.device_assignment = xla_client.DeviceAssignment.create(
                    np.array([[device.id]])
                )
                return self.backend.deserialize_executable(
                    pid[1], xla_client.DeviceList((device,)), options
                )
            return super().persistent_load(pid)

    unloaded, args_info, no_kwargs = OnDevice(io.BytesIO(blob), device.client, [device]).load()
    return jax.stages.Compiled(
        unloaded.load(), [], in_tree.unflatten(args_info), out_tree, no_kwargs=no_kwargs
    )


class CompiledOnce:
    """``jitted`` run on several CPU devices of a process, compiled once per argument
    signature: the first device's call compiles it, each further device loads that
    executable (``load_for``). Off the CPU, after a compile the persistent cache served
    (which XLA:CPU cannot serialize again), or where loading fails, a device compiles its own
    as ``jitted`` would. Called as ``jitted`` is, from one thread per device
    (``devices.on_each_device``)."""

    def __init__(self, jitted: Callable):
        self.jitted = jitted
        self._calls: dict[tuple, Any] = {}
        self._first: dict[tuple, Any] = {}
        self._lock = threading.Lock()

    def __call__(self, *args: Any) -> Any:
        leaves, in_tree = jax.tree.flatten(args)
        device = next(iter(leaves[0].devices()))
        signature = (in_tree, tuple((x.shape, x.dtype) for x in leaves))
        with self._lock:
            compiled = self._calls.get((signature, device))
            if compiled is None:
                first = self._first.get(signature)
                compiled = None if first is None else load_for(first, device)
                if compiled is None:
                    _watch_cache_hits()
                    _compiling.cache_hit = False
                    compiled = self.jitted.lower(*args).compile()
                    if first is None and not _compiling.cache_hit:
                        self._first[signature] = compiled
                self._calls[signature, device] = compiled
        return compiled(*args)
