/* Compiled inner loop of ctrlgym/RedundantArm-v0 (backend="compiled").
 *
 * The same physics step as ctrlgym.envs.arm.task_space.physics_step, repeated
 * nsteps times without returning to Python: MuJoCo's position and velocity
 * stages, the task-space inverse-dynamics law (Khatib 1987; docs/theory.md
 * (14) with the damped Lambda of (17))
 *
 *     tau = tau_null + J^T Lambda (u - Jdot qdot + A^T (h - tau_null)),
 *     A = M^-1 J^T,  Lambda = (J A + lambda^2 I)^-1,
 *
 * then, with joint position/speed limits, saturation in the null space
 * (SNS; ctrlgym.envs.arm.joint_limits, docs/theory.md (51d)-(51h)) when the
 * accelerations leave the box, the acceleration stage with that torque,
 * and MuJoCo's RK4. With a push
 * (params[6] != 0) the external force of ctrlgym.envs.disturbances.Push is
 * written into xfrc_applied before the acceleration stage of every physics
 * step, as the numpy path does after the control law. Only MuJoCo's
 * public C API is used, on the mjModel/mjData that the Python bindings own
 * (passed as their addresses). Tested against the numpy path.
 */
#include <math.h>
#include <mujoco/mujoco.h>

static double singular_damping(double w, double w0, double dmax) {
  if (w >= w0) return 0.0;
  return dmax * (1.0 - (w / w0) * (w / w0));
}

/* The push of ctrlgym.envs.disturbances.Push.apply, for the physics step
 * starting now: xfrc_applied[body] = 0, and while start <= t < start +
 * duration the force F at the point p = xpos + offset * (the body's x axis),
 * i.e. F at the COM plus the moment (p - xipos) x F.
 * push: body, offset [m], F (3) [N], start, duration [s]. */
static void apply_push(const mjModel* m, mjData* d, const double* push) {
  const int b = (int)push[0];
  const double offset = push[1], *F = push + 2, start = push[5], duration = push[6];
  double* x = d->xfrc_applied + 6 * b;
  for (int i = 0; i < 6; i++) x[i] = 0.0;
  const double t = d->time;
  if (!(start <= t && t < start + duration)) return;
  double r[3];
  for (int i = 0; i < 3; i++) {
    const double p = d->xpos[3 * b + i] + d->xmat[9 * b + 3 * i] * offset;
    r[i] = p - d->xipos[3 * b + i];
  }
  x[0] = F[0];
  x[1] = F[1];
  x[2] = F[2];
  x[3] = r[1] * F[2] - r[2] * F[1];
  x[4] = r[2] * F[0] - r[0] * F[2];
  x[5] = r[0] * F[1] - r[1] * F[0];
}

/* The largest a in [0, 1] with |rest_i + a t_i| <= lim_i for every i, for
 * a rest that fits (ctrlgym.envs.arm.saturation.level_scale). */
static double level_scale(int n, const double* L0, const double* L1, const double* t,
                          const double* lim) {
  double a = 1.0;
  for (int i = 0; i < n; i++) {
    const double r = L1 ? L0[i] + L1[i] : L0[i];
    if (t[i] > 0.0) {
      const double b = (lim[i] - r) / t[i];
      a = b < a ? b : a;
    } else if (t[i] < 0.0) {
      const double b = (-lim[i] - r) / t[i];
      a = b < a ? b : a;
    }
  }
  return a > 0.0 ? a : 0.0;
}

static double clip(double x, double l) {
  const double y = x > -l ? x : -l;
  return y < l ? y : l;
}

/* Prioritised saturation of the three levels hold (L0), acceleration (L1)
 * and null (L2) against lim (ctrlgym.envs.arm.saturation.saturate): tau_null's
 * level is scaled first, then the task acceleration; the hold torque is
 * clipped only if it alone exceeds the limit. rec: [min acceleration
 * factor, min null factor, clipped] of the action so far. */
