"""Importing this module registers every built-in method."""

from searchtrack.methods import exhaustive, nearest_frontier, ours, swarm  # noqa: F401
