"""Optional dependencies: is an extra's package there, and inside the bounds jaxdqn declares?

The bounds are read from jaxdqn's own installed metadata (``pyproject.toml``'s extras), so they
are written once. ``require_extra`` raises ``DependencyError`` naming the package, the version
installed and the bound or extra that fixes it, before anything is built.
"""

from __future__ import annotations

import functools
from importlib import metadata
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
