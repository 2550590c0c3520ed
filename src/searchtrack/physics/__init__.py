"""3D physics checks of the 2D engine (issue 18): the same mission run in MuJoCo.

``pip install -e '.[physics]'`` installs MuJoCo; :mod:`searchtrack.physics.mujoco_sim` builds the
world and :class:`~searchtrack.physics.mujoco_sim.PhysicsMission` runs a mission in it.
"""

from __future__ import annotations

#: Physics back ends ``searchtrack run --physics`` knows.
PHYSICS_ENGINES = ("mujoco",)
