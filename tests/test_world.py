"""The PyBullet world: the car URDF, frame conversions, the streamed ground tile."""

import math

import numpy as np
import pybullet as pb
import pytest

from align.rotations import C_b_n_from_euler, quat_from_rotation_matrix
from vehiclesim.physics.route import RoutePath
from vehiclesim.physics.terrain import Terrain
from vehiclesim.physics.vehicle import VehicleParams
from vehiclesim.physics.world import (
    CAR_URDF,
    C_from_quat_xyzw,
    World,
    m_origin_from_com,
    quat_wxyz_from_xyzw,
    quat_xyzw_from_wxyz,
)
from vehiclesim.scenario import load_scenario, with_overrides
from vehiclesim.truth.types import WHEEL_NAMES


@pytest.fixture(scope="module")
def world():
    sc = with_overrides(load_scenario("smoke"), **{"terrain.hills_amplitude_m": 2.0})
    path = RoutePath.from_scenario(sc.route, sc.origin.heading_deg)
    w = World(
        sc, Terrain.from_scenario(sc.terrain, path, np.random.default_rng(0)), VehicleParams()
    )
    yield w
    w.close()


def test_urdf_named_links_masses_and_inertia(world):
    c = pb.connect(pb.DIRECT)
    try:
        car = pb.loadURDF(str(CAR_URDF), flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=c)
        joints = {}
        for j in range(pb.getNumJoints(car, physicsClientId=c)):
            ji = pb.getJointInfo(car, j, physicsClientId=c)
            joints[ji[1].decode()] = ji
        p = VehicleParams()
        for w in WHEEL_NAMES:
            assert joints[f"suspension_{w}"][2] == pb.JOINT_PRISMATIC
            assert joints[f"steer_{w}"][2] == pb.JOINT_REVOLUTE
            assert joints[f"spin_{w}"][2] == pb.JOINT_REVOLUTE  # continuous: no limits
            assert joints[f"spin_{w}"][12].decode() == f"wheel_{w}"
            assert joints[f"suspension_{w}"][8] == pytest.approx(-p.droop_travel)
            assert joints[f"suspension_{w}"][9] == pytest.approx(p.bump_travel)
        assert joints["steer_fl"][8] == pytest.approx(-math.radians(35.0))
        assert joints["steer_fr"][9] == pytest.approx(math.radians(35.0))
        mass, _, inertia, com = pb.getDynamicsInfo(car, -1, physicsClientId=c)[:4]
        assert mass == pytest.approx(p.mass)
        np.testing.assert_allclose(inertia, p.inertia_m)
        np.testing.assert_allclose(com, p.com_m, atol=1e-9)
        # Wheel links: no collision shape, negligible mass.
        for w in WHEEL_NAMES:
            link = joints[f"spin_{w}"][0]
            assert pb.getCollisionShapeData(car, link, physicsClientId=c) == ()
            assert pb.getDynamicsInfo(car, link, physicsClientId=c)[0] < 0.1
    finally:
        pb.disconnect(c)
    # The simulated chassis: one rigid body with the URDF's mass and inertia, no damping.
    mass, _, inertia, com = pb.getDynamicsInfo(world.car, -1, physicsClientId=world.cid)[:4]
    assert mass == pytest.approx(p.mass)
    np.testing.assert_allclose(inertia, p.inertia_m)
    np.testing.assert_allclose(com, p.com_m, atol=1e-9)
    assert pb.getNumJoints(world.car, physicsClientId=world.cid) == 0
    np.testing.assert_allclose(world.hardpoints_m, p.hardpoints_m, atol=1e-9)
    assert world.wheel_radius == pytest.approx(p.wheel_radius)
    # Body bottom above the ground at rest: collides only when the suspension bottoms out.
    (frame, half) = world.collision_box_m
    assert frame[2] - half[2] > -p.wheel_radius + p.bump_travel


