"""Importing this module registers every built-in method."""

from searchtrack.methods import exhaustive, nearest_frontier, ours, swarm  # noqa: F401
from searchtrack.methods import central_kf, independent, random_frontier  # noqa: F401
