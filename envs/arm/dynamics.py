"""Rigid-body helpers shared by the arm env and its model-based controllers.

Two kinds of function live here, both free of hidden state:

- functions of a MuJoCo ``(model, data)`` pair that read the quantities of the
  equations of motion  M(q) q_ddot + h(q, q_dot) = tau  (h = C q_dot + g is MuJoCo's
  ``qfrc_bias``) and of a site's task Jacobian;
- pure numpy functions of those matrices: the dynamically consistent inverse,
  the null-space projector and the null-space coordinates, docs/theory.md
  (4)-(25) (Khatib 1987 for the operational-space quantities).

Units: q [rad], M [kg m^2], h and tau [N m], position Jacobians [m/rad].
"""

from __future__ import annotations

import functools
import itertools
import math

import mujoco
import numpy as np

# --- (model, data) readers --------------------------------------------------


def set_state(model: mujoco.MjModel, data: mujoco.MjData, qpos, qvel) -> None:
    """Put (q, q_dot) into ``data`` and compute everything that depends on them.

    Runs MuJoCo's position and velocity stages (kinematics, mass matrix and its
    factorisation, bias forces, body velocities), which is what every reader
    below needs. No acceleration is computed and no time passes.

    Args:
        model: the arm's MuJoCo model.
        data: its data, written in place.
        qpos: the joint positions q ``(nq,)`` [rad].
        qvel: the joint velocities q_dot ``(nv,)`` [rad/s].
    """
    data.qpos[:] = qpos
    data.qvel[:] = qvel
    mujoco.mj_fwdPosition(model, data)
    mujoco.mj_fwdVelocity(model, data)


def mass_matrix(model: mujoco.MjModel, data: mujoco.MjData, out=None) -> np.ndarray:
    """Dense joint-space inertia M(q) [kg m^2], shape (nv, nv).

    Args:
        model: the MuJoCo model.
        data: its data, after :func:`set_state` (or a forward pass).
        out: an ``(nv, nv)`` array to write M into; default a new one.

    Returns:
        M(q) ``(nv, nv)`` [kg m^2] (``out`` when given).
    """
    if out is None:
        out = np.empty((model.nv, model.nv))
    mujoco.mj_fullM(model, data, out)
    return out


def bias_forces(data: mujoco.MjData) -> np.ndarray:
    """h(q, q_dot) = C(q, q_dot) q_dot + g(q) [N m] (a copy of ``qfrc_bias``).

    Args:
        data: the MuJoCo data, after :func:`set_state` (or a forward pass).

    Returns:
        h ``(nv,)`` [N m], a copy.
    """
    return data.qfrc_bias.copy()


def site_jacobian(model, data, site_id: int, out=None) -> np.ndarray:
    """Translational Jacobian of a site, d(site_xpos)/dq [m/rad], shape (3, nv).

    Args:
        model: the MuJoCo model.
        data: its data, after :func:`set_state` (or a forward pass).
        site_id: the site's id in ``model``.
        out: a ``(3, nv)`` array to write J into; default a new one.

    Returns:
        J ``(3, nv)`` [m/rad] (``out`` when given).
    """
    if out is None:
        out = np.empty((3, model.nv))
    mujoco.mj_jacSite(model, data, out, None, site_id)
    return out


def site_jacobian_dot(model, data, site_id: int, out=None) -> np.ndarray:
    """Time derivative of the site's translational Jacobian [m/(rad s)], (3, nv).

    ``J_dot @ q_dot`` is the velocity-product (drift) acceleration of the site.

    Args:
        model: the MuJoCo model.
        data: its data, after :func:`set_state` (positions and velocities).
        site_id: the site's id in ``model``.
        out: a ``(3, nv)`` array to write J_dot into; default a new one.

    Returns:
        J_dot ``(3, nv)`` [m/(rad s)] (``out`` when given).
    """
    if out is None:
        out = np.empty((3, model.nv))
    mujoco.mj_jacDot(
        model, data, out, None, data.site_xpos[site_id], int(model.site_bodyid[site_id])
    )
    return out


# --- pure functions of the matrices ----------------------------------------


def manipulability(J: np.ndarray) -> float:
    """Yoshikawa's manipulability sqrt(det(J J^T)) [m^m for a position task].

    Args:
        J: a task Jacobian ``(m, n)`` (a position task: [m/rad]).

    Returns:
        sqrt(det(J J^T)) >= 0 (0 where J has lost rank).
    """
    return float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))


def task_inertia(J: np.ndarray, M: np.ndarray, damping: float = 0.0) -> np.ndarray:
    """Task-space inertia Lambda = (J M^-1 J^T + damping I)^-1 [kg].

    ``damping`` (1/kg) is zero away from singularities (docs/theory.md
    (7) and (15)-(17)).

    Args:
        J: the task Jacobian ``(m, n)`` [m/rad].
        M: the joint-space inertia ``(n, n)`` [kg m^2].
        damping: added to J M^-1 J^T before the inverse [1/kg].

    Returns:
        Lambda ``(m, m)`` [kg].
    """
    JMinvJT = J @ np.linalg.solve(M, J.T)
    return np.linalg.inv(JMinvJT + damping * np.eye(J.shape[0]))


