"""Random streams: one scenario seed, separate generators per concern.

Every draw in a mission comes from a generator spawned here. Streams are keyed by name (and,
for per-target streams, by the target's index), so what one part of the simulation draws never
shifts another's: two methods run on the same seed face the same targets, moving the same way,
whatever the agents do (common random numbers for paired comparisons).
"""

from __future__ import annotations

import numpy as np

#: Stream names and their fixed ids (never renumber: results depend on them).
STREAMS: dict[str, int] = {
    "positions": 1,  # initial positions (the 'position set')
    "team": 2,  # agents' and reporters' heterogeneous parameters
    "targets": 3,  # target motion, one sub-stream per target
    "sensing": 4,  # detections, measurement noise, localisation noise, false positives
    "reports": 5,  # third-party report times, choices and noise
    "comm": 6,  # message losses
    "method": 7,  # the method's own randomness
    "faults": 8,  # agents' failing radios (publisher loss)
    "dynamics": 9,  # unicycle dynamics: start headings, odometry drift, position fixes
}


def stream(seed: int, name: str, *sub: int) -> np.random.Generator:
    """The generator of stream ``name`` (optionally a numbered sub-stream) for ``seed``."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, STREAMS[name], *sub])))
