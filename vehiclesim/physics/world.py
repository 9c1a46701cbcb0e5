"""The PyBullet world: the one module that imports pybullet.

DIRECT mode only. The car is ``assets/car.urdf`` (link frame = the m frame, see
:mod:`vehiclesim`). Its geometry is read back by link and joint NAME (hardpoints from
the ``suspension_*`` joint origins, wheel centres from ``steer_*``, the radius from the
``wheel_*`` cylinders, mass, CoM and inertia from the chassis link) and checked against
:class:`vehiclesim.physics.vehicle.VehicleParams`. The wheels are virtual
(``vehiclesim.physics.vehicle``
computes their forces from analytic ray casts against :class:`vehiclesim.physics.terrain.Terrain`),
so PyBullet simulates the chassis as ONE rigid body with the URDF's mass, inertia and
collision box (the 12 wheel joints as a multibody cost 30-60 us per step for nothing),
with damping 0. PyBullet holds no ground: the body meets the road (when the suspension
bottoms out, on a landing, in a roll-over) through the compliant contact of
:mod:`vehiclesim.physics.body_contact` on the exact terrain, so the world is the car
alone.

PyBullet conventions converted here (the names say both ends): quaternions are scalar
last ``[x, y, z, w]`` (ours: scalar first); the base pose and velocity PyBullet reports
are those of the centre of mass, not of the URDF link origin (the m origin).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pybullet as pb

from align.earth import gravity
from align.rotations import quat_from_rotation_matrix
from vehiclesim.physics.terrain import Terrain
from vehiclesim.physics.vehicle import VehicleParams, static_ride_height
from vehiclesim.scenario import Scenario
from vehiclesim.truth.types import WHEEL_NAMES, ChassisState, WheelState

CAR_URDF = Path(__file__).resolve().parents[2] / "assets" / "car.urdf"
_GEOMETRY_TOL_M = 1e-4  # m: URDF geometry must match VehicleParams to this


def quat_wxyz_from_xyzw(q_xyzw: tuple[float, ...]) -> np.ndarray:
    """PyBullet quaternion (scalar last) -> ours (scalar first), shape (4,)."""
    return np.array((q_xyzw[3], q_xyzw[0], q_xyzw[1], q_xyzw[2]))


def quat_xyzw_from_wxyz(q_wxyz: np.ndarray) -> tuple[float, float, float, float]:
    """Ours (scalar first) -> PyBullet (scalar last)."""
    return (float(q_wxyz[1]), float(q_wxyz[2]), float(q_wxyz[3]), float(q_wxyz[0]))


def C_from_quat_xyzw(q: tuple[float, ...]) -> np.ndarray:
    """Rotation matrix (3, 3) of a PyBullet quaternion (body to world)."""
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def m_origin_from_com(
    p_com_w: np.ndarray,
    v_com_w: np.ndarray,
    omega_w: np.ndarray,
    C_m_w: np.ndarray,
    com_m: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity (3,) of the m origin from the CoM's (rigid body)."""
    r = C_m_w @ com_m  # m origin -> CoM
    w = omega_w
    w_x_r = np.array(
        (w[1] * r[2] - w[2] * r[1], w[2] * r[0] - w[0] * r[2], w[0] * r[1] - w[1] * r[0])
    )  # np.cross is slow on (3,) arrays
    return p_com_w - r, v_com_w - w_x_r


def com_from_m_origin(p_m_w: np.ndarray, C_m_w: np.ndarray, com_m: np.ndarray) -> np.ndarray:
    """CoM position (3,) in w from the m origin's."""
    return p_m_w + C_m_w @ com_m


def C_m_w_on_surface(yaw: float, normal_w: np.ndarray) -> np.ndarray:
    """Chassis attitude (3, 3) with z_m along the surface normal and y_m in the vertical
    plane of heading ``yaw`` (rad, CCW from north)."""
    z = normal_w / np.linalg.norm(normal_w)
    f = np.array((-math.sin(yaw), math.cos(yaw), 0.0))
    y = f - (f @ z) * z
    y /= np.linalg.norm(y)
    return np.column_stack((np.cross(y, z), y, z))


