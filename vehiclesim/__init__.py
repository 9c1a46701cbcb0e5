"""Physics in the loop: a PyBullet car on terrain, its ground truth, virtual sensors.

Frames and names follow :mod:`align` (see its docstring). In addition:
w  the PyBullet world frame, x East, y North, z Up (flat, constant gravity); it is
   taken as the ENU frame at the scenario's origin, and the true geodetic position is
   integrated from the chassis velocity, never read from the flat world.
The vehicle frame m has its origin at the rear axle centre (midpoint of the rear wheel
centres at static ride height): lever arms in scenario files are m-frame offsets from
that point. Only ``vehiclesim.physics.world`` imports pybullet; only ``vehiclesim.output.recording``
imports rerun.
"""

from align import __version__

__all__ = ["__version__"]
