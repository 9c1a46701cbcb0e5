"""Moving-base fine alignment of a SINS aided by Doppler radar (numpy only).

This package never imports pybullet or ``vehiclesim``: it runs on recorded sensor logs
exactly as it runs live. Everything below holds in every module of the project.

Frames
------
n  local-level East-North-Up (ENU) at the current position.
b  IMU body frame, Right-Front-Up (x right, y forward, z up).
m  vehicle (radar) frame, Right-Front-Up; the non-holonomic constraint holds in m.
   The IMU is mounted with small installation angles alpha between b and m:
   ``C_b_m = I + [alpha x]`` to first order (``C_b_m = rotation_matrix_from_rotvec(alpha)``).
e  Earth-centred Earth-fixed (WGS-84).
w  PyBullet world: x East, y North, z Up, flat, taken as the ENU frame at the origin.

Naming
------
``v_n``           a vector (here velocity) resolved in frame n.
``omega_ib_b``    angular rate of b relative to i, resolved in b.
``C_b_n``         direction cosine matrix projecting b into n: ``v_n = C_b_n @ v_b``.
``q_b_n``         the same rotation as a unit quaternion, scalar first ``[w, x, y, z]``,
                  Hamilton product, ``q_a_c = q_b_c * q_a_b``.
Euler angles      pitch theta about x, roll gamma about y, yaw psi about z:
                  ``C_b_n = Rz(psi) @ Rx(theta) @ Ry(gamma)``. psi is counter-clockwise
                  from north (positive towards west); ``heading = -psi`` is clockwise from
                  north, and is what users are shown (degrees, 0..360).
Misalignment      phi of the computed frame n' against the true n:
                  ``C_b_n' = (I - [phi x]) C_b_n``; so the correction is
                  ``C_b_n = rotation_matrix_from_rotvec(phi) @ C_b_n'``.
Position          geodetic latitude ``lat``, longitude ``lon`` (rad), height ``h`` (m).

Units and signs
---------------
SI and radians inside; arcminutes, degrees and deg/h only at the edges (summaries,
plots, scenario files say which). Gravity ``g_n = [0, 0, -g]``: an accelerometer at rest
reads specific force ``f_b`` with +g along up. Continuous white noise is given as its
root power spectral density (e.g. rad/s/sqrt(Hz)); the discrete sigma over an interval
dt is ``sqrt_psd / sqrt(dt)`` for a rate and ``sqrt_psd * sqrt(dt)`` for an increment.
"""

__version__ = "0.1.0"
