"""The physical world: route, terrain, tyres and suspension, driver, and the PyBullet
world and simulation step that move the car over them. ``world`` is the only module of
the project that imports pybullet."""
