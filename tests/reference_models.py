"""Independent reference formulation of a ball-balancing robot (ballbot).

The dynamics are written as a Newton-Euler balance of the ball and the body
with the floor contact force and the spherical-joint force kept as explicit
unknowns; everything is solved as one 18x18 linear system.  All vectors are
in the inertial frame (z up, gravity ``-g e3``) unless stated otherwise.
"""

import numpy as np

E3 = np.array([0.0, 0.0, 1.0])


def skew(v):
    """Return the cross-product matrix ``[v]x`` such that ``skew(v) @ w = v x w``.

    Parameters
    ----------
    v : array_like, shape (3,)

    Returns
    -------
    numpy.ndarray, shape (3, 3)
    """
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def wheel_geometry(alpha):
    """Body-frame wheel contact directions and force directions.

    Parameters
    ----------
    alpha : float
        Wheel zenith angle (rad).

    Returns
    -------
    rhat : numpy.ndarray, shape (3, 3)
        Row j is the unit vector from ball centre to wheel j contact (body frame).
    uhat : numpy.ndarray, shape (3, 3)
        Row j is the unit direction of the force wheel j exerts on the ball.
    """
    s, c, r3 = np.sin(alpha), np.cos(alpha), np.sqrt(3.0)
    rhat = np.array([[s, 0.0, c], [-s / 2, r3 * s / 2, c], [-s / 2, -r3 * s / 2, c]])
    uhat = np.array([[0.0, 1.0, 0.0], [-r3 / 2, -0.5, 0.0], [r3 / 2, -0.5, 0.0]])
    return rhat, uhat


def wheel_forces(R_b, tau, prm):
    """Wheel forces on the ball and their lever arms from the ball centre.

    Parameters
    ----------
    R_b : numpy.ndarray, shape (3, 3)
        Body-to-inertial rotation.
    tau : array_like, shape (3,)
        Wheel torques (N m).
    prm : dict
        Parameter dictionary (uses ``r_s``, ``r_w``, ``alpha``).

    Returns
    -------
    F : numpy.ndarray, shape (3, 3)
        Row j: force of wheel j on the ball (inertial frame).
    rho : numpy.ndarray, shape (3, 3)
        Row j: vector from ball centre to wheel j contact point (inertial frame).
    """
    rhat, uhat = wheel_geometry(prm["alpha"])
    F = (np.asarray(tau, float) / prm["r_w"])[:, None] * (uhat @ R_b.T)
    rho = prm["r_s"] * (rhat @ R_b.T)
    return F, rho


def newton_euler_accelerations(R_s, R_b, omega_s, omega_b, tau, tau_dist, prm):
    """Angular accelerations of ball and body from a Newton-Euler balance.

    Unknowns ``x = [a_k, a_b, ws_dot, wb_dot, F_c, F_j]`` (18): ball-centre and
    body-CoM accelerations, angular accelerations, floor contact force on the
    ball and joint force exerted by the body on the ball (at the ball centre).
    Equations: Newton/Euler for ball, Newton/Euler (about CoM) for body,
    rolling constraint ``a_k = r x ws_dot`` (``r = [0, 0, -r_s]``) and joint
    kinematics ``a_b = a_k + wb_dot x d + wb x (wb x d)``, ``d = R_b [0,0,l]``.

    Parameters
    ----------
    R_s : numpy.ndarray, shape (3, 3)
        Sphere-to-inertial rotation (does not enter: homogeneous sphere).
    R_b : numpy.ndarray, shape (3, 3)
        Body-to-inertial rotation.
    omega_s, omega_b : array_like, shape (3,)
        Inertial angular velocities of ball and body (inertial frame).
    tau : array_like, shape (3,)
        Wheel torques (N m).
    tau_dist : array_like, shape (3,)
        Pure disturbance torque on the body (inertial frame, N m).
    prm : dict
        Keys ``m_s, m_b, j_s, j_b, l, r_s, r_w, g, alpha``.

    Returns
    -------
    omega_s_dot, omega_b_dot : numpy.ndarray, shape (3,)
    """
    ms, mb, js, g = prm["m_s"], prm["m_b"], prm["j_s"], prm["g"]
    wb = np.asarray(omega_b, float)
    Jin = R_b @ np.diag(prm["j_b"]) @ R_b.T
    d = R_b @ np.array([0.0, 0.0, prm["l"]])
    r = np.array([0.0, 0.0, -prm["r_s"]])
    Fw, rho = wheel_forces(R_b, tau, prm)
    Fsum = Fw.sum(axis=0)
    Mball = sum(np.cross(rho[j], Fw[j]) for j in range(3))
    # Moment of the wheel reactions on the body about its CoM (arm rho_j - d).
    Mbody = sum(np.cross(rho[j] - d, -Fw[j]) for j in range(3))
    I3 = np.eye(3)
    ak, ab, ws, wbd, Fc, Fj = (slice(3 * i, 3 * i + 3) for i in range(6))
    A = np.zeros((18, 18))
    b = np.zeros(18)
    # 1) ball Newton: ms a_k - F_c - F_j = -ms g e3 + sum F_w
    A[0:3, ak] = ms * I3
    A[0:3, Fc] = -I3
    A[0:3, Fj] = -I3
    b[0:3] = -ms * g * E3 + Fsum
    # 2) ball Euler about centre: js ws_dot - r x F_c = sum rho_j x F_w,j
    A[3:6, ws] = js * I3
    A[3:6, Fc] = -skew(r)
    b[3:6] = Mball
    # 3) body Newton: mb a_b + F_j = -mb g e3 - sum F_w
    A[6:9, ab] = mb * I3
    A[6:9, Fj] = I3
    b[6:9] = -mb * g * E3 - Fsum
    # 4) body Euler about CoM: Jin wb_dot - (-d) x (-F_j) = -wb x Jin wb + M + tau_dist
    A[9:12, wbd] = Jin
    A[9:12, Fj] = -skew(d)  # (-d) x (-F_j) = d x F_j
    b[9:12] = -np.cross(wb, Jin @ wb) + Mbody + np.asarray(tau_dist, float)
    # 5) rolling: a_k - r x ws_dot = 0
    A[12:15, ak] = I3
    A[12:15, ws] = -skew(r)
    # 6) joint kinematics: a_b - a_k + d x wb_dot = wb x (wb x d)
    A[15:18, ab] = I3
    A[15:18, ak] = -I3
    A[15:18, wbd] = skew(d)
    b[15:18] = np.cross(wb, np.cross(wb, d))
    x = np.linalg.solve(A, b)
    return x[ws], x[wbd]


