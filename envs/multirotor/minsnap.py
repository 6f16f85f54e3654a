"""Minimum-snap polynomial trajectories through waypoints (Mellinger & Kumar
2011; docs/theory.md (115)-(118)).

Pure numpy. Frame-agnostic: the trajectory is a curve in whatever frame the
waypoints are given in (the quadrotor code uses Lee's frame, world e3 down;
Lee, Leok & McClamroch 2010).

Problem (per axis x, y, z independently; the yaw angle psi with the same
solver, see below). With k waypoints w_0..w_{k-1} reached at the breakpoints
t_0 = 0 < t_1 < ... < t_{k-1} = T (segment durations T_i = t_{i+1} - t_i),
each segment i is a polynomial of degree ``degree`` (7 by default) in the
normalised time tau = (t - t_i) / T_i in [0, 1],

    p_i(t) = sum_j c_ij tau^j,     d^k p_i/dt^k = T_i^-k d^k p_i/dtau^k,

and the coefficients minimise the snap cost (docs/theory.md (115)-(116))

    J = sum_i int_{t_i}^{t_{i+1}} (d^4 p/dt^4)^2 dt = sum_i T_i^-7 c_i^T Q c_i,
    Q_jl = [j!/(j-4)!] [l!/(l-4)!] / (j + l - 7)     (j, l >= 4, else 0),

subject to the linear equalities A c = b:

- waypoints: p_i(t_i) = w_i and p_i(t_{i+1}) = w_{i+1} (both ends of each
  segment, which also makes the position continuous);
- continuity of derivatives 1..``continuity`` (default 4: velocity,
  acceleration, jerk and snap) at every interior waypoint;
- boundary conditions: velocity, acceleration and jerk at t = 0 and t = T
  (zero by default; any value may be given, NaN leaves it free).

The equality-constrained QP min 1/2 c^T H c s.t. A c = b is solved through
its KKT system [[H, A^T], [A, 0]] [c; lam] = [0; b] (docs/theory.md (117))
with np.linalg.solve
(lstsq if singular) after
(i) expressing time in units of the mean segment duration (so H and A hold
ratios T_i / T_mean, not raw powers of seconds), (ii) normalising every
constraint row to unit max-norm and (iii) a symmetric diagonal (Ruiz)
equilibration of the KKT matrix, followed by one step of iterative refinement
(axes with the same boundary pattern share one solve).
With degree 7 and continuity 0..4 there are 8n unknowns and 6n + 2 equalities
per axis (n segments, all six boundary values given), so 2n - 2 degrees of
freedom remain and the optimum is unique. The Euler-Lagrange condition of the
snap cost (p^(8) = 0 on each segment and natural conditions at the knots)
makes the optimum C^6 at interior waypoints, although only C^4 is imposed;
the tests check this as a certificate of optimality.

Yaw: if ``yaw`` (k,) is given it is interpolated with the same minimum-snap
solver (degree 7, continuity of psi and its first four derivatives, psi_dot,
psi_ddot and psi_dddot given at the ends, zero by default), so psi, psi_dot and
psi_ddot -- what the flatness map needs -- are smooth. The yaw values are used
literally (no angle wrapping: pass ``np.unwrap``-ed values). Without ``yaw``
psi = 0 throughout. The yaw polynomial does not enter ``snap_cost()``.

Time allocation (when ``durations`` is None), by :func:`allocate_times`
(docs/theory.md (118)):

    T_i = max(||w_{i+1} - w_i|| / avg_speed, min_duration)

i.e. segment time proportional to the straight-line distance at the average
speed ``avg_speed`` [m/s] (default 1.0), with a floor ``min_duration`` [s]
(default 0.5) so short or pure-yaw segments keep a finite duration and the
KKT system stays well scaled.

Evaluation is clamped: before t = 0 the first waypoint, after t = T the last
waypoint, both held at rest (zero derivatives). With the default zero
boundary conditions this is continuous (to the snap) at both ends.

``naive_spline(waypoints, durations)`` is the comparison for the test "the
min-snap cost is lower than a naive spline's": per segment the unique degree-7
Hermite polynomial with the waypoint positions, Catmull-Rom velocities
v_i = (w_{i+1} - w_{i-1}) / (T_{i-1} + T_i) at interior waypoints (zero at the
ends), and zero acceleration and jerk at every waypoint. It is C^3 (its snap
jumps at the knots but is square integrable) and satisfies the same
waypoints, durations and zero boundary conditions, so it is a feasible point
of the C^3 problem, whose optimum is the (automatically C^6) minimum-snap
trajectory: its cost can never be lower. (A cubic spline would not do: its
snap is zero inside the segments and a Dirac comb at the knots, so its snap
cost is infinite, not comparable.) Both snap costs are computed by the same
analytic formula :meth:`PiecewisePolynomial.snap_cost`.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "PiecewisePolynomial",
    "MinSnapTrajectory",
    "allocate_times",
    "naive_spline",
    "solve_min_derivative",
    "derivative_row",
    "cost_matrix",
]

DEFAULT_AVG_SPEED = 1.0  # [m/s]
DEFAULT_MIN_DURATION = 0.5  # [s]


# --------------------------------------------------------------------------- #
# Polynomial building blocks (in the normalised time tau in [0, 1])
# --------------------------------------------------------------------------- #
def _falling(j: np.ndarray, k: int) -> np.ndarray:
    """j!/(j-k)! elementwise (0 where j < k)."""
    out = np.ones(j.shape, dtype=float)
    for i in range(k):
        out *= j - i
    return np.where(j >= k, out, 0.0)


def derivative_row(degree: int, k: int, tau: float) -> np.ndarray:
    """Row r with d^k/dtau^k sum_j c_j tau^j = r @ c at ``tau``.

    Args:
        degree: the polynomial degree.
        k: the derivative's order.
        tau: the normalised time in [0, 1].

    Returns:
        r ``(degree + 1,)``.
    """
    j = np.arange(degree + 1)
    ff = _falling(j, k)
    powers = np.where(j >= k, float(tau) ** np.maximum(j - k, 0), 0.0)
    return ff * powers


def cost_matrix(degree: int, r: int = 4) -> np.ndarray:
    """Q with int_0^1 (d^r p/dtau^r)^2 dtau = c^T Q c (Hessian / 2).

    Args:
        degree: the polynomial degree.
        r: the derivative's order of the cost.

    Returns:
        Q ``(degree + 1, degree + 1)``, zero outside the rows and columns
            j, l >= r.
    """
    j = np.arange(degree + 1)
    ff = _falling(j, r)
    Q = np.zeros((degree + 1, degree + 1))
    for a in range(r, degree + 1):
        for b in range(r, degree + 1):
            Q[a, b] = ff[a] * ff[b] / (a + b - 2 * r + 1)
    return Q


# --------------------------------------------------------------------------- #
# Piecewise polynomial container
# --------------------------------------------------------------------------- #
class PiecewisePolynomial:
    """Piecewise polynomial in normalised time, clamped at rest outside [0, T].

    ``coeffs`` has shape (n_segments, degree + 1, dim): segment i is
    p_i(t) = sum_j coeffs[i, j] tau^j with tau = (t - times[i]) / durations[i].
    """

    def __init__(self, coeffs: np.ndarray, durations: np.ndarray):
        coeffs = np.asarray(coeffs, dtype=float)
        if coeffs.ndim == 2:
            coeffs = coeffs[:, :, None]
        self.coeffs = coeffs
        self.durations = np.asarray(durations, dtype=float).reshape(-1)
        if self.durations.shape[0] != coeffs.shape[0]:
            raise ValueError("one duration per segment")
        if np.any(~np.isfinite(self.durations)) or np.any(self.durations <= 0):
            raise ValueError("segment durations must be finite and > 0")
        self.degree = coeffs.shape[1] - 1
        self.dim = coeffs.shape[2]
        self.times = np.concatenate([[0.0], np.cumsum(self.durations)])
        self.T = float(self.times[-1])

    @property
    def n_segments(self) -> int:
        return self.coeffs.shape[0]

    def eval_segment(self, i: int, tau: float, n: int = 4) -> np.ndarray:
        """Derivatives 0..n w.r.t. physical time of segment i at ``tau`` (not
        clamped; tau = 0 and tau = 1 give its one-sided limits at the knots).
        Shape (n + 1, dim).

        Args:
            i: the segment's index.
            tau: the normalised time in [0, 1].
            n: the highest derivative.

        Returns:
            ``(n + 1, dim)``: row k the k-th derivative [unit of the values / s^k].
        """
        Ti = self.durations[i]
        out = np.empty((n + 1, self.dim))
        for k in range(n + 1):
            out[k] = derivative_row(self.degree, k, tau) @ self.coeffs[i] / Ti**k
        return out

    def derivatives(self, t: float, n: int = 4) -> np.ndarray:
        """Derivatives 0..n at time t (clamped: at rest at the first / last
        point outside [0, T]). Shape (n + 1, dim).

        Args:
            t: the time [s].
            n: the highest derivative.

        Returns:
            ``(n + 1, dim)``: row k the k-th derivative [unit of the values / s^k].
        """
        t = float(t)
        if t < 0.0 or t > self.T:
            out = np.zeros((n + 1, self.dim))
            out[0] = self.coeffs[0, 0] if t < 0.0 else self.coeffs[-1].sum(axis=0)
            return out
        i = int(np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, self.n_segments - 1))
        tau = (t - self.times[i]) / self.durations[i]
        return self.eval_segment(i, min(max(tau, 0.0), 1.0), n)

    def __call__(self, t: float):
        """(position, velocity, acceleration, jerk, snap) at t, each (dim,)."""
        d = self.derivatives(t, 4)
        return d[0], d[1], d[2], d[3], d[4]

    def cost(self, r: int = 4) -> float:
        """sum over axes of int_0^T (d^r p/dt^r)^2 dt, analytically.

        Args:
            r: the derivative's order.

        Returns:
            The cost [unit of the values^2 / s^(2r - 1)].
        """
        Q = cost_matrix(self.degree, r)
        total = 0.0
        for i in range(self.n_segments):
            c = self.coeffs[i]
            total += np.einsum("ja,jl,la->", c, Q, c) / self.durations[i] ** (2 * r - 1)
        return float(total)

    def snap_cost(self) -> float:
        """sum over axes of int_0^T ||d^4 p/dt^4||^2 dt (analytic)."""
        return self.cost(4)


# --------------------------------------------------------------------------- #
# Time allocation and the KKT solve
# --------------------------------------------------------------------------- #
def allocate_times(
    waypoints, avg_speed: float = DEFAULT_AVG_SPEED, min_duration: float = DEFAULT_MIN_DURATION
) -> np.ndarray:
    """T_i = max(||w_{i+1} - w_i|| / avg_speed, min_duration) [s].

    Args:
        waypoints: the waypoints ``(k, dim)`` [m].
        avg_speed: the average speed [m/s].
        min_duration: the shortest segment [s].

    Returns:
        The durations ``(k - 1,)`` [s].

    Raises:
        ValueError: unless avg_speed and min_duration are > 0.
    """
    w = np.asarray(waypoints, dtype=float)
    if not (avg_speed > 0 and min_duration > 0):
        raise ValueError("avg_speed and min_duration must be > 0")
    dist = np.linalg.norm(np.diff(w, axis=0), axis=1)
    return np.maximum(dist / avg_speed, min_duration)


def _bc_array(bc, dim: int, nbc: int) -> np.ndarray:
    """Boundary derivatives 1..nbc as an (nbc, dim) array (zeros by default;
    fewer rows given -> the rest zero; NaN -> free)."""
    out = np.zeros((nbc, dim))
    if bc is None:
        return out
    bc = np.asarray(bc, dtype=float)
    if bc.ndim == 1:
        bc = bc.reshape(-1, dim) if dim > 1 else bc.reshape(-1, 1)
    if bc.shape[0] > nbc or bc.shape[1] != dim:
        raise ValueError(f"boundary conditions: at most {nbc} rows of {dim} values")
    out[: bc.shape[0]] = bc
    return out


def _kkt_solve(H: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """argmin 1/2 x^T H x s.t. A x = b via the equilibrated KKT system.

    b may hold several right-hand sides as columns (same H and A)."""
    nx, m = H.shape[0], A.shape[0]
    b = np.asarray(b, dtype=float)
    b2 = b.reshape(m, -1)
    K = np.zeros((nx + m, nx + m))
    K[:nx, :nx] = H
    K[:nx, nx:] = A.T
    K[nx:, :nx] = A
    rhs = np.vstack([np.zeros((nx, b2.shape[1])), b2])
    # Ruiz equilibration: D K D with unit max-norm rows / columns.
    d = np.ones(nx + m)
    Ks = K.copy()
    for _ in range(20):
        s = np.sqrt(np.max(np.abs(Ks), axis=1))
        s[s == 0] = 1.0
        Ks = Ks / s[:, None] / s[None, :]
        d /= s
        if np.max(np.abs(s - 1.0)) < 1e-3:
            break
    rs = d[:, None] * rhs

    def lin(r):
        try:
            y = np.linalg.solve(Ks, r)
            if np.all(np.isfinite(y)):
                return y
        except np.linalg.LinAlgError:
            pass
        # singular (e.g. too many free boundary values): minimum-norm solution
        return np.linalg.lstsq(Ks, r, rcond=None)[0]

    y = lin(rs)
    y += lin(rs - Ks @ y)  # one step of iterative refinement
    x = (d[:, None] * y)[:nx]
    return x.reshape((nx,) + b.shape[1:])


def _checked_problem(values, durations, r, degree, continuity):
    """Waypoints (k, dim) and durations (k-1,) as arrays, or a ValueError."""
    w = np.asarray(values, dtype=float)
    if w.ndim == 1:
        w = w[:, None]
    n = w.shape[0] - 1
    T = np.asarray(durations, dtype=float).reshape(-1)
    if n < 1:
        raise ValueError("need at least two waypoints")
    if T.shape[0] != n:
        raise ValueError(f"{n} segment durations expected, got {T.shape[0]}")
    if np.any(~np.isfinite(T)) or np.any(T <= 0):
        raise ValueError("segment durations must be finite and > 0")
    if not np.all(np.isfinite(w)):
        raise ValueError("waypoints must be finite")
    if degree < 2 * r - 1:
        raise ValueError(f"degree must be >= {2 * r - 1} for a minimum-r-th-derivative problem")
    if not (r <= continuity <= degree - 1):
        raise ValueError(f"continuity must be in [{r}, {degree - 1}]")
    return w, T


def _scaled_hessian(degree: int, r: int, s) -> np.ndarray:
    """Block-diagonal Hessian of the r-th-derivative cost in scaled time
    (segment durations ``s`` in units of the mean; times Tbar^(2r-1))."""
    n, nc = len(s), degree + 1
    Q = cost_matrix(degree, r)
    Hs = np.zeros((n * nc, n * nc))
    for i in range(n):
        Hs[i * nc : (i + 1) * nc, i * nc : (i + 1) * nc] = 2.0 * Q / s[i] ** (2 * r - 1)
    return Hs


def _common_constraints(degree: int, continuity: int, s):
    """Rows shared by every axis: each segment passes through its two
    waypoints, and derivatives 1..continuity are continuous at the inner
    waypoints. Returns (A, sources) with sources[j] = ("w", waypoint index)
    or ("zero", 0) naming the right-hand side of row j."""
    n, nc = len(s), degree + 1
    rows, sources = [], []
    for i in range(n):
        for tau, wi in ((0.0, i), (1.0, i + 1)):
            row = np.zeros(n * nc)
            row[i * nc : (i + 1) * nc] = derivative_row(degree, 0, tau)
            rows.append(row)
            sources.append(("w", wi))
    for i in range(1, n):
        for q in range(1, continuity + 1):
            row = np.zeros(n * nc)
            row[(i - 1) * nc : i * nc] = derivative_row(degree, q, 1.0) / s[i - 1] ** q
            row[i * nc : (i + 1) * nc] = -derivative_row(degree, q, 0.0) / s[i] ** q
            rows.append(row)
            sources.append(("zero", 0))
    return np.array(rows), sources


def _axis_constraints(A_common, sources, w_axis, bs_axis, be_axis, degree, s, Tbar):
    """(A, b) of one axis: the common rows plus its fixed boundary
    derivatives (NaN = free), in scaled time."""
    n, nc = len(s), degree + 1
    A_rows = [A_common]
    b = [w_axis[wi] if kind == "w" else 0.0 for kind, wi in sources]
    for q in range(1, len(bs_axis) + 1):
        for seg, tau, val in ((0, 0.0, bs_axis[q - 1]), (n - 1, 1.0, be_axis[q - 1])):
            if not np.isfinite(val):
                continue  # free
            row = np.zeros(n * nc)
            row[seg * nc : (seg + 1) * nc] = derivative_row(degree, q, tau) / s[seg] ** q
            A_rows.append(row[None, :])
            b.append(val * Tbar**q)  # derivative in scaled time
    A = np.vstack(A_rows)
    if A.shape[0] > n * nc:
        raise ValueError("over-determined: lower `continuity` or free some boundary values")
    return A, np.asarray(b)


def solve_min_derivative(
    values,
    durations,
    r: int = 4,
    degree: int = 7,
    continuity: int = 4,
    start=None,
    end=None,
    return_system: bool = False,
):
    """Minimum-r-th-derivative piecewise polynomials through ``values``
    (Mellinger & Kumar 2011; docs/theory.md (115)-(118)).

    Args:
        values: the waypoints ``(k, dim)`` or ``(k,)``.
        durations: the segment durations ``(k - 1,)`` [s].
        r: the derivative's order of the cost (4: snap).
        degree: the polynomial degree per segment (>= 2 r - 1).
        continuity: the highest derivative continuous at the interior
            waypoints, in [r, degree - 1].
        start: derivatives 1..(r-1) at t = 0 (rows: velocity, acceleration,
            jerk for r = 4; default zero, NaN = free; fewer rows: the rest
            zero).
        end: the same at t = T.
        return_system: also return the QP of every axis.

    Returns:
        Coefficients ``(n_seg, degree+1, dim)`` in the normalised time of each
            segment (tau in [0, 1]). With ``return_system=True`` the pair
            (coefficients, per axis (H, A, b) of the QP in these coefficients,
            flattened segment by segment): 1/2 c^T H c is that axis's
            r-th-derivative cost in physical time, and A c = b are its equality
            constraints (rows in time units of the mean segment duration).

    Raises:
        ValueError: for fewer than two waypoints, non-finite values, durations
            that are not finite and > 0 or not one per segment, a degree or
            continuity out of range, too many boundary rows, or an
            over-determined system.
    """
    w, T = _checked_problem(values, durations, r, degree, continuity)
    n, dim = T.shape[0], w.shape[1]
    bs, be = _bc_array(start, dim, r - 1), _bc_array(end, dim, r - 1)
    nc = degree + 1
    Tbar = float(np.mean(T))
    s = T / Tbar  # durations in units of the mean duration
    Hs = _scaled_hessian(degree, r, s)
    A_common, sources = _common_constraints(degree, continuity, s)
    systems = [
        _axis_constraints(A_common, sources, w[:, a], bs[:, a], be[:, a], degree, s, Tbar)
        for a in range(dim)
    ]
    # axes with the same free / fixed boundary pattern share one factorisation
    patterns = {}
    for a in range(dim):
        key = tuple(np.isfinite(np.concatenate([bs[:, a], be[:, a]])))
        patterns.setdefault(key, []).append(a)
    coeffs = np.zeros((n, nc, dim))
    for axes in patterns.values():
        A = systems[axes[0]][0]
        nrm = np.max(np.abs(A), axis=1)
        B = np.column_stack([systems[a][1] / nrm for a in axes])
        X = _kkt_solve(Hs, A / nrm[:, None], B)
        for col, a in enumerate(axes):
            coeffs[:, :, a] = X[:, col].reshape(n, nc)
    if return_system:
        # cost of an axis = 1/2 c^T H c with H = Hs / Tbar^(2r-1) (physical time)
        H = Hs / Tbar ** (2 * r - 1)
        return coeffs, [(H, A, b) for A, b in systems]
    return coeffs


# --------------------------------------------------------------------------- #
# Public trajectory classes
# --------------------------------------------------------------------------- #
class MinSnapTrajectory(PiecewisePolynomial):
    """Minimum-snap trajectory through ``waypoints`` (k, 3) (see module doc).

    Parameters
    ----------
    waypoints : (k, 3) positions [m], k >= 2.
    durations : (k-1,) segment durations [s]; None -> :func:`allocate_times`.
    avg_speed, min_duration : the time-allocation rule's parameters.
    yaw : (k,) yaw angles [rad] at the waypoints, or None (psi = 0).
    start, end : (3, 3) velocity, acceleration and jerk (rows) at t = 0 / T;
        None -> zero; NaN entries are free; fewer rows -> the rest zero.
    yaw_start, yaw_end : (3,) psi_dot, psi_ddot, psi_dddot at the ends (zero by default).
    degree : polynomial degree per segment (7, or 9).
    continuity : highest derivative imposed continuous at interior waypoints (>= 4).

    ``traj(t)`` -> (pos, vel, acc, jerk, snap), each (3,); ``traj.yaw(t)`` ->
    (psi, psi_dot, psi_ddot); ``traj.snap_cost()``; ``traj.T`` total duration.
    """

    def __init__(
        self,
        waypoints,
        durations=None,
        avg_speed: float = DEFAULT_AVG_SPEED,
        yaw=None,
        start=None,
        end=None,
        yaw_start=None,
        yaw_end=None,
        min_duration: float = DEFAULT_MIN_DURATION,
        degree: int = 7,
        continuity: int = 4,
    ):
        w = np.asarray(waypoints, dtype=float)
        if w.ndim != 2 or w.shape[1] != 3 or w.shape[0] < 2:
            raise ValueError("waypoints must have shape (k, 3) with k >= 2")
        if durations is None:
            durations = allocate_times(w, avg_speed, min_duration)
        durations = np.asarray(durations, dtype=float).reshape(-1)
        coeffs = solve_min_derivative(
            w, durations, r=4, degree=degree, continuity=continuity, start=start, end=end
        )
        super().__init__(coeffs, durations)
        self.waypoints = w
        self.yaw_waypoints = None
        self._yaw = None
        if yaw is not None:
            psi = np.asarray(yaw, dtype=float).reshape(-1)
            if psi.shape[0] != w.shape[0]:
                raise ValueError("one yaw angle per waypoint")
            yc = solve_min_derivative(
                psi,
                durations,
                r=4,
                degree=degree,
                continuity=continuity,
                start=yaw_start,
                end=yaw_end,
            )
            self._yaw = PiecewisePolynomial(yc, durations)
            self.yaw_waypoints = psi

    def yaw(self, t: float):
        """(psi, psi_dot, psi_ddot) at t [rad, rad/s, rad/s^2] (clamped like the position).

        Args:
            t: the time [s].

        Returns:
            ``(psi, psi_dot, psi_ddot)``, floats (zeros without a yaw).
        """
        if self._yaw is None:
            return 0.0, 0.0, 0.0
        d = self._yaw.derivatives(t, 2)[:, 0]
        return float(d[0]), float(d[1]), float(d[2])

    def yaw_derivatives(self, t: float, n: int = 4) -> np.ndarray:
        """psi and its derivatives 0..n at t, shape (n + 1,).

        Args:
            t: the time [s].
            n: the highest derivative.

        Returns:
            Entry k the k-th derivative of psi [rad/s^k] (zeros without a yaw).
        """
        if self._yaw is None:
            return np.zeros(n + 1)
        return self._yaw.derivatives(t, n)[:, 0]


def naive_spline(waypoints, durations) -> PiecewisePolynomial:
    """Degree-7 Hermite segments: Catmull-Rom velocities, zero acceleration and
    jerk at every waypoint, rest at both ends (C^3; see the module doc).

    Args:
        waypoints: the waypoints ``(k, dim)`` or ``(k,)``.
        durations: the segment durations ``(k - 1,)`` [s].

    Returns:
        The spline through the waypoints.

    Raises:
        ValueError: unless there is one duration per segment, each finite
            and > 0.
    """
    w = np.asarray(waypoints, dtype=float)
    if w.ndim == 1:
        w = w[:, None]
    T = np.asarray(durations, dtype=float).reshape(-1)
    k, dim = w.shape
    n = k - 1
    if T.shape[0] != n:
        raise ValueError(f"{n} segment durations expected")
    v = np.zeros((k, dim))
    for i in range(1, n):
        v[i] = (w[i + 1] - w[i - 1]) / (T[i - 1] + T[i])
    degree = 7
    M = np.array([derivative_row(degree, q, tau) for tau in (0.0, 1.0) for q in range(4)])
    coeffs = np.zeros((n, degree + 1, dim))
    for i in range(n):
        rhs = np.zeros((8, dim))
        rhs[0], rhs[1] = w[i], v[i] * T[i]
        rhs[4], rhs[5] = w[i + 1], v[i + 1] * T[i]
        coeffs[i] = np.linalg.solve(M, rhs)
    return PiecewisePolynomial(coeffs, T)
