"""Importing this module registers every built-in method."""

from searchtrack.methods import (  # noqa: F401
    central_kf,
    exhaustive,
    hybrid,
    independent,
    nearest_frontier,
    random_frontier,
    rl_policy,
    swarm,
)