def dynamically_consistent_inverse(J: np.ndarray, M: np.ndarray) -> np.ndarray:
    """J_bar = M^-1 J^T Lambda, docs/theory.md (8) (Khatib 1987), shape (n, m).

    Args:
        J: the task Jacobian ``(m, n)`` [m/rad].
        M: the joint-space inertia ``(n, n)`` [kg m^2].

    Returns:
        J_bar ``(n, m)`` [rad/m].
    """
    return np.linalg.solve(M, J.T) @ task_inertia(J, M)


def nullspace_projector_T(J: np.ndarray, M: np.ndarray) -> np.ndarray:
    """N^T = I - J^T J_bar^T (docs/theory.md (11)): maps any tau_null to
    torques that do not accelerate the task (J M^-1 N^T = 0, (12)). Shape (n, n).

    Args:
        J: the task Jacobian ``(m, n)`` [m/rad].
        M: the joint-space inertia ``(n, n)`` [kg m^2].

    Returns:
        N^T ``(n, n)`` (dimensionless).
    """
    n = J.shape[1]
    return np.eye(n) - J.T @ dynamically_consistent_inverse(J, M).T


def _columns_for_partition(J: np.ndarray) -> tuple[int, ...]:
    """The m columns of J with the largest |det| (best-conditioned J_a)."""
    m, n = J.shape
    best, best_det = tuple(range(m)), -1.0
    for cols in itertools.combinations(range(n), m):
        d = abs(np.linalg.det(J[:, cols]))
        if d > best_det:
            best, best_det = cols, d
    return best


@functools.lru_cache(maxsize=None)
def _deleted_column_index(n: int) -> np.ndarray:
    """Index array (n, n-1): row i lists the columns of J other than i."""
    return np.array([[j for j in range(n) if j != i] for i in range(n)])


def nullspace_basis(J: np.ndarray) -> np.ndarray:
    """Z(q): rows spanning ker J, shape (n - m, n), with J Z^T = 0 (docs/theory.md (19)).

    For n - m = 1 this is the cofactor vector z_i = (-1)^i det(J without
    column i), which is smooth in q and vanishes only where J loses rank. For
    n - m > 1 it is Z = [-(J_a^-1 J_b)^T  I] with J_a the m columns of J of
    largest |det| (docs/theory.md §2.4); Z is then smooth except where that choice
    of columns changes. The null-space kinetic energy 1/2 n_dot^T Lambda_n n_dot (25),
    which the env rewards, does not depend on the choice of Z. Where J has
    lost rank (no invertible J_a) Z is the SVD basis of n - m vectors of
    ker J instead, so it stays finite.

    Args:
        J: the task Jacobian ``(m, n)`` [m/rad].

    Returns:
        Z ``(n - m, n)`` (``(0, n)`` when n <= m).
    """
    m, n = J.shape
    if n <= m:
        return np.zeros((0, n))
    if n - m == 1:
        if m == 1:  # n = 2: z = (J_2, -J_1)
            return np.array([[J[0, 1], -J[0, 0]]])
        minors = np.linalg.det(np.moveaxis(J[:, _deleted_column_index(n)], 1, 0))
        minors[1::2] *= -1.0
        return minors[None, :]
    a = list(_columns_for_partition(J))
    b = [i for i in range(n) if i not in a]
    Z = np.zeros((n - m, n))
    try:
        with np.errstate(all="ignore"):
            Z[:, a] = -np.linalg.solve(J[:, a], J[:, b]).T
        ok = bool(np.isfinite(Z).all())
    except np.linalg.LinAlgError:
        ok = False
    if not ok:
        # J has lost rank (every m x m minor vanishes, e.g. a stretched arm):
        # ker J is larger than n - m; take the n - m right singular vectors
        # of the smallest singular values, all in ker J
        return np.linalg.svd(J)[2][m:].copy()
    Z[:, b] = np.eye(n - m)
    return Z


