/* Compiled inner loop of ctrlgym/RedundantArm-v0 (backend="compiled").
 *
 * The same physics step as ctrlgym.envs.task_space.physics_step, repeated
 * nsteps times without returning to Python: MuJoCo's position and velocity
 * stages, the task-space inverse-dynamics law (Khatib 1987; docs/theory.md
 * (14) with the damped Lambda of (17))
 *
 *     tau = tau_null + J^T Lambda (u - Jdot qdot + A^T (h - tau_null)),
 *     A = M^-1 J^T,  Lambda = (J A + lambda^2 I)^-1,
 *
 * the acceleration stage with that torque, and MuJoCo's RK4. With a push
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
 * a rest that fits (ctrlgym.envs.saturation.level_scale). */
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
 * and null (L2) against lim (ctrlgym.envs.saturation.saturate): tau_null's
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

/* params: kp [1/s^2], kd [1/s], x_target, y_target [m], w0, damping_max,
 * push flag (0: none), then the push (apply_push; 7 entries), u_max [m/s^2]
 * (inf: none), the torque-limit flag (0: none), then the limit per joint
 * [N m] (nv entries).
 * work: at least 8 * nv + 3 doubles (ctrlgym.envs.compiled.arm_work_size);
 * its last 3 are the saturation record of the call (saturate_levels).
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
  /* the saturation's three levels reuse the J_dot rows (no longer needed then) */
  double *L0 = jdot, *L1 = jdot + nv, *L2 = jdot + 2 * nv;
  rec[0] = 1.0;
  rec[1] = 1.0;
  rec[2] = 0.0;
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
      if (lim && exceeds(nv, out, lim)) {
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
      if (lim && exceeds(nv, out, lim)) {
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
