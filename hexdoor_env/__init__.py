"""hexdoor: a six-parallel-legged robot opens a door by force sensing alone."""

from __future__ import annotations

from hexdoor_env.geometry import DEFAULT_GEOMETRY, RobotGeometry

__all__ = ["DEFAULT_GEOMETRY", "RobotGeometry"]
