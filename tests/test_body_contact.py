"""The body's compliant contact with the ground (vehiclesim.physics.body_contact)."""

from __future__ import annotations

import numpy as np
import pytest

from vehiclesim.physics import body_contact as bc
from vehiclesim.physics.simulation import PhysicsSim
from vehiclesim.scenario import Scenario, parse_scenario

G = 9.80665
UP = np.array([0.0, 0.0, 1.0])


def _wrench(
    points: np.ndarray, velocities: np.ndarray, ground: np.ndarray, normals: np.ndarray
) -> tuple[np.ndarray, int]:
    wrench = np.full(6, np.nan)
    n = bc.contact_wrench(points, velocities, ground, normals, np.zeros(3), wrench)
    return wrench, n


def _flat(points: np.ndarray, depth: float) -> tuple[np.ndarray, np.ndarray]:
    """The ground under each point, ``depth`` above it, on level ground."""
    ground = points + depth * UP
    return ground, np.tile(UP, (len(points), 1))


def test_points_are_the_box_corners_and_bottom_edge_midpoints() -> None:
    centre, half = np.array([0.0, 1.35, 0.555]), np.array([0.9, 2.25, 0.585])
    pts = bc.box_points_m(centre, half)
    assert pts.shape == (12, 3)
    assert np.allclose(np.abs(pts[:8] - centre), half)
    assert len({tuple(p) for p in pts[:8]}) == 8
    # the four edge midpoints lie on the bottom face, on its edges
    assert np.allclose(pts[8:, 2], centre[2] - half[2])
    off = np.abs(pts[8:, :2] - centre[:2]) / half[:2]
    assert np.allclose(np.sort(off, axis=1), [[0.0, 1.0]] * 4)


def test_a_resting_floor_pushes_up_by_the_spring_with_no_torque() -> None:
    pts = bc.box_points_m(np.zeros(3), np.array([0.9, 2.25, 0.5]))[[0, 1, 2, 3, 8, 9, 10, 11]]
    ground, normals = _flat(pts, 0.01)
    wrench, n = _wrench(pts, np.zeros_like(pts), ground, normals)
    assert n == 8
    np.testing.assert_allclose(wrench[:3], [0, 0, 8 * bc.POINT_STIFFNESS_N_PER_M * 0.01])
    np.testing.assert_allclose(wrench[3:], 0.0, atol=1e-9)


def test_points_above_the_ground_or_leaving_it_fast_do_not_pull() -> None:
    pts = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    ground, normals = _flat(pts, -0.02)  # ground 2 cm below both points
    wrench, n = _wrench(pts, np.zeros_like(pts), ground, normals)
    assert n == 0 and not wrench.any()
    ground, normals = _flat(pts, 0.01)
    leaving = np.tile([0.0, 0.0, 1.0], (2, 1))  # c v_n = 10 kN > k d = 2 kN
    wrench, n = _wrench(pts, leaving, ground, normals)
    assert n == 2 and not wrench.any()  # touching, but no pull


def test_sliding_friction_opposes_the_slide_at_most_mu_times_the_load() -> None:
    pts = np.array([[0.0, 3.0, 0.0]])  # a bumper corner 3 m ahead of the CoM
    ground, normals = _flat(pts, 0.02)
    v = np.array([[0.0, 15.0, 0.0]])
    wrench, _ = _wrench(pts, v, ground, normals)
    push = bc.POINT_STIFFNESS_N_PER_M * 0.02
    assert wrench[2] == pytest.approx(push)
    assert wrench[1] < 0.0 and abs(wrench[1]) <= bc.SLIDING_FRICTION * push
    assert abs(wrench[1]) == pytest.approx(bc.SLIDING_FRICTION * push, rel=1e-4)
    assert wrench[0] == 0.0
    # the load at the front pitches the nose up (+x torque in a right-forward-up frame)
    assert wrench[3] > 0.0


def _kicker(seed: int) -> Scenario:
    """Trajectory 3's kicker (0.3 m x 8 m at 15 m/s) on the real car on a class B road."""
    return parse_scenario(
        {
            "name": "kicker",
            "duration_s": 24.5,
            "seed": seed,
            "route": {"segments": [{"length_m": 1000.0}]},
            "speed_profile": [{"t_s": 0.0, "speed_mps": 0.0}, {"t_s": 10.0, "speed_mps": 15.0}],
            "terrain": {
                "roughness_rms_m": 0.0,
                "road_class": "B",
                "bumps": [{"s_m": 255.0 + 3.0 * seed, "height_m": 0.3, "length_m": 8.0}],
            },
            "vehicle": {"unsprung_mass_kg": 40.0, "throttle_rate_per_s": 5.0},
            "chassis_control": {"abs": True, "traction_control": "system"},
            "powertrain": {"enabled": True},
        }
    )


@pytest.mark.slow
def test_a_nose_down_landing_scrapes_the_bumper_instead_of_stopping_the_car() -> None:
    """With PyBullet's rigid box on the ground tile this landing (10 deg nose down) gave a
    4 g forward spike on this seed and stopped the car from 14.6 m/s on the next (200 g);
    the compliant body slides over the road for a few steps and the car drives on."""
    sc = _kicker(2)
    sim = PhysicsSim(sc)
    try:
        st = sim.settle()
        t, v = [], []
        for _ in range(round(sc.duration_s * sc.physics.rate_hz)):
            st = sim.step()
            t.append(st.t)
            v.append(st.v_w.copy())
        touched = sim.body_contact.steps_in_contact
    finally:
        sim.close()
    t, v = np.array(t), np.array(v)
    after = t > 21.0
    speed = np.hypot(v[:, 0], v[:, 1])
    # horizontal acceleration over 5 ms (the IMU's 200 Hz interval)
    k = round(0.005 * sc.physics.rate_hz)
    accel = (speed[k:] - speed[:-k]) / (t[k:] - t[:-k])
    assert touched > 0, "the landing should bring the bumper onto the road"
    assert accel[after[k:]].min() > -2.0 * G
    assert speed[after].min() > 13.5
    assert speed[-1] > 14.0


def test_compiled_cast_and_general_cast_give_the_same_wrench() -> None:
    """The body lowered 2 cm into the road: the compiled step (the fast ray cast) and the
    general path (Terrain.ray_cast, used off the road among hills) push alike."""
    from vehiclesim.scenario import load_scenario

    sim = PhysicsSim(load_scenario("smoke"))
    try:
        st = sim.settle()
        body = sim.body_contact
        pts = st.p_w + body.points_m @ st.C_m_w.T
        _, _, ground, _, _ = sim.terrain.ray_cast(
            pts + [0, 0, 1.0], np.tile([0.0, 0.0, -1.0], (12, 1)), 3.0
        )
        p_low = st.p_w - [0.0, 0.0, (pts[:, 2] - ground[:, 2]).min() + 0.02]
        v = np.array([0.3, 2.0, -0.1])
        omega = np.array([0.01, -0.02, 0.05])
        com = p_low + st.C_m_w @ sim.world.com_m
        body.steps_since_cast = bc.RECAST_STEPS
        fast = body.wrench(p_low, v, st.C_m_w, omega, com)
        n_fast = body.contacts
        n_general = body._general_cast(com)
        general = body._wrench.copy()
    finally:
        sim.close()
    assert fast is not None and n_fast == n_general >= 1
    np.testing.assert_allclose(fast, general, rtol=1e-6, atol=1e-6 * np.abs(fast).max())
    assert fast[2] > 0.0  # it pushes up
