"""Build the MJCF of the flexible-joint arm from the env's keyword arguments.

See ``assets/flexible_joint_arm.xml`` for the structure (per joint a massless
rotor on hinge theta with armature B, the link on a deflection hinge phi with
stiffness K, q = theta + phi) and units.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from ..mjcf import add_uniform_rod, fmt, load_asset, raise_camera

#: mass [kg] and inertia [kg m^2] of the (ideally massless) rotor bodies
ROTOR_TOKEN_MASS = 1e-9


def build_fjr_xml(
    link_lengths, link_masses, B, K, sim_dt: float, viscous, gravity: float = 9.81
) -> str:
    """MJCF string of an n-link flexible-joint arm (n = len(link_lengths)).

    Args:
        link_lengths: the uniform rods' lengths, one per link [m].
        link_masses: their masses, one per link [kg].
        B: motor inertias (reflected through the gear): ``armature`` of the
            theta hinges, one per joint [kg m^2].
        K: joint stiffnesses: ``stiffness`` of the deflection hinges, one per
            joint [N m/rad].
        sim_dt: physics step [s].
        viscous: motor viscous friction (``damping`` of theta), one per joint
            [N m s/rad].
        gravity: along world -y (the arm's plane is vertical) [m/s^2].

    Returns:
        The MJCF document, a string.
    """
    root = load_asset(__package__, "flexible_joint_arm.xml", sim_dt, f"0 {fmt(-gravity)} 0")
    world = root.find("worldbody")
    raise_camera(root, "front", sum(link_lengths))
    parent, offset = world.find("body[@name='base']"), 0.0
    actuators = ET.SubElement(root, "actuator")
    for i, (l, m, b, k, c) in enumerate(zip(link_lengths, link_masses, B, K, viscous), start=1):
        rotor = ET.SubElement(parent, "body", name=f"rotor{i}", pos=f"{fmt(offset)} 0 0")
        ET.SubElement(
            rotor, "joint", name=f"theta{i}", armature=fmt(b), damping=fmt(c), **{"class": "rotor"}
        )
        t = fmt(ROTOR_TOKEN_MASS)
        ET.SubElement(rotor, "inertial", pos="0 0 0", mass=t, diaginertia=f"{t} {t} {t}")
        ET.SubElement(rotor, "geom", name=f"rotor{i}", pos="0 0 0.03", **{"class": "rotor"})
        # a mark on the rotor disc, so that its angle theta is visible
        ET.SubElement(
            rotor,
            "geom",
            name=f"rotor{i}_mark",
            type="box",
            size="0.03 0.008 0.003",
            pos="0.03 0 0.045",
            material="mark",
            contype="0",
            conaffinity="0",
            mass="0",
        )
        link = ET.SubElement(rotor, "body", name=f"link{i}")
        ET.SubElement(link, "joint", name=f"phi{i}", stiffness=fmt(k), **{"class": "link"})
        add_uniform_rod(link, f"link{i}", l, m)
        ET.SubElement(actuators, "motor", name=f"motor{i}", joint=f"theta{i}", gear="1")
        parent, offset = link, l
    ET.SubElement(
        parent, "site", name="tip", pos=f"{fmt(offset)} 0 0", size="0.03", rgba="0.1 0.7 0.2 1"
    )
    return ET.tostring(root, encoding="unicode")


def theta_phi_dofs(n: int):
    """Dof indices of the motor hinges theta_i and deflection hinges phi_i.

    Args:
        n: the number of joints.

    Returns:
        ``(theta dofs, phi dofs)``: two lists of n indices (0, 2, ... and 1,
            3, ...).
    """
    return list(range(0, 2 * n, 2)), list(range(1, 2 * n, 2))


def motor_inertia(model) -> np.ndarray:
    """B [kg m^2] per joint, read from the compiled model (theta armature).

    Args:
        model: the compiled flexible-joint arm.

    Returns:
        B ``(n,)`` [kg m^2], a copy.
    """
    th, _ = theta_phi_dofs(model.nv // 2)
    return model.dof_armature[th].copy()


def joint_stiffness(model) -> np.ndarray:
    """K [N m/rad] per joint, read from the compiled model (phi stiffness).

    Args:
        model: the compiled flexible-joint arm.

    Returns:
        K ``(n,)`` [N m/rad], a copy.
    """
    _, ph = theta_phi_dofs(model.nv // 2)
    return model.jnt_stiffness[[model.dof_jntid[i] for i in ph]].copy()


def link_terms(model, data, q, q_dot):
    """Link-side M(q) [kg m^2] and h(q, q_dot) = C q_dot + g [N m] of the
    reduced model (Spong 1987; docs/theory.md (53)),
    from MuJoCo: the arm is put rigid (theta = q, phi = 0, theta_dot = q_dot)
    and the phi-phi block of its inertia and the phi entries of its bias forces
    are read. In (theta, q) coordinates (phi = q - theta) the
    inertia is blockdiag(B, M(q)) and the bias has no theta part, because the
    rotors are massless (tested).

    Args:
        model: the compiled flexible-joint arm.
        data: a scratch ``MjData`` of it (its state is overwritten).
        q: the link angles ``(n,)`` [rad].
        q_dot: the link velocities ``(n,)`` [rad/s].

    Returns:
        ``(M (n, n) [kg m^2], h (n,) [N m])``.
    """
    import mujoco

    n = model.nv // 2
    th, ph = theta_phi_dofs(n)
    data.qpos[:] = 0.0
    data.qvel[:] = 0.0
    data.qpos[th] = q
    data.qvel[th] = q_dot
    mujoco.mj_fwdPosition(model, data)
    mujoco.mj_fwdVelocity(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    return full[np.ix_(ph, ph)], data.qfrc_bias[ph].copy()


def link_gravity(model, data, q) -> np.ndarray:
    """g(q) [N m] of the link side: :func:`link_terms` at rest.

    Args:
        model: the compiled flexible-joint arm.
        data: a scratch ``MjData`` of it (its state is overwritten).
        q: the link angles ``(n,)`` [rad].

    Returns:
        g(q) ``(n,)`` [N m].
    """
    return link_terms(model, data, q, np.zeros(model.nv // 2))[1]


def linearised_at_rest(B, K, M, G):
    """The reduced model (52)-(53) linearised about a rest point
    (theta*, q*), K (theta* - q*) = g(q*), without friction (docs/theory.md
    (71a)): x = (dtheta, dq, dtheta_dot, dq_dot), x_dot = A x + B_u dtau_m.
    At rest C(q, q_dot) q_dot is quadratic in q_dot and drops out, and
    M(q) q_ddot is linear in q_ddot = 0, so only M(q*) and the gravity
    Jacobian G = dg/dq(q*) remain.

    Args:
        B: the motor inertias ``(n,)`` [kg m^2].
        K: the joint stiffnesses ``(n,)`` [N m/rad].
        M: the link inertia M(q*) ``(n, n)`` [kg m^2].
        G: the gravity Jacobian dg/dq at q* ``(n, n)`` [N m/rad].

    Returns:
        ``(A (4n, 4n) [1/s^2 and 1], B_u (4n, n) [1/(kg m^2)])``.
    """
    K = np.diag(np.atleast_1d(np.asarray(K, float)))
    B_inv = np.diag(1.0 / np.atleast_1d(np.asarray(B, float)))
    M_inv = np.linalg.inv(np.atleast_2d(np.asarray(M, float)))
    G = np.atleast_2d(np.asarray(G, float))
    n = len(K)
    Z, I = np.zeros((n, n)), np.eye(n)
    A = np.block(
        [
            [Z, Z, I, Z],
            [Z, Z, Z, I],
            [-B_inv @ K, B_inv @ K, Z, Z],
            [M_inv @ K, -M_inv @ (K + G), Z, Z],
        ]
    )
    return A, np.vstack([Z, Z, B_inv, Z])


def gravity_jacobian(model, data, q, step: float = 1e-6) -> np.ndarray:
    """dg/dq(q) [N m/rad] of :func:`link_gravity`, by central differences
    (error ~1e-12 relative at the default step).

    Args:
        model: the compiled flexible-joint arm.
        data: a scratch ``MjData`` of it (its state is overwritten).
        q: the link angles ``(n,)`` [rad].
        step: the difference step [rad].

    Returns:
        The Jacobian ``(n, n)``: column j is dg/dq_j.
    """
    q = np.asarray(q, float)
    n = len(q)
    J = np.empty((n, n))
    for j in range(n):
        dq = np.zeros(n)
        dq[j] = step
        J[:, j] = (link_gravity(model, data, q + dq) - link_gravity(model, data, q - dq)) / (
            2 * step
        )
    return J
