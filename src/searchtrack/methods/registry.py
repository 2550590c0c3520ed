"""Importing this module registers every built-in method."""

from searchtrack.methods import (  # noqa: F401
    nearest_frontier,
)