def null_coordinates(J: np.ndarray, M: np.ndarray):
    """Null-space coordinates, docs/theory.md (19)-(21) (Ott 2008, *Cartesian
    Impedance Control of Redundant and Flexible-Joint Robots*).

    Returns ``(Z, Z_bar, Lambda_n)`` with Z = nullspace_basis(J),
    Lambda_n = Z M Z^T and Z_bar = Lambda_n^-1 Z M, so that the null-space
    velocity is n_dot = Z_bar q_dot, a null-space force eta acts as
    tau = Z_bar^T eta, and [J; Z_bar] q_dot = [x_dot; n_dot]  <=>
    q_dot = [J_bar  Z^T] [x_dot; n_dot].

    At an exact singularity of a 1-D null space the cofactor Z is zero and
    Lambda_n = 0: then Z_bar = 0 (the pseudo-inverse), so n_dot = 0 rather
    than NaN. Near it n_dot grows like 1/|Z| (the coordinate is singular
    there) but stays finite.

    Args:
        J: the task Jacobian ``(m, n)`` [m/rad].
        M: the joint-space inertia ``(n, n)`` [kg m^2].

    Returns:
        ``(Z (n - m, n), Z_bar (n - m, n), Lambda_n (n - m, n - m))``.
    """
    Z = nullspace_basis(J)
    ZM = Z @ M
    Lambda_n = ZM @ Z.T
    if Lambda_n.shape == (1, 1):
        lam = float(Lambda_n[0, 0])
        if 0.0 < lam < math.inf:
            # finite: |Z_bar| ~ |Z| |M| / (|Z|^2 |M|) = 1/|Z|, and lam > 0 needs
            # |Z| > ~1e-162, so the quotient stays far below overflow
            Z_bar = ZM / lam
        else:
            # Z = 0: the cofactor vector vanishes where J loses rank (exactly
            # singular, e.g. q = 0 of a stretched arm); the pseudo-inverse
            # convention Lambda_n^+ = 0 keeps n_dot = Z_bar q_dot finite (zero)
            Z_bar = np.zeros_like(ZM)
    else:
        Z_bar = np.linalg.solve(Lambda_n, ZM)
    return Z, Z_bar, Lambda_n


def nullspace_basis_batch(J: np.ndarray) -> np.ndarray:
    """:func:`nullspace_basis` of a stack of Jacobians J (N, m, n) -> (N, n - m, n),
    world by world the same choice (cofactors, the partition of largest
    |det|, the SVD basis where J has lost rank), without a Python loop over
    the stack (only over the distinct partitions chosen, and over worlds at an
    exact rank loss).

    Args:
        J: the stack of task Jacobians ``(N, m, n)`` [m/rad].

    Returns:
        Z ``(N, n - m, n)`` (``(N, 0, n)`` when n <= m).
    """
    N, m, n = J.shape
    if n <= m:
        return np.zeros((N, 0, n))
    if n - m == 1:
        if m == 1:
            return np.stack([J[:, 0, 1], -J[:, 0, 0]], 1)[:, None, :]
        minors = np.linalg.det(np.moveaxis(J[:, :, _deleted_column_index(n)], 2, 1))
        minors[:, 1::2] *= -1.0
        return minors[:, None, :]
    combos = list(itertools.combinations(range(n), m))
    dets = np.abs(np.linalg.det(np.moveaxis(J[:, :, np.array(combos)], 2, 1)))
    choice = np.argmax(dets, axis=1)  # the first of the largest, as _columns_for_partition
    Z = np.zeros((N, n - m, n))
    for c in np.unique(choice):
        rows = np.flatnonzero(choice == c)
        a = list(combos[c])
        b = [i for i in range(n) if i not in a]
        Zc = np.zeros((len(rows), n - m, n))
        try:
            with np.errstate(all="ignore"):
                Zc[:, :, a] = -np.swapaxes(
                    np.linalg.solve(J[rows][:, :, a], J[rows][:, :, b]), 1, 2
                )
            ok = np.isfinite(Zc).reshape(len(rows), -1).all(1)
        except np.linalg.LinAlgError:
            ok = np.zeros(len(rows), bool)
        Zc[:, :, b] = np.eye(n - m)
        for k in np.flatnonzero(~ok):  # exactly singular: world by world
            Zc[k] = nullspace_basis(J[rows[k]])
        Z[rows] = Zc
    return Z


def null_coordinates_batch(J: np.ndarray, M: np.ndarray):
    """:func:`null_coordinates` of stacks J (N, m, n), M (N, n, n).

    Args:
        J: the stack of task Jacobians ``(N, m, n)`` [m/rad].
        M: the stack of joint-space inertias ``(N, n, n)`` [kg m^2].

    Returns:
        ``(Z (N, n - m, n), Z_bar (N, n - m, n), Lambda_n (N, n - m, n - m))``;
            Z_bar is zero in the worlds where a 1-D Lambda_n is not positive and
            finite.
    """
    Z = nullspace_basis_batch(J)
    ZM = Z @ M
    Lambda_n = ZM @ np.swapaxes(Z, 1, 2)
    if Lambda_n.shape[1:] == (1, 1):
        lam = Lambda_n[:, 0, 0]
        ok = (lam > 0.0) & (lam < math.inf)
        Z_bar = np.zeros_like(ZM)
        Z_bar[ok] = ZM[ok] / lam[ok, None, None]
    elif Lambda_n.shape[1] == 0:
        Z_bar = ZM
    else:
        Z_bar = np.linalg.solve(Lambda_n, ZM)
    return Z, Z_bar, Lambda_n


def wrap_angle(q):
    """Wrap angles [rad] to [-pi, pi).

    Args:
        q: angles [rad], a float or an array of any shape.

    Returns:
        the wrapped angles, an array of ``q``'s shape [rad].
    """
    return (np.asarray(q) + np.pi) % (2.0 * np.pi) - np.pi
