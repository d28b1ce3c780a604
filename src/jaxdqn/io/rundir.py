"""Output directories that jaxdqn owns: what it may write, replace and delete.

A directory jaxdqn writes holds ``.jaxdqn-files``, the list of every path it wrote there (a
path ending in ``/`` is a whole subtree, such as an orbax checkpoint); jaxdqn deletes only
those paths. A replacement (``overwrite``) is written into a sibling staging directory and
swapped in once it has finished, so one that fails leaves the old run intact. A lock file,
held with ``flock`` for the whole run, keeps a second process out.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import errno
import fcntl
import json
import os
import re
import shutil
import stat
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

OWNED_LIST = ".jaxdqn-files"
LOCK_NAME = ".jaxdqn.lock"
_BOOKKEEPING = {OWNED_LIST, LOCK_NAME}
# A run saved before the list existed is recognised by its manifest and these companions.
_LEGACY_RUN_FILES = ("manifest.json", "episodes.csv", "summary.md", "final_returns.npz")


class OutputError(ValueError):
    """An output directory jaxdqn must not write, replace or resume."""


def owned_paths(directory: Path) -> set[str]:
    """The relative paths jaxdqn wrote into ``directory`` (subtrees end in ``/``)."""
    listing = directory / OWNED_LIST
    if listing.is_file() and not listing.is_symlink():
        try:
            names = json.loads(listing.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise OutputError(f"{listing}: not valid JSON ({error})") from error
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise OutputError(f"{listing}: not a list of paths")
        return {n for n in names if _safe_relative(n)}
    manifest = directory / "manifest.json"
    if manifest.is_file() and not manifest.is_symlink():
        try:
            listed = json.loads(manifest.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            return set()
        if isinstance(listed, dict) and "run.json" in listed:
            names = {n for n in listed if isinstance(n, str) and _safe_relative(n)}
            return names | set(_LEGACY_RUN_FILES) | {"checkpoint/"}
    return set()


def record(directory: str | os.PathLike, names: Iterable[str]) -> None:
    """Add ``names`` (relative paths; ``x/`` for a subtree) to ``directory``'s owned list."""
    directory = Path(directory)
    names = set(names)
    for name in names:
        if not _safe_relative(name):
            raise ValueError(f"{name!r}: not a relative path inside {directory}")
    known = owned_paths(directory) if (directory / OWNED_LIST).is_file() else set()
    if names <= known:
        return
    atomic_write(directory / OWNED_LIST, json.dumps(sorted(known | names), indent=1).encode())


def write_owned(directory: str | os.PathLike, name: str, data: bytes) -> Path:
    """Write ``directory/name`` atomically and record it as jaxdqn's."""
    directory = Path(directory)
    path = directory / name
    path.parent.mkdir(parents=True, exist_ok=True)
    record(directory, [name])
    atomic_write(path, data)
    return path


def foreign_entries(directory: Path) -> list[str]:
    """Paths under ``directory`` that jaxdqn did not write (links are never followed)."""
    if not directory.is_dir():
        return []
    owned = owned_paths(directory)
    subtrees = tuple(n for n in owned if n.endswith("/"))
    foreign = []
    for root, dirs, files in os.walk(directory):
        rel_root = Path(root).relative_to(directory).as_posix()
        prefix = "" if rel_root == "." else rel_root + "/"
        if prefix and prefix.startswith(subtrees):
            if prefix in subtrees:  # a subtree jaxdqn owns whole: what in it is not its own?
                foreign += [prefix + n for n in _foreign_in_subtree(Path(root), prefix)]
            dirs[:] = []
            continue
        for name in [*files, *(d for d in dirs if os.path.islink(os.path.join(root, d)))]:
            rel = prefix + name
            if rel in owned or (not prefix and _is_bookkeeping(directory, name)):
                continue
            if is_interrupted_write(name):
                continue
            foreign.append(rel)
        dirs[:] = [d for d in dirs if not os.path.islink(os.path.join(root, d))]
    return sorted(foreign)


