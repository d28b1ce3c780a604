"""Optional dependencies: is an extra's package there, and inside the bounds jaxdqn declares?
And jaxdqn's own source: its digest and the git commit it is imported from.

The bounds are read from jaxdqn's own installed metadata (``pyproject.toml``'s extras), so they
are written once. ``require_extra`` raises ``DependencyError`` naming the package, the version
installed and the bound or extra that fixes it, before anything is built.
"""

from __future__ import annotations

import functools
import hashlib
import subprocess
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from packaging.requirements import Requirement

# ``packaging`` is imported where a bound is read, not with this module: every ``train`` imports
# ``jaxdqn.envs``, which imports this, and ``packaging.requirements`` alone took ~0.03 s of that
# import (``python -X importtime -c "import jaxdqn; jaxdqn.train"``).

# Why a bound exists, said beside the error (pyproject.toml carries the same line as a comment).
_WHY = {
    "mujoco": "brax 0.14 reads MjModel.geom_solmix, which mujoco 4.1 removed",
    "mujoco-mjx": "mujoco-mjx 4.1 needs mujoco 4.1, which brax 0.14 cannot load",
}


class DependencyError(ValueError):
    """An optional dependency is missing or outside jaxdqn's bounds."""


@functools.cache
def extra_requirements(extra: str) -> tuple[Requirement, ...]:
    """The requirements ``pip install 'jaxdqn[extra]'`` installs, one level of extras deep
    (``gymnasium[box2d]`` brings gymnasium's own box2d requirements). Empty when jaxdqn's
    metadata is not installed (running from a source tree)."""
    from packaging.requirements import Requirement

    try:
        declared = metadata.requires("jaxdqn") or []
    except metadata.PackageNotFoundError:
        return ()
    found = []
    for text in declared:
        requirement = Requirement(text)
        if requirement.marker is None or not requirement.marker.evaluate({"extra": extra}):
            continue
        found.append(requirement)
        for inner in requirement.extras:
            found.extend(_own_extra(requirement.name, inner))
    return tuple(found)


def _own_extra(package: str, extra: str) -> list[Requirement]:
    from packaging.requirements import Requirement

    try:
        declared = metadata.requires(package) or []
    except metadata.PackageNotFoundError:
        return []
    out = []
    for text in declared:
        requirement = Requirement(text)
        marker = requirement.marker
        if marker is not None and marker.evaluate({"extra": extra}):
            out.append(requirement)
    return out


def installed_version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def problems(extra: str) -> list[str]:
    """One line per package of ``extra`` that is missing or outside its bound."""
    from packaging.utils import canonicalize_name

    lines = []
    for requirement in extra_requirements(extra):
        name = canonicalize_name(requirement.name)
        version = installed_version(requirement.name)
        if version is None:
            lines.append(f"{requirement.name} is not installed")
        elif requirement.specifier and not requirement.specifier.contains(
            version, prereleases=True
        ):
            why = f" ({_WHY[name]})" if name in _WHY else ""
            lines.append(
                f"{requirement.name} {version} is installed, jaxdqn[{extra}] needs "
                f"{requirement.name}{requirement.specifier}{why}: "
                f"pip install '{requirement.name}{requirement.specifier}'"
            )
    return lines


def require_extra(extra: str, what: str) -> None:
    """Raise ``DependencyError`` if ``what`` (e.g. an env id) cannot run for want of ``extra``."""
    found = problems(extra)
    if found:
        raise DependencyError(
            f"{what} needs jaxdqn[{extra}]: {'; '.join(found)} "
            f"(pip install 'jaxdqn[{extra}]' installs the tested versions)"
        )


def describe_failure(extra: str, packages: tuple[str, ...], what: str, error: BaseException) -> str:
    """A message for an error raised inside an optional dependency that passed its bounds."""
    versions = ", ".join(f"{p} {installed_version(p) or 'not installed'}" for p in packages)
    return (
        f"{what}: {type(error).__name__} inside {packages[0]} ({error}); installed: {versions}. "
        f"jaxdqn[{extra}] was tested with the versions in requirements/tested.txt: "
        f"pip install 'jaxdqn[{extra}]' -c requirements/tested.txt"
    )


@functools.cache
@functools.cache
def source_digest() -> str:
    """A digest of every module of the installed jaxdqn package (the program store's key and
    a saved run's ``jaxdqn_source``), read once per process: a run that lasts hours records
    the source it started with, not files edited while it trained."""
    root = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


@functools.cache
def source_commit() -> str | None:
    """The git commit of the checkout jaxdqn's package is imported from (``+modified`` where
    the package's files differ from it), or None: not a git checkout, the package not tracked
    in it (a wheel installed into a venv inside some repository), or no git."""
    package = Path(__file__).resolve().parent

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(
                ["git", "-C", str(package), *args], capture_output=True, text=True, timeout=10
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout.strip() if done.returncode == 0 else None

    if git("ls-files", "--error-unmatch", "__init__.py") is None:
        return None
    head = git("rev-parse", "HEAD")
    if not head:
        return None
    changes = git("status", "--porcelain", "--untracked-files=no", "--", ".")
    return head + ("+modified" if changes else "")