def total_energy(R_b, omega_s, omega_b, prm):
    """Total mechanical energy (kinetic + body potential relative to ball centre).

    Parameters
    ----------
    R_b : numpy.ndarray, shape (3, 3)
        Body-to-inertial rotation.
    omega_s, omega_b : array_like, shape (3,)
        Inertial angular velocities (inertial frame).
    prm : dict
        Parameter dictionary.

    Returns
    -------
    float
        ``0.5 m_s |v_k|^2 + 0.5 j_s |w_s|^2 + 0.5 m_b |v_b|^2
        + 0.5 w_b^T R_b J_b R_b^T w_b + m_b g l (R_b e3)_z``.
    """
    ws, wb = np.asarray(omega_s, float), np.asarray(omega_b, float)
    r = np.array([0.0, 0.0, -prm["r_s"]])
    d = R_b @ np.array([0.0, 0.0, prm["l"]])
    vk = np.cross(r, ws)
    vb = vk + np.cross(wb, d)
    Jin = R_b @ np.diag(prm["j_b"]) @ R_b.T
    return (
        0.5 * prm["m_s"] * vk @ vk
        + 0.5 * prm["j_s"] * ws @ ws
        + 0.5 * prm["m_b"] * vb @ vb
        + 0.5 * wb @ Jin @ wb
        + prm["m_b"] * prm["g"] * d[2]
    )


def planar_upright_eigenvalues(prm, axis="y"):
    """Unstable eigenvalue of the planar ball-pendulum linearised about upright.

    Coordinates: ball rolling angle ``phi`` (ball travel ``r_s phi``) and body
    tilt ``theta``.  With ``T = 0.5 a phid^2 + b cos(theta) phid thetad
    + 0.5 c thetad^2`` and ``V = m_b g l cos(theta)``, where
    ``a = (m_s + m_b) r_s^2 + j_s``, ``b = m_b r_s l``, ``c = m_b l^2 + j_b``
    (``j_b = j_by`` for axis 'y', ``j_bx`` for axis 'x'), linearisation gives
    eigenvalues ``{0, 0, +lam, -lam}`` with

        lam = sqrt( a m_b g l / (a c - b^2) ).

    Parameters
    ----------
    prm : dict
        Parameter dictionary.
    axis : {'y', 'x'}
        Rotation axis of the planar motion.

    Returns
    -------
    numpy.ndarray, shape (1,)
        The positive real eigenvalue.
    """
    jb = prm["j_b"][1] if axis == "y" else prm["j_b"][0]
    ms, mb, rs, l, g = prm["m_s"], prm["m_b"], prm["r_s"], prm["l"], prm["g"]
    a = (ms + mb) * rs**2 + prm["j_s"]
    b = mb * rs * l
    c = mb * l**2 + jb
    return np.array([np.sqrt(a * mb * g * l / (a * c - b**2))])