# What an orbax checkpoint folder holds at its top level: jaxdqn's record of the latest step,
# one folder per saved step, and the temporary folders of a save in progress (its temporary
# ``latest.json`` is an interrupted ``atomic_write``).
_CHECKPOINT_ENTRY = re.compile(r"latest\.json|step_\d+(\.orbax-checkpoint-tmp.*)?")


def _foreign_in_subtree(folder: Path, prefix: str) -> list[str]:
    """Entries of an owned subtree that jaxdqn did not write: a sub-run (``runs/NAME/``) is
    checked by its own record, a checkpoint folder by orbax's layout; so a user's file put
    inside one is not deleted with it."""
    if owned_paths(folder):
        return foreign_entries(folder)
    parts = prefix.rstrip("/").split("/")
    if parts[-1] == "checkpoint":
        return _foreign_in_checkpoint(folder, named_calls=True)
    if parts[-2:-1] == ["checkpoints"]:  # one experiment's arm: checkpoints/<arm>/
        return _foreign_in_checkpoint(folder, named_calls=False)
    return []


def _foreign_in_checkpoint(folder: Path, named_calls: bool) -> list[str]:
    """Entries of a checkpoint folder outside orbax's layout. With ``named_calls``, a folder
    in it that holds a checkpoint of its own (``checkpoint/<call>/latest.json``: one per
    ``jaxdqn.sweep`` call an experiment makes) is checked by the same layout."""
    left = []
    for name in sorted(os.listdir(folder)):
        path = folder / name
        if os.path.islink(path):
            left.append(name)
        elif _CHECKPOINT_ENTRY.fullmatch(name) or is_interrupted_write(name):
            continue
        elif named_calls and path.is_dir() and (path / "latest.json").is_file():
            left += [f"{name}/{n}" for n in _foreign_in_checkpoint(path, named_calls=False)]
        else:
            left.append(name)
    return left


def remove_owned(directory: Path) -> list[str]:
    """Delete what jaxdqn wrote in ``directory`` (with the temporary files of writes a kill
    interrupted) and then the empty folders (the directory too, once empty). Returns the
    paths left, which jaxdqn did not write.

    Every path is reached folder by folder without following a link (``dir_fd`` and
    ``O_NOFOLLOW``): a listed ``sub/file`` whose ``sub`` is a link to a folder elsewhere is
    left alone, so a crafted ``.jaxdqn-files`` cannot delete anything outside ``directory``.
    """
    left = foreign_entries(directory)
    owned = owned_paths(directory)
    for name in sorted(owned, reverse=True):
        _remove_inside(directory, name.rstrip("/"), subtree=name.endswith("/"))
    for name in (OWNED_LIST, LOCK_NAME):
        _remove_inside(directory, name, subtree=False)
    folders = {p for n in owned for p in Path(n).parents if p != Path(".")}
    for folder in [Path("."), *folders]:  # what a kill inside atomic_write left there
        with contextlib.suppress(OSError):
            for name in os.listdir(directory / folder):
                if is_interrupted_write(name):
                    _remove_inside(directory, (folder / name).as_posix(), subtree=False)
    for folder in sorted(folders, key=lambda p: -len(p.parts)):
        _remove_inside(directory, folder.as_posix(), subtree=False, folder=True)
    with contextlib.suppress(OSError):
        directory.rmdir()  # only once empty: a folder that still holds other files stays
    return left


def _remove_inside(directory: Path, name: str, *, subtree: bool, folder: bool = False) -> None:
    """Remove ``directory/name`` without following a link on the way: a file or link is
    unlinked, a real folder removed whole if ``subtree``, or if empty if ``folder``."""
    parent = _open_parent(directory, name)
    if parent is None:
        return
    leaf = Path(name).name
    try:
        try:
            mode = os.stat(leaf, dir_fd=parent, follow_symlinks=False).st_mode
        except FileNotFoundError:
            return
        if stat.S_ISDIR(mode):
            if subtree and _foreign_in_subtree(directory / name, name + "/"):
                _remove_subtree_but_foreign(directory / name, name)
            elif subtree:
                shutil.rmtree(leaf, dir_fd=parent)  # fd-based: does not follow links inside
            elif folder:
                with contextlib.suppress(OSError):
                    os.rmdir(leaf, dir_fd=parent)  # only once empty
        elif not folder:
            os.unlink(leaf, dir_fd=parent)
    finally:
        os.close(parent)


