"""The process-wide settings jaxdqn's entry points apply, once, and ``configure`` to choose.

``import jaxdqn`` applies nothing. The first ``train``, ``sweep``, ``evaluate``,
``make_train``, ``train_tabular``, ``make("gymnax:...")`` or ``jaxdqn`` command calls
``setup``: one CPU device per core (``JAXDQN_CPU_DEVICES``, ``devices.py``), threefry unrolled
on the CPU (``JAXDQN_UNROLLED_THREEFRY``, ``prng.py``) and JAX's persistent compilation cache
under the user's cache directory (``JAXDQN_CACHE_DIR``; ``0`` or ``off`` turns it off), the
folder kept under ``JAXDQN_CACHE_MAX_BYTES`` (default 4G, ``none``: no bound; ``trim_cache``),
said once through ``logging`` at INFO. The device count can only be set before JAX's backend
starts: when something started it first (gymnax's import does), ``setup`` says once how
many cores the runs will use and how to get the rest. A bad environment variable raises a
``ValueError`` naming it from every entry point.
"""

from __future__ import annotations

import logging
import math
import os
import time
from pathlib import Path

from jaxdqn.devices import configure_cpu_devices
from jaxdqn.prng import unroll_threefry_on_cpu

log = logging.getLogger("jaxdqn")
_errors: list[str] = []
_applied: dict[str, object] = {}


def default_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "jaxdqn" / "jax"


def _cache_setting() -> Path | None:
    text = os.environ.get("JAXDQN_CACHE_DIR")
    if text is None or not text.strip():
        return default_cache_dir()
    if text.strip().lower() in ("0", "off", "false", "no"):
        return None
    return Path(text).expanduser()


#: The cache folder's bound when ``JAXDQN_CACHE_MAX_BYTES`` is not set.
DEFAULT_CACHE_MAX_BYTES = 4 * 2**30
_UNITS = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}


def parse_bytes(value: str | int, name: str) -> int | None:
    """``"512M"``, ``"4G"``, ``"1000000"`` or an integer as bytes (at least 1M); ``"none"`` or
    -1: no bound. Anything else is refused naming ``name`` and the value."""
    text = str(value) if isinstance(value, int) and not isinstance(value, bool) else value
    if not isinstance(text, str):
        text = ""  # a bool, a float, None: refused below
    text = text.strip().upper().removesuffix("IB").removesuffix("B")
    if text in ("NONE", "-1"):
        return None
    unit = text[-1:] if text[-1:] in _UNITS else ""
    try:
        number = float(text[: len(text) - len(unit)]) * _UNITS[unit]
    except ValueError:
        number = math.nan
    if not (2**20 <= number < math.inf):
        raise ValueError(
            f"{name}={value!r}: must be a size of at least 1M (bytes, or with K, M, G or T, "
            "as in '4G'), or 'none' for no bound"
        )
    return int(number)


def _cache_max_bytes_setting() -> int | None:
    text = os.environ.get("JAXDQN_CACHE_MAX_BYTES")
    if text is None or not text.strip():
        return DEFAULT_CACHE_MAX_BYTES
    return parse_bytes(text, "JAXDQN_CACHE_MAX_BYTES")


#: What the cache folder holds: JAX's compiled programs (``-cache``, and ``-atime`` where JAX's
#: own eviction is on) and the program store's files (``programs/``, ``run/programs.py``).
_CACHE_FILES = ("-cache", ".exported", ".executable")


#: A program store's temporary file older than this (seconds) is a killed writer's: deleted.
STALE_TEMPORARY_SECONDS = 3600.0


def trim_cache(
    directory: str | os.PathLike, max_bytes: int | None, keep: Path | None = None
) -> None:
    """Delete the least recently used of ``directory``'s compiled programs and stored programs
    until they hold at most ``max_bytes`` (None: no bound), never ``keep``. Last use is a
    file's access or modification time, whichever is later (the program store renews both
    when it reads a file; JAX's reads renew the access time where the filesystem keeps it).
    A file deleted under another process is compiled, or exported, again there. The program
    store's temporary files left by a killed writer (``.tmp``, an hour old) go whatever the
    bound."""
    files, total = [], 0
    stale = time.time() - STALE_TEMPORARY_SECONDS
    for folder in (Path(directory), Path(directory) / "programs"):
        try:
            entries = list(os.scandir(folder))
        except FileNotFoundError:
            continue
        for entry in entries:
            store_temporary = folder.name == "programs" and entry.name.endswith(".tmp")
            if not (store_temporary or entry.name.endswith(_CACHE_FILES)):
                continue
            try:
                if not entry.is_file(follow_symlinks=False):
                    continue
                stat = entry.stat()
            except FileNotFoundError:  # deleted by another process meanwhile
                continue
            if store_temporary:
                if stat.st_mtime < stale:
                    Path(entry.path).unlink(missing_ok=True)
                continue
            files.append((max(stat.st_atime, stat.st_mtime), entry.path, stat.st_size))
            total += stat.st_size
    if max_bytes is None:
        return
    for _, path, size in sorted(files):
        if total <= max_bytes:
            break
        if keep is not None and Path(path) == Path(keep):
            continue
        Path(path).unlink(missing_ok=True)
        if path.endswith("-cache"):
            Path(path.removesuffix("-cache") + "-atime").unlink(missing_ok=True)
        total -= size