def quat_xyzw_from_C(C: np.ndarray) -> tuple[float, float, float, float]:
    """PyBullet quaternion of a rotation matrix (body to world)."""

    return quat_xyzw_from_wxyz(quat_from_rotation_matrix(C))


class World:
    """A PyBullet DIRECT client holding the car (and nothing else).

    ``World(scenario, terrain, params)``: gravity ``(0, 0, -g)`` with g the normal
    gravity at the scenario origin (so the flat world's gravity matches the Earth model
    at the start), step ``1 / physics.rate_hz``, the car at the route start at the
    static ride height on the terrain, yaw = the route's initial direction. ``body``
    (mass kg, CoM (3,) m in m, principal inertia (3,) kg m^2) replaces the URDF's
    whole-car body after the URDF is checked: the sprung chassis when the wheels have
    mass (:func:`vehiclesim.physics.unsprung.sprung_body`).
    """

    def __init__(
        self,
        scenario: Scenario,
        terrain: Terrain,
        params: VehicleParams,
        urdf_path: Path = CAR_URDF,
        body: tuple[float, np.ndarray, np.ndarray] | None = None,
    ):
        self.scenario = scenario
        self.terrain = terrain
        self.params = params
        self.dt = 1.0 / scenario.physics.rate_hz
        self.t = 0.0
        self.g = gravity(math.radians(scenario.origin.lat_deg), scenario.origin.h_m)
        self.cid = pb.connect(pb.DIRECT)
        c = self.cid
        pb.setGravity(0.0, 0.0, -self.g, physicsClientId=c)
        pb.setTimeStep(self.dt, physicsClientId=c)
        self.com_m = np.asarray(params.com_m, dtype=float)
        self._com_list = self.com_m.tolist()
        yaw0 = float(terrain.route.yaw(0.0))
        xy0 = np.zeros((1, 2))
        C0 = C_m_w_on_surface(yaw0, terrain.normal(xy0)[0])
        p0 = np.array((0.0, 0.0, float(terrain.height(xy0)[0]))) + C0[:, 2] * static_ride_height(
            params
        )
        # The URDF is the single source of the car's geometry: load it, check it against
        # VehicleParams by link/joint name, then simulate its chassis as ONE rigid body
        # with the URDF's mass, inertia and collision box. The wheel links and their 12
        # joints are drawing only, and as a multibody they cost ~30-60 us per
        # stepSimulation against ~2 us for the single body (measured here).
        urdf_car = pb.loadURDF(
            str(urdf_path),
            basePosition=p0.tolist(),
            baseOrientation=quat_xyzw_from_C(C0),
            flags=pb.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=c,
        )
        try:
            self._check_and_read_geometry(urdf_car)
        except ValueError:
            pb.disconnect(c)
            raise
        box = pb.getCollisionShapeData(urdf_car, -1, physicsClientId=c)
        if len(box) != 1 or box[0][2] != pb.GEOM_BOX:
            raise ValueError("car URDF: the chassis needs exactly one box collision shape")
        half = (np.asarray(box[0][3]) / 2.0).tolist()
        # Reported relative to the CoM frame; createMultiBody wants the link frame.
        frame_m = (np.asarray(box[0][5]) + self.com_m).tolist()
        pb.removeBody(urdf_car, physicsClientId=c)
        if body is not None:
            # The box stays where the URDF has it in m (frame_m above); only the mass,
            # the CoM and the inertia change.
            mass, com_m, inertia = body
            self.urdf_mass = float(mass)
            self.inertia_diag = np.asarray(inertia, dtype=float)
            self.com_m = np.asarray(com_m, dtype=float)
            self._com_list = self.com_m.tolist()
        shape = pb.createCollisionShape(
            pb.GEOM_BOX, halfExtents=half, collisionFramePosition=frame_m, physicsClientId=c
        )
        self.car = pb.createMultiBody(
            baseMass=self.urdf_mass,
            baseCollisionShapeIndex=shape,
            basePosition=p0.tolist(),
            baseOrientation=quat_xyzw_from_C(C0),
            baseInertialFramePosition=self._com_list,
            physicsClientId=c,
        )
        pb.changeDynamics(
            self.car,
            -1,
            localInertiaDiagonal=self.inertia_diag.tolist(),
            linearDamping=0.0,
            angularDamping=0.0,
            physicsClientId=c,
        )
        self.collision_box_m = (frame_m, half)

    # -- geometry from the URDF ----------------------------------------------------------

    def _check_and_read_geometry(self, car: int) -> None:  # noqa: C901 (one check per part)
        """Read hardpoints, wheel radius, mass and inertia from the URDF by name and
        check them against VehicleParams (ValueError when they disagree)."""
        c = self.cid
        info = {}
        for j in range(pb.getNumJoints(car, physicsClientId=c)):
            ji = pb.getJointInfo(car, j, physicsClientId=c)
            info[ji[1].decode()] = ji
        self.joint_index = {name: ji[0] for name, ji in info.items()}
        self.urdf_joints = {name: ji for name, ji in info.items()}
        hard = np.zeros((4, 3))
        centres = np.zeros((4, 3))
        for i, w in enumerate(WHEEL_NAMES):
            sus = info[f"suspension_{w}"]
            steer = info[f"steer_{w}"]
            if sus[2] != pb.JOINT_PRISMATIC or steer[2] != pb.JOINT_REVOLUTE:
                raise ValueError(f"car URDF: wrong joint types for wheel {w}")
            # Joint frames of children of the base are given relative to the base CoM.
            hard[i] = np.asarray(sus[14]) + self.com_m
            centres[i] = hard[i] + np.asarray(steer[14])
        radii = {}
        for vs in pb.getVisualShapeData(car, physicsClientId=c):
            if vs[2] == pb.GEOM_CYLINDER:
                radii[vs[1]] = vs[3][1]
        wheel_links = [self.joint_index[f"spin_{w}"] for w in WHEEL_NAMES]
        radius = np.array([radii[k] for k in wheel_links])
        dyn = pb.getDynamicsInfo(car, -1, physicsClientId=c)
        mass = dyn[0]
        if np.max(np.abs(np.asarray(dyn[3]) - self.com_m)) > _GEOMETRY_TOL_M:
            raise ValueError(f"car URDF CoM {dyn[3]} differs from VehicleParams.com_m")
        link_mass = sum(
            pb.getDynamicsInfo(car, j, physicsClientId=c)[0]
            for j in range(pb.getNumJoints(car, physicsClientId=c))
        )
        if link_mass > 1e-3 * mass:
            raise ValueError("car URDF: wheel links must have negligible mass")
        p = self.params
        if np.max(np.abs(hard - p.hardpoints_m)) > _GEOMETRY_TOL_M:
            raise ValueError(f"car URDF hardpoints {hard} differ from VehicleParams")
        if np.max(np.abs(centres - p.wheel_centres_m)) > _GEOMETRY_TOL_M:
            raise ValueError("car URDF wheel centres differ from VehicleParams")
        if np.max(np.abs(radius - p.wheel_radius)) > _GEOMETRY_TOL_M:
            raise ValueError(f"car URDF wheel radius {radius} differs from VehicleParams")
        if abs(mass - p.mass) > 1e-6 * p.mass:
            raise ValueError(f"car URDF mass {mass} differs from VehicleParams {p.mass}")
        self.hardpoints_m = hard
        self.wheel_radius = float(radius[0])
        self.urdf_mass = float(mass)
        self.inertia_diag = np.asarray(dyn[2])
        if np.max(np.abs(self.inertia_diag - np.asarray(p.inertia_m))) > 1e-6 * p.mass:
            raise ValueError("car URDF inertia differs from VehicleParams.inertia_m")

    # -- state and forces ----------------------------------------------------------------

    def read_com(self) -> tuple[tuple, tuple, tuple, tuple]:
        """Raw PyBullet base state: CoM position, quaternion xyzw, CoM velocity, omega_w."""
        c = self.cid
        pos, q = pb.getBasePositionAndOrientation(self.car, physicsClientId=c)
        v, w = pb.getBaseVelocity(self.car, physicsClientId=c)
        return pos, q, v, w

    def chassis_state(self, wheels_diag: WheelState) -> ChassisState:
        """The chassis state of the m origin at the current time (see ChassisState)."""
        pos, q, v, w = self.read_com()
        C_m_w = C_from_quat_xyzw(q)
        omega_w = np.array(w)
        p_w, v_w = m_origin_from_com(np.array(pos), np.array(v), omega_w, C_m_w, self.com_m)
        return ChassisState(
            t=self.t,
            p_w=p_w,
            v_w=v_w,
            C_m_w=C_m_w,
            omega_wm_m=C_m_w.T @ omega_w,
            wheels=wheels_diag,
        )

    def apply_forces(self, force_w: np.ndarray, points_w: np.ndarray) -> None:
        """Apply the four wheel forces (4, 3) N at world points (4, 3) m for this step."""
        c, car, frame = self.cid, self.car, pb.WORLD_FRAME
        for f, p in zip(force_w.tolist(), points_w.tolist(), strict=True):
            if f[0] or f[1] or f[2]:
                pb.applyExternalForce(car, -1, f, p, frame, physicsClientId=c)

    def apply_wrench(self, wrench_w: np.ndarray, com_w: tuple) -> None:
        """A force and a torque about the CoM, ``wrench_w`` (6,) = (N, N m) in w, for this
        step (all forces of a step summed: two calls instead of one per force);
        ``com_w`` the CoM position (3,) m."""
        f0, f1, f2, t0, t1, t2 = wrench_w.tolist()
        c, car, frame = self.cid, self.car, pb.WORLD_FRAME
        pb.applyExternalForce(car, -1, (f0, f1, f2), com_w, frame, physicsClientId=c)
        pb.applyExternalTorque(car, -1, (t0, t1, t2), frame, physicsClientId=c)

    def apply_chassis_force(self, force_w: np.ndarray, com_w: tuple | None = None) -> None:
        """A force (3,) N at the CoM for this step (crosswind gust, drag); ``com_w`` the
        CoM position if the caller has it (saves a state read)."""
        if com_w is None:
            com_w, _ = pb.getBasePositionAndOrientation(self.car, physicsClientId=self.cid)
        pb.applyExternalForce(
            self.car, -1, force_w.tolist(), com_w, pb.WORLD_FRAME, physicsClientId=self.cid
        )

    def step(self) -> None:
        """Advance one physics step."""
        pb.stepSimulation(physicsClientId=self.cid)
        self.t += self.dt

    def reset_pose(self, p_m_w: np.ndarray, C_m_w: np.ndarray) -> None:
        """Put the car at rest with its m origin at p_m_w (3,) and attitude C_m_w."""
        pb.resetBasePositionAndOrientation(
            self.car,
            com_from_m_origin(p_m_w, C_m_w, self.com_m).tolist(),
            quat_xyzw_from_C(C_m_w),
            physicsClientId=self.cid,
        )
        pb.resetBaseVelocity(self.car, [0, 0, 0], [0, 0, 0], physicsClientId=self.cid)

    def close(self) -> None:
        if self.cid is not None and pb.isConnected(self.cid):
            pb.disconnect(self.cid)
        self.cid = None