static void saturate_levels(int n, const double* L0, const double* L1, const double* L2,
                            const double* lim, double* out, double* rec) {
  int fits = 1;
  for (int i = 0; i < n; i++)
    if (!(fabs(L0[i] + L1[i]) <= lim[i])) fits = 0;
  if (fits) {
    const double a = level_scale(n, L0, L1, L2, lim);
    for (int i = 0; i < n; i++) out[i] = clip((L0[i] + L1[i]) + a * L2[i], lim[i]);
    if (a < rec[1]) rec[1] = a;
    return;
  }
  rec[1] = 0.0;
  fits = 1;
  for (int i = 0; i < n; i++)
    if (!(fabs(L0[i]) <= lim[i])) fits = 0;
  if (fits) {
    const double a = level_scale(n, L0, NULL, L1, lim);
    for (int i = 0; i < n; i++) out[i] = clip(L0[i] + a * L1[i], lim[i]);
    if (a < rec[0]) rec[0] = a;
    return;
  }
  rec[0] = 0.0;
  rec[2] = 1.0;
  for (int i = 0; i < n; i++) out[i] = clip(L0[i], lim[i]);
}

static int exceeds(int n, const double* tau, const double* lim) {
  for (int i = 0; i < n; i++)
    if (fabs(tau[i]) > lim[i]) return 1;
  return 0;
}

/* ---- joint position and speed limits: SNS (ctrlgym.envs.arm.joint_limits) ----
 * The same algorithm as joint_limits.sns_torque for the single task (r = 1):
 * levels hold (with the joint tasks above task 1), acceleration, null (with
 * the joint tasks above it); docs/theory.md (51d)-(51h). Tested against the
 * numpy path to 1e-9. */
#define SNS_RANK_RTOL 1e-9 /* hierarchy.RANK_RTOL */
#define SNS_RANK_ATOL 1e-9 /* joint_limits.RANK_ATOL */
#define SNS_TASK_RTOL 1e-7 /* joint_limits.TASK_RTOL */
#define SNS_BOX_RTOL 1e-9  /* joint_limits.BOX_RTOL */
#define SNS_MAXN 16

/* Eigenvalues w and eigenvectors (columns of V, row-major) of the symmetric
 * n x n A (overwritten), by cyclic Jacobi rotations. */
static void sym_eig(int n, double* A, double* w, double* V) {
  for (int i = 0; i < n * n; i++) V[i] = 0.0;
  for (int i = 0; i < n; i++) V[i * n + i] = 1.0;
  for (int sweep = 0; sweep < 100; sweep++) {
    double off = 0.0, diag = 0.0;
    for (int i = 0; i < n; i++) {
      diag += A[i * n + i] * A[i * n + i];
      for (int j = i + 1; j < n; j++) off += A[i * n + j] * A[i * n + j];
    }
    if (off <= 1e-36 * diag || off == 0.0) break;
    for (int p = 0; p < n; p++)
      for (int q = p + 1; q < n; q++) {
        const double apq = A[p * n + q];
        if (apq == 0.0) continue;
        const double theta = (A[q * n + q] - A[p * n + p]) / (2.0 * apq);
        const double t = (theta >= 0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1.0));
        const double c = 1.0 / sqrt(t * t + 1.0), s = t * c;
        for (int k = 0; k < n; k++) { /* columns p, q */
          const double akp = A[k * n + p], akq = A[k * n + q];
          A[k * n + p] = c * akp - s * akq;
          A[k * n + q] = s * akp + c * akq;
        }
        for (int k = 0; k < n; k++) { /* rows p, q */
          const double apk = A[p * n + k], aqk = A[q * n + k];
          A[p * n + k] = c * apk - s * aqk;
          A[q * n + k] = s * apk + c * aqk;
        }
        for (int k = 0; k < n; k++) {
          const double vkp = V[k * n + p], vkq = V[k * n + q];
          V[k * n + p] = c * vkp - s * vkq;
          V[k * n + q] = s * vkp + c * vkq;
        }
      }
  }
  for (int i = 0; i < n; i++) w[i] = A[i * n + i];
}

/* The rank-truncated pseudo-inverse P of the symmetric m x m Phi
 * (hierarchy.regularised_inverse with sigma_min = 0). */
