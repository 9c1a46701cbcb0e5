"""The physics loop with real PyBullet: settling, holding on a slope, driving straight."""

import math

import numpy as np
import pytest

from vehiclesim.physics.simulation import PhysicsSim, component_rngs
from vehiclesim.physics.vehicle import Commands, VehicleParams, static_ride_height
from vehiclesim.scenario import parse_scenario


def _scenario(**terrain) -> object:
    return parse_scenario(
        {
            "name": "test",
            "duration_s": 20.0,
            "route": {"segments": [{"length_m": 2000.0}]},
            "speed_profile": [{"t_s": 0.0, "speed_mps": 0.0}],
            "terrain": {"roughness_rms_m": 0.0, **terrain},
        }
    )


class ConstantDriver:
    """Open-loop commands: isolates the physics from the driver's feedback."""

    def __init__(self, cmd: Commands):
        self.cmd = cmd

    def reset(self) -> None:
        pass

    def commands(self, t, chassis) -> Commands:
        return self.cmd

    def chassis_force_w(self, t, chassis) -> np.ndarray:
        return np.zeros(3)


def _euler_pitch_roll(C_m_w: np.ndarray) -> tuple[float, float]:
    # C = Rz Rx(pitch) Ry(roll): forward axis y_m has z component sin(pitch).
    return math.asin(C_m_w[2, 1]), math.atan2(-C_m_w[2, 0], C_m_w[2, 2])


def test_settles_at_the_static_ride_height_on_flat_ground():
    sim = PhysicsSim(_scenario(), seed=1, driver=ConstantDriver(Commands(brake=1.0)))
    st = sim.settle()
    assert st.t == 0.0
    # Spring free lengths are set from the static loads, so the car sits at ride height;
    # 2 mm covers the settling transient's remainder after 2 s (damped suspension).
    assert st.p_w[2] == pytest.approx(static_ride_height(sim.params), abs=2e-3)
    pitch, roll = _euler_pitch_roll(st.C_m_w)
    assert abs(pitch) < math.radians(0.05) and abs(roll) < math.radians(0.05)
    assert np.linalg.norm(st.v_w) < 1e-3  # m/s: at rest
    assert st.wheels.in_contact.all()
    total = float(st.wheels.load.sum())
    assert total == pytest.approx(sim.params.mass * sim.world.g, rel=0.01)
    sim.close()


def test_holds_on_a_five_percent_slope_with_brakes():
    sim = PhysicsSim(
        _scenario(grades=[{"s_start_m": 0.0, "s_end_m": 500.0, "grade_percent": 10.0}]),
        seed=1,
        driver=ConstantDriver(Commands(brake=1.0)),
    )
    st = sim.settle()
    hp = st.p_w[:2] + st.C_m_w[:2, 1] * 1.35
    slope = float(np.linalg.norm(sim.terrain.gradient(hp[None])[0]))
    assert slope >= 0.05  # the car stands on at least 5 % (grade ramp at the start)
    p0 = st.p_w.copy()
    for _ in range(int(3.0 / sim.dt)):
        st = sim.step()
    assert np.linalg.norm(st.p_w - p0) < 5e-3  # m over 3 s: held, no creep
    assert np.linalg.norm(st.v_w) < 1e-3
    sim.close()


def test_drives_straight_at_constant_throttle():
    sim = PhysicsSim(_scenario(), seed=1, driver=ConstantDriver(Commands(brake=1.0)))
    sim.settle()
    sim.driver.cmd = Commands(throttle=0.3)
    for _ in range(int(8.0 / sim.dt)):
        st = sim.step()
    speed = float(np.linalg.norm(st.v_w))
    assert speed > 8.0  # it accelerates (0.3 of 1200 N m per rear wheel)
    # A symmetric car on a flat road goes straight: no lateral drift, no yaw.
    s, lat = sim.route.project(st.p_w[:2])
    assert abs(lat) < 0.05 and s > 30.0
    yaw = math.atan2(-st.C_m_w[0, 1], st.C_m_w[1, 1])
    assert abs(yaw - sim.route.yaw(0.0)) < math.radians(0.1)
    assert np.all(st.wheels.slip_ratio[2:] > 0.0)  # driven wheels slip a little forward
    sim.close()


def test_component_seeds_are_independent_and_reproducible():
    a, b = component_rngs(5), component_rngs(5)
    assert a["terrain"].random() == b["terrain"].random()
    assert component_rngs(5)["terrain"].random() != component_rngs(6)["terrain"].random()
    assert VehicleParams().mass > 0


