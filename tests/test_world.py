"""The PyBullet world: the car URDF, frame conversions, the streamed ground tile."""

import math

import numpy as np
import pybullet as pb
import pytest

from align.rotations import C_b_n_from_euler, quat_from_rotation_matrix
from vehiclesim.route import RoutePath
from vehiclesim.scenario import load_scenario, with_overrides
from vehiclesim.terrain import Terrain
from vehiclesim.truth_types import WHEEL_NAMES
from vehiclesim.vehicle import VehicleParams
from vehiclesim.world import (
    CAR_URDF,
    C_from_quat_xyzw,
    World,
    m_origin_from_com,
    quat_wxyz_from_xyzw,
    quat_xyzw_from_wxyz,
)


@pytest.fixture(scope="module")
def world():
    sc = with_overrides(load_scenario("smoke"), **{"terrain.hills_amplitude_m": 2.0})
    path = RoutePath.from_scenario(sc.route, sc.origin.heading_deg)
    w = World(sc, Terrain.from_scenario(sc.terrain, path, np.random.default_rng(0)),
              VehicleParams())
    yield w
    w.close()


def test_urdf_named_links_masses_and_inertia(world):
    c, car = world.cid, world.car
    names = {pb.getJointInfo(car, j, physicsClientId=c)[1].decode()
             for j in range(pb.getNumJoints(car, physicsClientId=c))}
    for w in WHEEL_NAMES:
        assert {f"suspension_{w}", f"steer_{w}", f"spin_{w}"} <= names
    steer_fl = pb.getJointInfo(car, world.joint_index["steer_fl"], physicsClientId=c)
    assert steer_fl[8] == pytest.approx(-math.radians(35.0)) and steer_fl[9] == pytest.approx(
        math.radians(35.0))
    p = VehicleParams()
    mass, _, inertia = pb.getDynamicsInfo(car, -1, physicsClientId=c)[:3]
    assert mass == pytest.approx(p.mass)
    np.testing.assert_allclose(inertia, p.inertia_m)
    links = sum(pb.getDynamicsInfo(car, j, physicsClientId=c)[0]
                for j in range(pb.getNumJoints(car, physicsClientId=c)))
    assert links < 1e-3 * mass  # wheel links are drawing only
    np.testing.assert_allclose(world.hardpoints_m, p.hardpoints_m, atol=1e-9)
    assert world.wheel_radius == pytest.approx(p.wheel_radius)
    dyn = pb.getDynamicsInfo(car, -1, physicsClientId=c)
    assert dyn[1] == pytest.approx(0.6)  # chassis lateral friction set
    assert CAR_URDF.exists()


def test_quaternion_and_com_conversions():
    C = C_b_n_from_euler(0.1, -0.2, 2.5)
    q_wxyz = quat_from_rotation_matrix(C)
    q_xyzw = quat_xyzw_from_wxyz(q_wxyz)
    np.testing.assert_allclose(quat_wxyz_from_xyzw(q_xyzw), q_wxyz)
    np.testing.assert_allclose(C_from_quat_xyzw(q_xyzw), C, atol=1e-12)
    np.testing.assert_allclose(
        np.array(pb.getMatrixFromQuaternion(q_xyzw)).reshape(3, 3), C, atol=1e-7)
    com_m = np.array([0.0, 1.2, 0.24])
    omega = np.array([0.1, -0.3, 0.5])
    p, v = m_origin_from_com(np.array([1.0, 2.0, 3.0]), np.array([4.0, 0.0, 0.0]), omega, C,
                             com_m)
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


def test_ground_tile_follows_the_terrain_and_streams(world):
    ter = world.terrain
    # Tile grid points (2 m) match the analytic terrain; between them: linear facets.
    xy = world.tile_center + np.array([[10.0, 20.0], [-30.0, 14.0], [40.0, -40.0]])
    h_tile = np.array([world.ground_ray_height(p) for p in xy])
    np.testing.assert_allclose(h_tile, ter.height(xy), atol=2e-3)  # float32 tile data
    built = world.tiles_built
    world._update_tile(world.tile_center + np.array([50.0, 0.0]))
    assert world.tiles_built == built + 1
    p = world.tile_center + np.array([-20.0, 32.0])
    assert world.ground_ray_height(p) == pytest.approx(float(ter.height(p[None])[0]), abs=2e-3)