static void pinv_sym(int m, const double* Phi, double atol, double* P) {
  double A[SNS_MAXN * SNS_MAXN], w[SNS_MAXN], V[SNS_MAXN * SNS_MAXN];
  for (int i = 0; i < m; i++)
    for (int j = 0; j < m; j++) A[i * m + j] = 0.5 * (Phi[i * m + j] + Phi[j * m + i]);
  sym_eig(m, A, w, V);
  double smax = -INFINITY;
  for (int i = 0; i < m; i++) smax = w[i] > smax ? w[i] : smax;
  double tol = SNS_RANK_RTOL * (smax > 1e-300 ? smax : 1e-300);
  tol = tol > atol ? tol : atol;
  for (int i = 0; i < m * m; i++) P[i] = 0.0;
  for (int k = 0; k < m; k++) {
    if (!(w[k] > tol)) continue;
    const double g = 1.0 / w[k];
    for (int i = 0; i < m; i++)
      for (int j = 0; j < m; j++) P[i * m + j] += V[i * m + k] * g * V[j * m + k];
  }
}

/* The SNS problem of one physics step: M^-1, h, task 1 (rows J, drift, u),
 * tau_null, the joint tasks per level and the levels they give. */
typedef struct {
  int n, mdim;
  const double *Minv, *h, *J, *drift, *u, *tn;
  double atol;
  int nj[2], joints[2][SNS_MAXN];
  double bounds[2][SNS_MAXN];
  double L[3][SNS_MAXN]; /* hold (+ joint tasks above task 1), acceleration, null */
} SNS;

/* One stack entry of hierarchy.prioritized_torque (sigma 0): rows E (m x n),
 * drift d, u; updates total and N; writes its torque into tau (and, for task
 * 1, the acceleration part J_r^T Pinv u into acc). */
static void stack_entry(const SNS* P, int m, const double* E, const double* d, const double* u,
                        double* N, double* total, double* tau, double* acc) {
  const int n = P->n;
  double Jr[SNS_MAXN * SNS_MAXN], MJ[SNS_MAXN * SNS_MAXN], Phi[SNS_MAXN * SNS_MAXN];
  double Pi[SNS_MAXN * SNS_MAXN], r[SNS_MAXN], F[SNS_MAXN], mh[SNS_MAXN];
  for (int i = 0; i < m; i++)
    for (int j = 0; j < n; j++) {
      double v = 0.0;
      for (int k = 0; k < n; k++) v += E[i * n + k] * N[k * n + j];
      Jr[i * n + j] = v;
    }
  for (int i = 0; i < n; i++) /* MJ = M^-1 Jr^T (n x m) */
    for (int j = 0; j < m; j++) {
      double v = 0.0;
      for (int k = 0; k < n; k++) v += P->Minv[i * n + k] * Jr[j * n + k];
      MJ[i * m + j] = v;
    }
  for (int i = 0; i < m; i++)
    for (int j = 0; j < m; j++) {
      double v = 0.0;
      for (int k = 0; k < n; k++) v += Jr[i * n + k] * MJ[k * m + j];
      Phi[i * m + j] = v;
    }
  pinv_sym(m, Phi, P->atol, Pi);
  for (int k = 0; k < n; k++) {
    double v = 0.0;
    for (int l = 0; l < n; l++) v += P->Minv[k * n + l] * (P->h[l] - total[l]);
    mh[k] = v;
  }
  for (int i = 0; i < m; i++) {
    double v = 0.0;
    for (int k = 0; k < n; k++) v += E[i * n + k] * mh[k];
    r[i] = u[i] - d[i] + v;
  }
  for (int i = 0; i < m; i++) {
    double v = 0.0;
    for (int j = 0; j < m; j++) v += Pi[i * m + j] * r[j];
    F[i] = v;
  }
  for (int j = 0; j < n; j++) {
    double v = 0.0;
    for (int i = 0; i < m; i++) v += Jr[i * n + j] * F[i];
    tau[j] += v;
    total[j] += v;
  }
  if (acc) {
    double Fu[SNS_MAXN];
    for (int i = 0; i < m; i++) {
      double v = 0.0;
      for (int j = 0; j < m; j++) v += Pi[i * m + j] * u[j];
      Fu[i] = v;
    }
    for (int j = 0; j < n; j++) {
      double v = 0.0;
      for (int i = 0; i < m; i++) v += Jr[i * n + j] * Fu[i];
      acc[j] = v;
    }
  }
  /* N -= (M^-1 Jr^T Pinv) Jr */
  double B[SNS_MAXN * SNS_MAXN];
  for (int i = 0; i < n; i++)
    for (int j = 0; j < m; j++) {
      double v = 0.0;
      for (int k = 0; k < m; k++) v += MJ[i * m + k] * Pi[k * m + j];
      B[i * m + j] = v;
    }
  for (int i = 0; i < n; i++)
    for (int j = 0; j < n; j++) {
      double v = 0.0;
      for (int k = 0; k < m; k++) v += B[i * m + k] * Jr[k * n + j];
      N[i * n + j] -= v;
    }
}

