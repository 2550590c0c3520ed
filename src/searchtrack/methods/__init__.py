"""Search-and-track methods: the contract, the registry and the built-in methods."""

from searchtrack.methods.base import (
    AgentPolicy,
    AgentView,
    BeliefView,
    Command,
    Detection,
    HQPolicy,
    HQView,
    Method,
    MethodParams,
    MissionContext,
    Track,
    make_method,
    method_names,
    register,
)

__all__ = [
    "AgentPolicy",
    "AgentView",
    "BeliefView",
    "Command",
    "Detection",
    "HQPolicy",
    "HQView",
    "Method",
    "MethodParams",
    "MissionContext",
    "Track",
    "make_method",
    "method_names",
    "register",
]