def test_world_rejects_a_car_that_disagrees_with_the_params():
    sc = load_scenario("smoke")
    path = RoutePath.from_scenario(sc.route, 0.0)
    ter = Terrain.from_scenario(sc.terrain, path, np.random.default_rng(0))
    from dataclasses import replace

    with pytest.raises(ValueError, match="differ"):
        World(sc, ter, replace(VehicleParams(), wheel_radius=0.33))


def test_quaternion_and_com_conversions():
    C = C_b_n_from_euler(0.1, -0.2, 2.5)
    q_wxyz = quat_from_rotation_matrix(C)
    q_xyzw = quat_xyzw_from_wxyz(q_wxyz)
    np.testing.assert_allclose(quat_wxyz_from_xyzw(q_xyzw), q_wxyz)
    np.testing.assert_allclose(C_from_quat_xyzw(q_xyzw), C, atol=1e-12)
    np.testing.assert_allclose(
        np.array(pb.getMatrixFromQuaternion(q_xyzw)).reshape(3, 3), C, atol=1e-7
    )
    com_m = np.array([0.0, 1.2, 0.24])
    omega = np.array([0.1, -0.3, 0.5])
    p, v = m_origin_from_com(np.array([1.0, 2.0, 3.0]), np.array([4.0, 0.0, 0.0]), omega, C, com_m)
    np.testing.assert_allclose(p + C @ com_m, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(v, [4.0, 0.0, 0.0] + np.cross(omega, p - [1.0, 2.0, 3.0]))


def test_car_placed_at_route_start_at_ride_height(world):
    state = world.chassis_state(None)
    ter = world.terrain
    # The rear axle centre is one wheel radius along the surface normal above the
    # route start: loadURDF placed the link frame (the m origin), not the CoM.
    n = ter.normal(np.zeros((1, 2)))[0]
    np.testing.assert_allclose(state.C_m_w[:, 2], n, atol=1e-6)
    ground = np.array([0.0, 0.0, float(ter.height(np.zeros((1, 2)))[0])])
    np.testing.assert_allclose(state.p_w - 0.31 * n, ground, atol=1e-6)
    yaw = math.atan2(-state.C_m_w[0, 1], state.C_m_w[1, 1])
    assert yaw == pytest.approx(ter.route.yaw(0.0), abs=1e-6)


def test_the_world_is_the_car_alone(world):
    """No PyBullet ground: the body meets the road through body_contact, so PyBullet
    has the car's one body and nothing to collide it with."""
    import pybullet as pb

    assert pb.getNumBodies(physicsClientId=world.cid) == 1
    assert pb.getBodyUniqueId(0, physicsClientId=world.cid) == world.car


def test_wrench_equals_the_forces_it_sums(world):
    """One force + one torque about the CoM (apply_wrench, as the physics loop applies
    its forces) moves the car exactly like the forces applied one by one."""
    from vehiclesim.physics.simulation import wrench_about_com

    rng = np.random.default_rng(2)
    p0 = np.array((0.0, 0.0, 5.0))  # in the air: no ground contact to differ
    C0 = np.eye(3)
    forces = rng.normal(0.0, 3000.0, (5, 3))
    offsets = rng.normal(0.0, 1.5, (5, 3))  # application points about the CoM, m
    rates = []
    for use_wrench in (False, True):
        world.reset_pose(p0, C0)
        pos, _, _, _ = world.read_com()
        points = np.asarray(pos) + offsets
        if use_wrench:
            out = np.empty(6)
            wrench_about_com(np.hstack((forces, points)), np.asarray(pos), out)
            world.apply_wrench(out, pos)
        else:
            world.apply_forces(forces, points)
        world.step()
        _, _, v, w = world.read_com()
        rates.append(np.array(v + w))
    # The same sums in the same order as PyBullet's: equal to rounding (m/s, rad/s).
    np.testing.assert_allclose(rates[0], rates[1], rtol=0, atol=1e-12)
    assert np.linalg.norm(rates[0][3:]) > 1e-3  # the torques did turn it