/* joint_limits._solve for r = 1: the levels of the current joint tasks. */
static void sns_solve(SNS* P) {
  const int n = P->n;
  double N[SNS_MAXN * SNS_MAXN], total[SNS_MAXN], acc[SNS_MAXN];
  double E[SNS_MAXN * SNS_MAXN], z[SNS_MAXN];
  for (int i = 0; i < n * n; i++) N[i] = 0.0;
  for (int i = 0; i < n; i++) {
    N[i * n + i] = 1.0;
    total[i] = 0.0;
    z[i] = 0.0;
    for (int k = 0; k < 3; k++) P->L[k][i] = 0.0;
  }
  for (int lvl = 0; lvl < 2; lvl++) {
    const int s = P->nj[lvl];
    double* out = lvl == 0 ? P->L[0] : P->L[2];
    if (s) {
      for (int i = 0; i < s * n; i++) E[i] = 0.0;
      for (int i = 0; i < s; i++) E[i * n + P->joints[lvl][i]] = 1.0;
      stack_entry(P, s, E, z, P->bounds[lvl], N, total, out, NULL);
    }
    if (lvl == 0) stack_entry(P, P->mdim, P->J, P->drift, P->u, N, total, P->L[0], acc);
  }
  for (int i = 0; i < n; i++) {
    P->L[0][i] -= acc[i];
    P->L[1][i] = acc[i];
    double v = 0.0; /* N^T tau_null */
    for (int k = 0; k < n; k++) v += N[k * n + i] * P->tn[k];
    P->L[2][i] += v;
  }
}

static void mat_vec(int n, const double* A, const double* x, const double* sub, double* y) {
  for (int i = 0; i < n; i++) {
    double v = 0.0;
    for (int k = 0; k < n; k++) v += A[i * n + k] * (sub ? x[k] - sub[k] : x[k]);
    y[i] = v;
  }
}

/* joint_limits.box_scale: one pass, -1 as soon as a rest entry is outside */
static double box_scale(int n, const double* rest, const double* lvl, const double* lo,
                        const double* hi) {
  double a = 1.0;
  for (int i = 0; i < n; i++) {
    const double l = lo[i] - SNS_BOX_RTOL * (1.0 + fabs(lo[i]));
    const double u = hi[i] + SNS_BOX_RTOL * (1.0 + fabs(hi[i]));
    if (!(rest[i] >= l && rest[i] <= u)) return -1.0;
    if (lvl[i] > 0.0) {
      const double b = (u - rest[i]) / lvl[i];
      a = b < a ? b : a;
    } else if (lvl[i] < 0.0) {
      const double b = (l - rest[i]) / lvl[i];
      a = b < a ? b : a;
    }
  }
  return a > 0.0 ? a : 0.0;
}

/* joint_limits.torque_scale: 1 for a rest already past the limit. */
static double torque_scale(int n, const double* rest, const double* lvl, const double* lim) {
  for (int i = 0; i < n; i++)
    if (!(fabs(rest[i]) <= lim[i] * (1.0 + SNS_BOX_RTOL))) return 1.0;
  return level_scale(n, rest, NULL, lvl, lim);
}

/* joint_limits.sns_torque for r = 1 (lim: the torque limit or NULL). scales: the factors of the
 * acceleration and null levels; returns the scaled level (-1: none);
 * *violated as SNSResult.box_violated; saturated[j] set for fixed joints. */
