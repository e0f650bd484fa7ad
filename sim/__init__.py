"""Simulated worlds of Smart 2002 (appendix A, chapter 7) as Gymnasium environments.

Importing this package registers ``jaql/MountainCar-v0``, ``jaql/LineCar-v0``,
``jaql/Corridor-v0`` and ``jaql/Obstacles-v0`` (keyword ``n_obstacles``, 0 to 2).
"""

from sim.registry import register_all

register_all()
