"""Search-and-track methods: the interface, the registry and the built-in methods."""

from searchtrack.methods.base import (
    BeliefView,
    Commands,
    Detection,
    Method,
    MethodParams,
    MissionContext,
    TeamView,
    Track,
    make_method,
    method_names,
    register,
)

__all__ = [
    "BeliefView",
    "Commands",
    "Detection",
    "Method",
    "MethodParams",
    "MissionContext",
    "TeamView",
    "Track",
    "make_method",
    "method_names",
    "register",
]