static int sns_torque(SNS* P, const double* lo, const double* hi, const double* lim,
                      double* scales, int* violated, unsigned char* saturated) {
  const int n = P->n, md = P->mdim;
  unsigned char taken[SNS_MAXN] = {0};
  int scaled = -1;
  *violated = 0;
  scales[0] = scales[1] = 1.0;
  sns_solve(P);
  for (int k = 0; k < 2; k++) {
    SNS best;
    double best_a = -INFINITY, goal[2];
    int have_best = 0, have_goal = 0;
    unsigned char skip[SNS_MAXN];
    for (int i = 0; i < n; i++) skip[i] = taken[i];
    for (;;) {
      double rest[SNS_MAXN], a_rest[SNS_MAXN], a_lvl[SNS_MAXN], a[SNS_MAXN], all[SNS_MAXN];
      double a_all[SNS_MAXN];
      for (int i = 0; i < n; i++) {
        rest[i] = k == 0 ? 0.0 + P->L[0][i] : 0.0 + P->L[0][i] + P->L[1][i];
        all[i] = P->L[0][i] + P->L[1][i] + P->L[2][i];
      }
      mat_vec(n, P->Minv, rest, P->h, a_rest);
      mat_vec(n, P->Minv, P->L[k + 1], NULL, a_lvl);
      mat_vec(n, P->Minv, all, P->h, a_all);
      for (int i = 0; i < n; i++) a[i] = a_rest[i] + a_lvl[i];
      double got[2];
      for (int r = 0; r < md; r++) {
        double v = 0.0;
        for (int i = 0; i < n; i++) v += P->J[r * n + i] * a_all[i];
        got[r] = v;
      }
      if (!have_goal) {
        for (int r = 0; r < md; r++) goal[r] = got[r];
        have_goal = 1;
      }
      int close = 1;
      for (int r = 0; r < md; r++)
        if (!(fabs(got[r] - goal[r]) <= SNS_TASK_RTOL + SNS_TASK_RTOL * fabs(goal[r]))) close = 0;
      if (!close) {
        P->nj[k]--;
        sns_solve(P);
        continue;
      }
      double alpha = box_scale(n, a_rest, a_lvl, lo, hi);
      if (lim) {
        const double at = torque_scale(n, rest, P->L[k + 1], lim);
        alpha = at < alpha ? at : alpha;
      }
      if (!have_best || alpha > best_a) {
        best = *P;
        best_a = alpha;
        have_best = 1;
      }
      if (alpha >= 1.0) break;
      int j = -1;
      double worst = -INFINITY;
      for (int i = 0; i < n; i++) {
        if (skip[i]) continue;
        const double o = a[i] - hi[i] > lo[i] - a[i] ? a[i] - hi[i] : lo[i] - a[i];
        if (o > worst) {
          worst = o;
          j = i;
        }
      }
      if (j < 0 || !(worst > 0.0)) break;
      P->joints[k][P->nj[k]] = j;
      P->bounds[k][P->nj[k]] = a[j] > hi[j] ? hi[j] : lo[j];
      P->nj[k]++;
      skip[j] = 1;
      sns_solve(P);
    }
    *P = best;
    for (int i = 0; i < n; i++) taken[i] = 0;
    for (int l = 0; l <= k; l++)
      for (int i = 0; i < P->nj[l]; i++) taken[P->joints[l][i]] = 1;
    if (best_a < 1.0) {
      *violated = best_a < 0.0;
      scales[k] = best_a > 0.0 ? best_a : 0.0;
      if (k == 0) scales[1] = 0.0;
      scaled = k;
      break;
    }
  }
  for (int i = 0; i < n; i++) saturated[i] = taken[i];
  return scaled;
}

/* joint_limits.braking_acceleration and acceleration_box. lim: the torque
 * limit (NULL: none); jl: [dt, position flag, low (n), high (n), speed flag,
 * speed (n)]. */