def _remove_subtree_but_foreign(folder: Path, name: str) -> None:
    """An owned subtree that holds somebody else's file: remove jaxdqn's part of it only (a
    sub-run by its own record, a checkpoint folder entry by entry)."""
    if owned_paths(folder):
        remove_owned(folder)
        return
    for entry in os.listdir(folder):
        if _CHECKPOINT_ENTRY.fullmatch(entry) or is_interrupted_write(entry):
            _remove_inside(folder, entry, subtree=True)


def _open_parent(directory: Path, name: str) -> int | None:
    """A descriptor of the folder that holds ``directory/name``, opened one component at a
    time with ``O_NOFOLLOW``; None if a component is missing, a file or a link."""
    flags = os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC
    try:
        fd = os.open(directory, flags)  # the directory itself may be a link the user chose
    except OSError:
        return None
    for part in Path(name).parts[:-1]:
        try:
            child = os.open(part, flags | os.O_NOFOLLOW, dir_fd=fd)
        except OSError:
            os.close(fd)
            return None
        os.close(fd)
        fd = child
    return fd


# ``atomic_write``'s temporary file for ``NAME``: ``.NAME.<mkstemp's 8 characters>.tmp``.
_INTERRUPTED_WRITE = re.compile(r"\.(?P<target>.+)\.[a-z0-9_]{8}\.tmp")


def is_interrupted_write(name: str, target: str | None = None) -> bool:
    """Whether ``name`` is the temporary file of an ``atomic_write`` (of the file ``target``,
    if given) that a kill left before its rename."""
    match = _INTERRUPTED_WRITE.fullmatch(name)
    return match is not None and target in (None, match["target"])


def atomic_write(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same directory, with the
    permissions the umask gives a new file (``0o644`` under the usual ``022``)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException as error:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(error, OSError) and error.filename is None:  # a full disk names no file
            raise OSError(error.errno, error.strerror, str(path)) from error
        raise


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _safe_relative(name: str) -> bool:
    parts = Path(name).parts
    return bool(parts) and not Path(name).is_absolute() and ".." not in parts


def check_writable_path(path: Path, what: str) -> None:
    """Refuse ``path`` if it is a file or lies inside one, or if its nearest existing folder
    cannot be written."""
    if path.exists() and not path.is_dir():
        raise OutputError(f"{what} {path}: exists and is not a directory")
    parent = path
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"{what} {path}: {parent} is a file, not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{what} {path}: {parent} is not writable")


def check_figure_path(path: Path) -> None:
    """Refuse a ``jaxdqn plot --out`` that could destroy something: it must name a ``.png``;
    an existing one must be a PNG file, not a link, and not a file of a jaxdqn directory (a
    run's own ``learning_curve.png`` is the run's)."""
    if path.suffix.lower() != ".png":
        raise OutputError(f"--out {path}: must name a .png file")
    check_writable_path(path.parent, "--out")
    if path.is_symlink():
        raise OutputError(f"--out {path}: is a link; jaxdqn does not write through links")
    if path.exists():
        if not path.is_file():
            raise OutputError(f"--out {path}: exists and is not a file")
        with open(path, "rb") as handle:
            if handle.read(8) != b"\x89PNG\r\n\x1a\n":
                raise OutputError(
                    f"--out {path}: exists and is not a PNG; jaxdqn replaces no other file"
                )
    if path.parent.is_dir() and path.name in owned_paths(path.parent):
        raise OutputError(f"--out {path}: belongs to the jaxdqn run in {path.parent}")


