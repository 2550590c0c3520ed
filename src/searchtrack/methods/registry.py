"""Importing this module registers every built-in method."""

from searchtrack.methods import (  # noqa: F401
    central_kf,
    exhaustive,
    independent,
    nearest_frontier,
    ours,
    random_frontier,
    swarm,
)