def _power(R_b, omega_s, omega_b, tau, tau_dist, prm):
    """Input power of wheel forces (ball minus body contact velocity) and tau_dist."""
    Fw, rho = wheel_forces(R_b, tau, prm)
    r = np.array([0.0, 0.0, -prm["r_s"]])
    vk = np.cross(r, omega_s)
    P = sum(Fw[j] @ (vk + np.cross(omega_s, rho[j])) - Fw[j] @ (vk + np.cross(omega_b, rho[j])) for j in range(3))
    return P + np.asarray(tau_dist, float) @ np.asarray(omega_b, float)


def _orth(R):
    u, _, vt = np.linalg.svd(R)
    return u @ vt


def _rk4_step(state, h, tau, tau_dist, prm):
    def f(s):
        Rs, Rb, ws, wb = s
        wsd, wbd = newton_euler_accelerations(Rs, Rb, ws, wb, tau, tau_dist, prm)
        return skew(ws) @ Rs, skew(wb) @ Rb, wsd, wbd

    def add(s, k, c):
        return tuple(si + c * ki for si, ki in zip(s, k, strict=False))

    k1 = f(state)
    k2 = f(add(state, k1, h / 2))
    k3 = f(add(state, k2, h / 2))
    k4 = f(add(state, k3, h))
    new = tuple(s + h / 6 * (a + 2 * b + 2 * c + d) for s, a, b, c, d in zip(state, k1, k2, k3, k4, strict=False))
    return _orth(new[0]), _orth(new[1]), new[2], new[3]


def _rotvec(v):
    th = np.linalg.norm(v)
    K = skew(v / th)
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K


if __name__ == "__main__":
    prm = dict(
        m_s=3.07, m_b=12.93, j_s=0.0255, j_b=[1.400, 1.406, 0.183], l=0.4, r_s=0.115, r_w=0.05, g=9.81, alpha=np.pi / 4
    )
    z3 = np.zeros(3)
    # (a) energy conservation, tau = 0
    s = (np.eye(3), _rotvec([0.05, -0.03, 0.2]), np.array([0.3, -0.2, 0.5]), np.array([0.1, 0.2, -0.4]))
    E0 = total_energy(s[1], s[2], s[3], prm)
    h, n = 1e-3, 500
    for _ in range(n):
        s = _rk4_step(s, h, z3, z3, prm)
    E1 = total_energy(s[1], s[2], s[3], prm)
    print(f"(a) E0={E0:.12f} E(t={n * h:.2f})={E1:.12f} rel.drift={(E1 - E0) / abs(E0):.2e}")
    assert abs(E1 - E0) < 1e-8 * abs(E0)
    # (b) planar eigenvalue, and check against the 3D model at small tilt
    lam_y = planar_upright_eigenvalues(prm, "y")[0]
    lam_x = planar_upright_eigenvalues(prm, "x")[0]
    eps = 1e-6
    _, wbd_y = newton_euler_accelerations(np.eye(3), _rotvec([0, eps, 0]), z3, z3, z3, z3, prm)
    _, wbd_x = newton_euler_accelerations(np.eye(3), _rotvec([eps, 0, 0]), z3, z3, z3, z3, prm)
    print(f"(b) lambda_y={lam_y:.10f} 1/s  lambda_x={lam_x:.10f} 1/s")
    print(
        f"    3D check: sqrt(wbd_y/eps)={np.sqrt(wbd_y[1] / eps):.10f} sqrt(wbd_x/eps)={np.sqrt(wbd_x[0] / eps):.10f}"
    )
    assert abs(np.sqrt(wbd_y[1] / eps) - lam_y) < 1e-6 * lam_y
    assert abs(np.sqrt(wbd_x[0] / eps) - lam_x) < 1e-6 * lam_x
    # (c) power balance dE/dt = P with nonzero tau, tau_dist
    tau, td = np.array([0.8, -0.5, 0.3]), np.array([0.2, -0.1, 0.4])
    s = (np.eye(3), np.eye(3), z3.copy(), z3.copy())  # start at R_b = I, omega = 0
    h, errs = 1e-4, []
    traj = [s]
    for _ in range(2000):
        traj.append(_rk4_step(traj[-1], h, tau, td, prm))
    Es = [total_energy(q[1], q[2], q[3], prm) for q in traj]
    for i in (1, 500, 1000, 1999):
        dEdt = (Es[i + 1] - Es[i - 1]) / (2 * h)
        P = _power(traj[i][1], traj[i][2], traj[i][3], tau, td, prm)
        errs.append(abs(dEdt - P))
        print(f"(c) t={i * h:.4f}: dE/dt={dEdt:.9f} P={P:.9f} diff={dEdt - P:.2e}")
    assert max(errs) < 1e-6
    print("all self-checks passed")