# --------------------------------------------------------------------------------------------
# Locking
# --------------------------------------------------------------------------------------------


class DirectoryLock:
    """An exclusive ``flock`` on ``directory/.jaxdqn.lock``; released when the process dies."""

    def __init__(self, directory: Path):
        self.path = directory / LOCK_NAME
        self.fd: int | None = None

    def acquire(self) -> None:
        """Lock the file, refusing a link in its place (``O_NOFOLLOW``): a planted
        ``.jaxdqn.lock`` link to a user's file is never opened for writing. A lock taken on a
        file that its holder unlinked meanwhile is dropped and taken again on the new file."""
        while True:
            try:
                fd = os.open(
                    self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666
                )
            except OSError as error:
                if error.errno == errno.ELOOP:
                    raise OutputError(
                        f"{self.path}: is a symbolic link, which jaxdqn does not follow; "
                        "remove it or choose another directory"
                    ) from None
                raise
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.read(fd, 64).decode(errors="replace").strip() or "unknown"
                os.close(fd)
                raise OutputError(
                    f"{self.path.parent} is being written by another jaxdqn process (PID "
                    f"{holder}); wait for it or choose another directory"
                ) from None
            if _same_file(fd, self.path):
                break
            os.close(fd)  # the holder released and unlinked it between our open and flock
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self.fd = fd

    def release(self) -> None:
        if self.fd is None:
            return
        # Unlink while still holding the lock: a process that opened this file meanwhile
        # finds, once it gets the lock, that the path no longer names it, and retries.
        if _same_file(self.fd, self.path):
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)
        os.close(self.fd)
        self.fd = None


def lock_holder(directory: Path) -> str | None:
    """The PID written in ``directory``'s lock if a live process holds it, else None. Only
    reads: a probe taken before anything in the directory is looked at or removed."""
    try:
        fd = os.open(directory / LOCK_NAME, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError:
        return None  # no lock file (a link under its name is refused as a foreign entry)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return os.read(fd, 64).decode(errors="replace").strip() or "unknown"
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def _same_file(fd: int, path: Path) -> bool:
    try:
        named = os.lstat(path)
    except FileNotFoundError:
        return False
    held = os.fstat(fd)
    return (named.st_dev, named.st_ino) == (held.st_dev, held.st_ino)


# --------------------------------------------------------------------------------------------
# Planning a run's output
# --------------------------------------------------------------------------------------------


def _exchange(a: Path, b: Path) -> bool:
    """Swap two directories atomically with Linux's ``renameat2(RENAME_EXCHANGE)``; False
    where the C library or the file system does not offer it (then two renames are used)."""
    libc = ctypes.CDLL(None, use_errno=True)
    renameat2 = getattr(libc, "renameat2", None)
    if renameat2 is None:
        return False
    at_fdcwd, rename_exchange = -100, 2
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP):
        return False
    raise OSError(code, os.strerror(code), str(a), None, str(b))


def staging_path(out: Path) -> Path:
    """The sibling folder a replacement of ``out`` is written into before the swap."""
    return out.parent / f".{out.name}.jaxdqn-staging"