def trim_applied_cache(keep: Path | None = None) -> None:
    """``trim_cache`` on the cache folder and bound this process applied (none applied:
    nothing); an error is logged, not raised: a cache that cannot be trimmed costs disk."""
    directory = _applied.get("cache_dir")
    if not directory:
        return
    try:
        trim_cache(directory, _applied.get("cache_max_bytes"), keep)
    except OSError as error:
        log.warning("jaxdqn: could not keep %s under its bound (%s)", directory, error)


def _threefry_setting() -> bool:
    text = os.environ.get("JAXDQN_UNROLLED_THREEFRY", "1").strip().lower()
    if text in ("1", "", "on", "true", "yes"):
        return True
    if text in ("0", "off", "false", "no"):
        return False
    raise ValueError(f"JAXDQN_UNROLLED_THREEFRY={text!r}: must be 1 (on) or 0 (off)")


def enable_compilation_cache(
    directory: str | os.PathLike | None, max_bytes: int | None = DEFAULT_CACHE_MAX_BYTES
) -> bool:
    """Keep compiled programs in ``directory`` across processes (None: leave JAX's setting),
    the folder trimmed to ``max_bytes`` now and after each stored program (``trim_cache``).
    False where the cache is off (no folder, or one that cannot be made): nothing is trimmed."""
    if directory is None:
        _applied["cache_dir"] = None
        return False
    import jax

    directory = Path(directory)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        log.warning("jaxdqn: compilation cache off: %s is not writable (%s)", directory, error)
        _applied["cache_dir"] = None
        return False
    jax.config.update("jax_compilation_cache_dir", str(directory))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    _applied["cache_max_bytes"] = max_bytes
    _applied["cache_dir"] = str(directory)
    trim_applied_cache()
    return True


def configure(
    *,
    cpu_devices: int | None = None,
    unrolled_threefry: bool | None = None,
    cache_dir: str | os.PathLike | bool | None = True,
    cache_max_bytes: int | str | bool | None = True,
) -> dict[str, object]:
    """Apply the process-wide settings now; call it before any JAX computation (before
    importing gymnax, whose import starts JAX). What is not chosen takes its default, as the
    first run would apply it.

    ``cpu_devices``: CPU devices (default: one per core; ``0`` leaves JAX's one);
    ``unrolled_threefry``: the unrolled PRNG lowering; ``cache_dir``: the compilation cache
    folder (``True``: the default, ``False``/``None``: off); ``cache_max_bytes``: its bound
    (bytes, or a size such as ``"4G"``; ``True``: the default, ``None``: no bound).
    Returns what was applied.
    """
    if cache_max_bytes is not True and cache_max_bytes is not None:
        cache_max_bytes = parse_bytes(cache_max_bytes, "cache_max_bytes")
    first = not _applied.get("setup")
    _applied["setup"] = True
    if cpu_devices == 0:
        _applied["cpu_devices"] = False
    elif cpu_devices is not None:
        _applied["cpu_devices"] = configure_cpu_devices(cpu_devices, quiet=True)
    elif first:
        _default_devices()
    if unrolled_threefry is not None:
        from jaxdqn import prng

        _applied["unrolled_threefry"] = (
            prng.unroll_threefry_on_cpu() if unrolled_threefry else prng.restore_rolled_threefry()
        )
    elif first:
        _default_threefry()
    if cache_dir is not True or cache_max_bytes is not True:
        if cache_dir is True:
            directory = _cache_setting()
        else:
            directory = None if cache_dir in (False, None) else cache_dir
        if cache_max_bytes is True:
            cache_max_bytes = _cache_max_bytes_setting()
        enable_compilation_cache(directory, cache_max_bytes)
    elif first:
        _default_cache()
    if first:
        _log_applied()
    return status()


def setup() -> None:
    """Apply the default settings once per process (the module docstring says which), then
    raise a bad setting's ``ValueError``. Every entry point calls it before any JAX work."""
    if not _applied.get("setup"):
        _applied["setup"] = True
        _default_devices()
        _default_threefry()
        _default_cache()
        _log_applied()
    check()


def _default_devices() -> None:
    try:
        _applied["cpu_devices"] = configure_cpu_devices()
    except ValueError as error:
        _errors.append(str(error))


def _default_threefry() -> None:
    try:
        _applied["unrolled_threefry"] = unroll_threefry_on_cpu() if _threefry_setting() else False
    except ValueError as error:
        _errors.append(str(error))


def _default_cache() -> None:
    try:
        max_bytes = _cache_max_bytes_setting()
    except ValueError as error:
        _errors.append(str(error))
        max_bytes = DEFAULT_CACHE_MAX_BYTES
    enable_compilation_cache(_cache_setting(), max_bytes)


def _log_applied() -> None:
    log.info(
        "jaxdqn: CPU devices per core %s, unrolled threefry %s, compilation cache %s",
        "on" if _applied.get("cpu_devices") else "off",
        "on" if _applied.get("unrolled_threefry") else "off",
        _cache_text(),
    )


def _cache_text() -> str:
    directory, bound = _applied.get("cache_dir"), _applied.get("cache_max_bytes")
    if not directory:
        return "off"
    if bound is None:
        return f"{directory} (no bound)"
    unit = "GiB" if bound >= 2**30 else "MiB"
    return f"{directory} (kept under {bound / _UNITS[unit[0]]:.4g} {unit})"


def check() -> None:
    """Raise the first bad setting found at import (a ``ValueError`` naming it)."""
    if _errors:
        raise ValueError("; ".join(_errors))


def status() -> dict[str, object]:
    return {**{k: v for k, v in _applied.items() if k != "setup"}, "errors": list(_errors)}