static void sns_box(int n, const double* q, const double* qd, const double* M, const double* h,
                    const double* lim, const double* jl, double* lo, double* hi) {
  const double dt = jl[0];
  const double *low = jl[1] != 0.0 ? jl + 2 : NULL, *high = jl + 2 + n;
  const double* speed = jl[2 + 2 * n] != 0.0 ? jl + 3 + 2 * n : NULL;
  double A = INFINITY;
  if (lim) {
    double slack = INFINITY, rows = 0.0;
    for (int j = 0; j < n; j++) {
      double s = lim[j] - fabs(h[j]);
      s = s > 0.0 ? s : 0.0;
      slack = s < slack ? s : slack;
      double r = 0.0;
      for (int i = 0; i < n; i++) r += fabs(M[j * n + i]);
      rows = r > rows ? r : rows;
    }
    A = slack / rows;
  }
  for (int j = 0; j < n; j++) {
    double vlo = -INFINITY, vhi = INFINITY, l = -INFINITY, u = INFINITY;
    if (speed) {
      vlo = -speed[j];
      vhi = speed[j];
    }
    if (low) {
      if (isfinite(A)) {
        const double up = high[j] - q[j] > 0.0 ? high[j] - q[j] : 0.0;
        const double dn = q[j] - low[j] > 0.0 ? q[j] - low[j] : 0.0;
        const double b = sqrt(2.0 * A * up), c = -sqrt(2.0 * A * dn);
        vhi = b < vhi ? b : vhi;
        vlo = c > vlo ? c : vlo;
      }
      l = 2.0 * (low[j] - q[j] - qd[j] * dt) / (dt * dt);
      u = 2.0 * (high[j] - q[j] - qd[j] * dt) / (dt * dt);
    }
    const double sl = (vlo - qd[j]) / dt, su = (vhi - qd[j]) / dt;
    l = sl > l ? sl : l;
    u = su < u ? su : u;
    if (l > u) l = u = 0.5 * (l + u);
    lo[j] = l;
    hi[j] = u;
  }
}

/* The joint limits on the torque just written into out (r = 1). Returns 1
 * and writes the SNS levels (scaled, then through saturate_levels if the
 * torque limit binds) if the accelerations leave the box, else 0. srec:
 * [scaled level (min over the action, -1 none), violated, acceleration
 * factor, null factor, saturated joints (n)]. */
static int sns_apply(const mjModel* m, mjData* d, int mdim, const double* J, const double* drift,
                     const double* u, const double* tn, const double* lim, const double* jl,
                     double* out, double* rec, double* srec) {
  const int n = m->nv;
  double M[SNS_MAXN * SNS_MAXN], Minv[SNS_MAXN * SNS_MAXN], I[SNS_MAXN * SNS_MAXN];
  double lo[SNS_MAXN], hi[SNS_MAXN], a[SNS_MAXN];
  const double* h = d->qfrc_bias;
  mj_fullM(m, d, M);
  for (int i = 0; i < n * n; i++) I[i] = 0.0;
  for (int i = 0; i < n; i++) I[i * n + i] = 1.0;
  mj_solveM(m, d, Minv, I, n);
  sns_box(n, d->qpos, d->qvel, M, h, lim, jl, lo, hi);
  mat_vec(n, Minv, out, h, a);
  int in = 1;
  for (int i = 0; i < n; i++)
    if (!(a[i] >= lo[i] && a[i] <= hi[i])) in = 0;
  if (in && !(lim && exceeds(n, out, lim))) return 0;
  SNS P = {0};
  P.n = n;
  P.mdim = mdim;
  P.Minv = Minv;
  P.h = h;
  P.J = J;
  P.drift = drift;
  P.u = u;
  P.tn = tn;
  {
    /* joint_limits._solve's rank floor: RANK_ATOL ||M^-1||_2 max ||row||^2 */
    double A[SNS_MAXN * SNS_MAXN], w[SNS_MAXN], V[SNS_MAXN * SNS_MAXN], big = 0.0, rows = 1.0;
    for (int i = 0; i < n * n; i++) A[i] = Minv[i];
    sym_eig(n, A, w, V);
    for (int i = 0; i < n; i++) big = fabs(w[i]) > big ? fabs(w[i]) : big;
    for (int r = 0; r < mdim; r++) {
      double v = 0.0;
      for (int i = 0; i < n; i++) v += J[r * n + i] * J[r * n + i];
      rows = v > rows ? v : rows;
    }
    P.atol = SNS_RANK_ATOL * big * rows;
  }
  double scales[2];
  int violated;
  unsigned char sat[SNS_MAXN];
  const int scaled = sns_torque(&P, lo, hi, lim, scales, &violated, sat);
  if (scaled >= 0 && (srec[0] < 0.0 || scaled < srec[0])) srec[0] = scaled;
  if (violated) srec[1] = 1.0;
  for (int k = 0; k < 2; k++)
    if (scales[k] < srec[2 + k]) srec[2 + k] = scales[k];
  for (int i = 0; i < n; i++)
    if (sat[i]) srec[4 + i] = 1.0;
  double L1[SNS_MAXN], L2[SNS_MAXN];
  for (int i = 0; i < n; i++) {
    L1[i] = scales[0] * P.L[1][i];
    L2[i] = scales[1] * P.L[2][i];
    out[i] = P.L[0][i] + L1[i] + L2[i];
  }
  if (lim && exceeds(n, out, lim)) saturate_levels(n, P.L[0], L1, L2, lim, out, rec);
  return 1;
}