@dataclasses.dataclass
class RunOutput:
    """Where a run is written (``work``) and where it ends up (``target``)."""

    target: Path
    work: Path
    resume: bool
    locks: list[DirectoryLock] = dataclasses.field(default_factory=list)

    @property
    def staged(self) -> bool:
        return self.work != self.target

    @property
    def old_path(self) -> Path:
        """Where the replaced run goes during the swap (deleted unless it holds other files)."""
        return self.target.parent / f".{self.target.name}.jaxdqn-old"

    def commit(self) -> list[str]:
        """Put a staged replacement in place of the old run, then delete the old run's files.
        Returns paths the old directory still holds (files jaxdqn did not write).

        Where the OS can (Linux ``renameat2(RENAME_EXCHANGE)``) the two directories trade
        places in one atomic step: a reader sees the old run or the new one, never neither."""
        if not self.staged:
            return []
        staged, target = self.work, self.target
        if target.exists() and _exchange(staged, target):
            old = staged  # the staging path now holds the old run
        else:
            old = self.old_path
            if old.exists():
                if foreign_entries(old):
                    raise OutputError(f"{old}: left by an earlier replacement, holds other files")
                remove_owned(old)
            if target.exists():
                os.rename(target, old)
            os.rename(staged, target)
        moved = {staged: target, target: old}
        for held in self.locks:  # each lock file moved with its directory
            held.path = moved.get(held.path.parent, held.path.parent) / LOCK_NAME
        self.work = target
        return remove_owned(old) if old.exists() else []

    def discard(self) -> None:
        """Delete a staged replacement that failed (the old run is untouched)."""
        if self.staged and self.work.exists():
            remove_owned(self.work)

    def release(self) -> None:
        for lock in self.locks:
            lock.release()
        self.locks.clear()


def prepare_output(
    out: str | os.PathLike,
    *,
    overwrite: bool,
    resume: bool,
    finished: str,
    kind: str = "run",
    lock: bool = True,
) -> RunOutput:
    """Check ``out`` and lock it for a run; ``finished`` names the file a finished run holds.

    - a new or empty directory is written in place;
    - a finished run is replaced only with ``overwrite``, and only if every file in it is
      jaxdqn's: the new run is staged beside it and swapped in when it finishes;
    - an interrupted run is continued with ``resume`` or replaced with ``overwrite``;
      ``overwrite`` with ``resume`` continues an interrupted replacement;
    - a directory jaxdqn did not write is refused, naming what is in it.
    """
    out = _absolute(Path(out))
    check_writable_path(out, "--out")
    staging = staging_path(out)
    for directory in (out, staging):  # a live run first: never "interrupted", never wiped
        holder = lock_holder(directory) if directory.is_dir() else None
        if holder is not None:
            raise OutputError(
                f"--out {out} is being written by another jaxdqn process (PID {holder}); "
                "wait for it or choose another directory"
            )
    _recover_interrupted_swap(out)
    content = _content(out)
    if content is not None and not owned_paths(out):
        raise OutputError(
            f"--out {out}: not empty and not written by jaxdqn (holds {_listing(content)}); "
            "jaxdqn writes only into a new or empty directory or one of its own"
        )
    found = directory_kind(out) if content is not None else None
    if found is not None and found != kind and (resume or not overwrite):
        only = f"; --resume continues only a {kind}" if resume else ""
        raise OutputError(
            f"--out {out}: holds a jaxdqn {found}, not a {kind}{only}: choose another "
            "directory, or pass --overwrite to replace it"
        )
    is_finished = (
        content is not None and (out / finished).is_file() and finished in owned_paths(out)
    )
    if overwrite:
        if content is not None and (foreign := foreign_entries(out)):
            raise OutputError(
                f"--out {out}: holds files jaxdqn did not write ({_listing(foreign)}); "
                "--overwrite replaces only jaxdqn's own directories: move them away first"
            )
        if content is None and not resume:
            return _locked(RunOutput(out, out, resume=False), lock)
        staged_content = _content(staging)
        if staged_content is not None and foreign_entries(staging):
            raise OutputError(f"{staging}: holds files jaxdqn did not write; move it away")
        if resume:
            if staged_content is not None and directory_kind(staging) not in (None, kind):
                raise OutputError(
                    f"{staging}: holds a jaxdqn {directory_kind(staging)}, not a {kind}: "
                    "--overwrite --resume continues only a replacement of the same kind"
                )
            if staged_content is None:
                raise OutputError(
                    f"--out {out}: no interrupted replacement to resume ({staging} holds "
                    "none); drop --resume to replace the run, or --overwrite to continue it"
                )
            return _locked(RunOutput(out, staging, resume=True), lock, out)
        if Path.cwd().resolve().is_relative_to(out.resolve()):
            raise OutputError(
                f"--out {out}: replacing a run swaps its directory, and this process is "
                "inside it; run from its parent (e.g. cd .. and pass the directory's name)"
            )
        if staged_content is not None:
            remove_owned(staging)
        staging.mkdir(parents=True, exist_ok=True)
        return _locked(RunOutput(out, staging, resume=False), lock, out)
    if is_finished:
        hint = "nothing to resume" if resume else "pass --overwrite to replace it"
        raise OutputError(f"--out {out}: holds a finished {kind}; {hint}")
    if content is None:
        if resume:
            raise OutputError(f"--out {out}: holds no interrupted {kind} to resume; drop --resume")
        return _locked(RunOutput(out, out, resume=False), lock)
    if not resume:
        raise OutputError(
            f"--out {out}: holds an interrupted {kind}; pass --resume to continue it or "
            "--overwrite to replace it"
        )
    if foreign := foreign_entries(out):
        raise OutputError(
            f"--out {out}: holds files jaxdqn did not write ({_listing(foreign)}); --resume "
            "continues only a directory of jaxdqn's own files: move them away first"
        )
    return _locked(RunOutput(out, out, resume=True), lock)


