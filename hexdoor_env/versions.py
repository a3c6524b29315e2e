"""Versions of the installed packages a run's numbers depend on, for the records runs write."""

from __future__ import annotations

import importlib.metadata

# Episodes are bit-identical only under the same MuJoCo and numpy builds (constraints.txt pins them).
VERSIONED_PACKAGES = ("mujoco", "numpy", "gymnasium", "stable-baselines3", "torch")


def package_versions() -> dict[str, str | None]:
    """Installed versions of :data:`VERSIONED_PACKAGES` by distribution name (None: not installed).

    Read from the package metadata, so that recording them imports nothing (torch is slow to import).
    """
    found: dict[str, str | None] = {}
    for name in VERSIONED_PACKAGES:
        try:
            found[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            found[name] = None
    return found
