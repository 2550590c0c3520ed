"""searchtrack: multi-agent active search and tracking of moving targets.

Quick start::

    from searchtrack import Scenario, run_mission
    result = run_mission(Scenario(), method="nearest-frontier", seed=7)
    result.metrics
"""

__version__ = "0.1.0"

from searchtrack.errors import ConfigError, MapError, SearchtrackError, UnknownNameError
from searchtrack.replay import Replay
from searchtrack.scenario import Scenario
from searchtrack.sim.engine import Mission, MissionResult, run_mission

__all__ = [
    "ConfigError",
    "MapError",
    "Mission",
    "MissionResult",
    "Replay",
    "Scenario",
    "SearchtrackError",
    "UnknownNameError",
    "__version__",
    "run_mission",
]