def directory_kind(directory: Path) -> str | None:
    """What jaxdqn wrote in ``directory``: an "experiment" (its ``experiment.json``), a
    "run" (``jaxdqn train``'s files), or None where it wrote nothing."""
    owned = owned_paths(directory)
    if not owned:
        return None
    return "experiment" if "experiment.json" in owned else "run"


def is_inside(path: Path, folder: Path) -> bool:
    """Whether ``path`` is ``folder`` or lies under it (both made absolute, links kept)."""
    return Path(os.path.abspath(path)).is_relative_to(os.path.abspath(folder))


def _absolute(out: Path) -> Path:
    """``out`` as an absolute path, through a link the user named (``--out`` a link to a
    folder): the swap then replaces the folder, and the link keeps pointing at the new run."""
    return Path(os.path.realpath(out)) if out.is_symlink() else Path(os.path.abspath(out))


def _recover_interrupted_swap(out: Path) -> None:
    """Put back a finished run that an interrupt left aside between the swap's two renames
    (where the atomic exchange is not available): ``.NAME.jaxdqn-old`` without ``NAME``."""
    old = out.parent / f".{out.name}.jaxdqn-old"
    if old.is_dir() and not old.is_symlink() and not out.exists() and owned_paths(old):
        os.rename(old, out)
        print(f"jaxdqn: {out} restored from {old}, where an interrupted replacement left it")


def _content(directory: Path) -> list[str] | None:
    """The entries of ``directory`` other than jaxdqn's bookkeeping; None if there are none."""
    if not directory.is_dir():
        return None
    names = sorted(n for n in os.listdir(directory) if not _is_bookkeeping(directory, n))
    return names or None


def _is_bookkeeping(directory: Path, name: str) -> bool:
    """``.jaxdqn-files`` or ``.jaxdqn.lock`` as jaxdqn writes them: a regular file, not a link
    (a planted link under that name is somebody else's entry)."""
    if name not in _BOOKKEEPING:
        return False
    try:
        return stat.S_ISREG(os.lstat(directory / name).st_mode)
    except FileNotFoundError:
        return False


def _listing(names: list[str], limit: int = 5) -> str:
    shown = ", ".join(repr(n) for n in names[:limit])
    return shown + (f" and {len(names) - limit} more" if len(names) > limit else "")


def _locked(output: RunOutput, lock: bool, *also: Path) -> RunOutput:
    if not lock:
        return output
    directories = [output.work, *also]
    try:
        for directory in directories:
            directory.mkdir(parents=True, exist_ok=True)
            held = DirectoryLock(directory)
            held.acquire()
            output.locks.append(held)
    except BaseException:
        output.release()
        raise
    return output


@contextlib.contextmanager
def locked_output(**kwargs) -> Iterator[RunOutput]:
    output = prepare_output(**kwargs)
    try:
        yield output
    finally:
        output.release()