/* params: kp [1/s^2], kd [1/s], x_target, y_target [m], w0, damping_max,
 * push flag (0: none), then the push (apply_push; 7 entries), u_max [m/s^2]
 * (inf: none), the torque-limit flag (0: none), then the limit per joint
 * [N m] (nv entries), the joint-limit flag (0: none), then sns_box's jl
 * (sim_dt, position flag, low, high, speed flag, speed; 3 + 3 nv entries).
 * work: at least 8 * nv + 3 + 4 + nv doubles (ctrlgym.envs.compiled.arm_work_size):
 * after the scratch, the saturation record of the call (saturate_levels),
 * then the joint-limit record (sns_apply's srec).
 * Returns the manipulability of the last step. */
double ctrlgym_arm_steps(const mjModel* m, mjData* d, int nsteps, int site, int mdim,
                         const double* params, const double* tau_null, double* work) {
  const int nv = m->nv, body = m->site_bodyid[site];
  const double kp = params[0], kd = params[1], w0 = params[4], dmax = params[5];
  double* jacp = work;        /* 3 x nv */
  double* jdot = work + 3 * nv; /* 3 x nv */
  double* AT = work + 6 * nv;   /* mdim x nv: rows of (M^-1 J^T)^T */
  double* rec = work + 8 * nv;  /* the saturation record */
  const double u_max = params[14];
  const double* lim = params[15] != 0.0 ? params + 16 : NULL;
  const double* jl = params[16 + nv] != 0.0 ? params + 17 + nv : NULL;
  double* srec = work + 8 * nv + 3; /* the joint-limit record */
  /* the saturation's three levels reuse the J_dot rows (no longer needed then) */
  double *L0 = jdot, *L1 = jdot + nv, *L2 = jdot + 2 * nv;
  rec[0] = 1.0;
  rec[1] = 1.0;
  rec[2] = 0.0;
  srec[0] = -1.0;
  srec[1] = 0.0;
  srec[2] = srec[3] = 1.0;
  for (int i = 0; i < nv; i++) srec[4 + i] = 0.0;
  double w = 0.0;
  for (int k = 0; k < nsteps; k++) {
    mj_fwdPosition(m, d);
    mj_fwdVelocity(m, d);
    const double* x = d->site_xpos + 3 * site;
    mj_jacSite(m, d, jacp, NULL, site);
    mj_jacDot(m, d, jdot, NULL, x, body);
    mj_solveM(m, d, AT, jacp, mdim);
    const double* qv = d->qvel;
    const double* h = d->qfrc_bias;
    double* out = d->qfrc_applied;
    if (mdim == 1) {
      double x_dot = 0, jj = 0, jdot_qdot = 0, ahmt = 0, aj = 0;
      for (int i = 0; i < nv; i++) {
        x_dot += jacp[i] * qv[i];
        jj += jacp[i] * jacp[i];
        jdot_qdot += jdot[i] * qv[i];
        ahmt += AT[i] * (h[i] - tau_null[i]);
        aj += AT[i] * jacp[i];
      }
      w = sqrt(jj);
      double lam2 = singular_damping(w, w0, dmax);
      double u = kp * (params[2] - x[0]) - kd * x_dot;
      if (u_max < INFINITY) {
        u = u < u_max ? u : u_max;
        u = u > -u_max ? u : -u_max;
      }
      double s = (u - jdot_qdot + ahmt) / (aj + lam2);
      for (int i = 0; i < nv; i++) out[i] = jacp[i] * s + tau_null[i];
      if (jl && sns_apply(m, d, 1, jacp, &jdot_qdot, &u, tau_null, lim, jl, out, rec, srec)) {
        /* the joint limits bound: SNS wrote out */
      } else if (lim && exceeds(nv, out, lim)) {
        double ah = 0, atn = 0;
        for (int i = 0; i < nv; i++) {
          ah += AT[i] * h[i];
          atn += AT[i] * tau_null[i];
        }
        const double D = aj + lam2;
        const double s_hold = (ah - jdot_qdot) / D, s_acc = u / D, s_null = -atn / D;
        for (int i = 0; i < nv; i++) {
          L0[i] = jacp[i] * s_hold;
          L1[i] = jacp[i] * s_acc;
          L2[i] = tau_null[i] + jacp[i] * s_null;
        }
        saturate_levels(nv, L0, L1, L2, lim, out, rec);
      }
    } else { /* mdim == 2 */
      const double* j0 = jacp;
      const double* j1 = jacp + nv;
      double g00 = 0, g01 = 0, g10 = 0, g11 = 0, jj00 = 0, jj01 = 0, jj11 = 0;
      double x_dot0 = 0, x_dot1 = 0, r0 = 0, r1 = 0;
      for (int i = 0; i < nv; i++) {
        double hm = h[i] - tau_null[i];
        jj00 += j0[i] * j0[i];
        jj01 += j0[i] * j1[i];
        jj11 += j1[i] * j1[i];
        g00 += AT[i] * j0[i];
        g01 += AT[i] * j1[i];
        g10 += AT[nv + i] * j0[i];
        g11 += AT[nv + i] * j1[i];
        x_dot0 += j0[i] * qv[i];
        x_dot1 += j1[i] * qv[i];
        r0 += AT[i] * hm - jdot[i] * qv[i];
        r1 += AT[nv + i] * hm - jdot[nv + i] * qv[i];
      }
      double det = jj00 * jj11 - jj01 * jj01;
      w = sqrt(det > 0 ? det : 0.0);
      double lam2 = singular_damping(w, w0, dmax);
      g00 += lam2;
      g11 += lam2;
      double u0 = kp * (params[2] - x[0]) - kd * x_dot0;
      double u1 = kp * (params[3] - x[1]) - kd * x_dot1;
      const double un = sqrt(u0 * u0 + u1 * u1);
      if (un > u_max) {
        u0 *= u_max / un;
        u1 *= u_max / un;
      }
      r0 += u0;
      r1 += u1;
      double gd = g00 * g11 - g01 * g10;
      double s0 = (g11 * r0 - g01 * r1) / gd;
      double s1 = (g00 * r1 - g10 * r0) / gd;
      for (int i = 0; i < nv; i++) out[i] = j0[i] * s0 + j1[i] * s1 + tau_null[i];
      int limited = 0;
      if (jl) {
        double drift[2] = {0.0, 0.0}, uu[2] = {u0, u1};
        for (int i = 0; i < nv; i++) {
          drift[0] += jdot[i] * qv[i];
          drift[1] += jdot[nv + i] * qv[i];
        }
        limited = sns_apply(m, d, 2, jacp, drift, uu, tau_null, lim, jl, out, rec, srec);
      }
      if (!limited && lim && exceeds(nv, out, lim)) {
        /* r = hold + u + null: split the right-hand side by level */
        double h0 = 0, h1 = 0, n0 = 0, n1 = 0;
        for (int i = 0; i < nv; i++) {
          h0 += AT[i] * h[i] - jdot[i] * qv[i];
          h1 += AT[nv + i] * h[i] - jdot[nv + i] * qv[i];
          n0 -= AT[i] * tau_null[i];
          n1 -= AT[nv + i] * tau_null[i];
        }
        const double sh0 = (g11 * h0 - g01 * h1) / gd, sh1 = (g00 * h1 - g10 * h0) / gd;
        const double sa0 = (g11 * u0 - g01 * u1) / gd, sa1 = (g00 * u1 - g10 * u0) / gd;
        const double sn0 = (g11 * n0 - g01 * n1) / gd, sn1 = (g00 * n1 - g10 * n0) / gd;
        for (int i = 0; i < nv; i++) { /* J_dot rows are read above, then overwritten */
          L0[i] = j0[i] * sh0 + j1[i] * sh1;
          L1[i] = j0[i] * sa0 + j1[i] * sa1;
          L2[i] = tau_null[i] + (j0[i] * sn0 + j1[i] * sn1);
        }
        saturate_levels(nv, L0, L1, L2, lim, out, rec);
      }
    }
    if (params[6] != 0.0) apply_push(m, d, params + 7);
    mj_forwardSkip(m, d, mjSTAGE_VEL, 0);
    mj_RungeKutta(m, d, 4);
  }
  return w;
}
