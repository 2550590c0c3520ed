"""Importing this module registers every built-in method."""

from searchtrack.methods import nearest_frontier, ours  # noqa: F401