def test_state_is_the_m_origin_and_consistent_with_its_own_motion():
    """v_w and omega_wm_m are those of the m origin: finite differences of p_w and C_m_w
    over one step reproduce them (PyBullet's semi-implicit Euler: x_k+1 = x_k + v_k+1 dt)."""
    from align.rotations import rotvec_from_rotation_matrix

    sim = PhysicsSim(
        _scenario(roughness_rms_m=0.01), seed=2, driver=ConstantDriver(Commands(brake=1.0))
    )
    sim.settle()
    sim.driver.cmd = Commands(throttle=0.4, steer=0.08)
    for _ in range(int(3.0 / sim.dt)):
        prev = sim.step()
    worst_v = worst_w = 0.0
    for _ in range(200):
        st = sim.step()
        v_fd = (st.p_w - prev.p_w) / sim.dt
        w_fd = rotvec_from_rotation_matrix(st.C_m_w @ prev.C_m_w.T) / sim.dt  # world frame
        worst_v = max(worst_v, float(np.max(np.abs(v_fd - st.v_w))))
        worst_w = max(worst_w, float(np.max(np.abs(st.C_m_w.T @ w_fd - st.omega_wm_m))))
        prev = st
    assert np.linalg.norm(st.omega_wm_m) > 0.05  # it is turning (rad/s)
    # The loop's plain-float state read agrees with World.chassis_state (numpy path).
    ref = sim.world.chassis_state(st.wheels)
    for name in ("p_w", "v_w", "C_m_w", "omega_wm_m"):
        np.testing.assert_allclose(getattr(st, name), getattr(ref, name), atol=1e-12)
    # The CoM offset r (1.2 m) turns within a step: error ~ |omega|^2 |r| dt = 1e-4 m/s.
    assert worst_v < 2e-4
    assert worst_w < 1e-9  # rad/s: PyBullet's rotation update is exact up to rounding
    sim.close()


@pytest.mark.slow
def test_compiled_step_matches_the_numpy_path():
    """The per-step kernel (hinted ray casts, wheel model, drag, one wrench) against the
    numpy composition of the same models: the general ray cast without hints (numpy
    surface, bulk projection), wheel_forces, resistance_force_w, per-force torques."""
    from vehiclesim.physics.vehicle import Contact, ray_length, resistance_force_w, wheel_forces
    from vehiclesim.scenario import Bump, FrictionPatch

    sc = _scenario(
        roughness_rms_m=0.01,
        cross_slope_percent=2.0,
        bumps=[Bump(s_m=12.0, height_m=0.05, length_m=3.0)],
        patches=[
            FrictionPatch(
                s_start_m=5.0, s_end_m=30.0, mu=0.3, lateral_min_m=-0.5, lateral_max_m=3.0
            )
        ],
    )
    sim = PhysicsSim(sc, seed=3, driver=ConstantDriver(Commands(brake=1.0)))
    sim.settle()
    sim.driver.cmd = cmd = Commands(throttle=0.5, steer=0.05)
    p = sim.params
    hp_m, com_m = sim.world.hardpoints_m, sim.world.com_m
    checked = 0
    for k in range(int(4.0 / sim.dt)):
        st, wheels = sim.state, sim.wheels
        if k % 40 == 0:
            C = st.C_m_w
            omega_w = C @ st.omega_wm_m
            hp_w = st.p_w + hp_m @ C.T
            v_hp = st.v_w + np.cross(omega_w, hp_w - st.p_w)
            ref = sim.terrain.ray_cast(hp_w, np.tile(-C[:, 2], (4, 1)), ray_length(p))
            contact = Contact(*ref)
            force_w, dyn, _ = wheel_forces(p, C, v_hp, contact, wheels, cmd, sim.dt, omega_w)
            com_w = st.p_w + C @ com_m
            f_ref = force_w.sum(axis=0) + resistance_force_w(
                p, st.v_w + np.cross(omega_w, com_w - st.p_w)
            )
            t_ref = np.cross(contact.point_w - com_w, force_w).sum(axis=0)
        sim.step()
        if k % 40 == 0:
            got = sim.last_contact
            assert np.array_equal(got.hit, contact.hit)
            # Hinted (2 Newton steps from the roughness-free hit, quadratic wave model
            # exact to ~1e-9 m) vs general (3 Newton steps from the origin) ray cast.
            np.testing.assert_allclose(got.distance, contact.distance, atol=1e-9)
            # The general path's normal is taken at its second estimate: 1e-9 m x the
            # roughness curvature (< 1 /m), plus rounding.
            np.testing.assert_allclose(got.normal_w, contact.normal_w, atol=1e-8)
            np.testing.assert_allclose(got.mu, contact.mu, atol=1e-9)  # ramp 2 /m x 1e-9 m
            # 1e-9 m x 36 kN/m springs + 1e-8 x 5 kN loads per wheel, four wheels: 1e-4 N;
            # torques: that at ~2 m levers.
            np.testing.assert_allclose(sim.last_wrench_w[:3], f_ref, atol=1e-4)
            np.testing.assert_allclose(sim.last_wrench_w[3:], t_ref, atol=2e-4)
            # 1e-4 N x r 0.31 m x dt / I_w 1 kg m^2, with margin: 1e-6 rad/s.
            np.testing.assert_allclose(sim.wheels.omega, dyn.omega, atol=1e-6)
            checked += 1
    assert checked == 40
    assert float(np.linalg.norm(sim.state.v_w)) > 3.0  # it drove (m/s)
    assert sim.terrain.ray_fallbacks == 0  # every step took the compiled path
    sim.close()
