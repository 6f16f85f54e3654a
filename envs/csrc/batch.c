/* One action of N MuJoCo worlds of one model, in one call (ctrlgym.envs.vector.base).
 *
 * For every world i (an mjData of the same mjModel) this does what one
 * ctrlgym env.step does around its physics, without returning to Python:
 *
 *   1. save the state and inputs the env restores on divergence (time, qpos,
 *      qvel, act, ctrl, qfrc_applied, xfrc_applied) and clear MuJoCo's
 *      instability counters (mjWARN_BADQPOS/QVEL/QACC/CTRL);
 *   2. write the world's action: ctrl (plain and coulomb kinds), the held
 *      xfrc_applied row of one body (wind), or tau_null (arm kind);
 *   3. run the action's nsteps physics steps:
 *        KIND_PLAIN    mj_step;
 *        KIND_COULOMB  qfrc_applied[dof_j] = -c_j tanh(qvel[dof_j] / v_s), then
 *                      mj_step (the flexible-joint env's smoothed friction);
 *        KIND_ARM      the task-space inverse-dynamics step of arm_loop.c;
 *   4. divergence: a non-finite qpos, |qvel| > max_qvel (or NaN) or any of
 *      those warnings -> restore the saved state, zero qacc and
 *      qacc_warmstart, mj_forward (the env's _restore_state); otherwise bring
 *      the derived quantities to the final state (mj_forward; the arm only
 *      needs the position and velocity stages);
 *   5. gather what the observation needs into one row of `out` (layout in
 *      ctrlgym/envs/vector/base.py, OutLayout).
 *
 * Worlds with active[i] == 0 are skipped. With nthread > 1 the worlds are
 * split over OpenMP threads (each world is independent; the model is read
 * only). Only MuJoCo's public C API is used.
 */
#include <math.h>
#include <string.h>
#include <mujoco/mujoco.h>

enum { KIND_PLAIN = 0, KIND_COULOMB = 1, KIND_ARM = 2 };

double ctrlgym_arm_steps(const mjModel* m, mjData* d, int nsteps, int site, int mdim,
                         const double* params, const double* tau_null, double* work);

static const int UNSTABLE[4] = {mjWARN_BADQPOS, mjWARN_BADQVEL, mjWARN_BADQACC, mjWARN_BADCTRL};

/* doubles of one saved state */
int ctrlgym_save_size(const mjModel* m) {
  return 1 + m->nq + m->nv + m->na + m->nu + m->nv + 6 * m->nbody;
}

/* doubles of one gathered row: time, qpos, qvel, act, actuator_force,
 * qfrc_applied, energy[2], contact flag, R of qpos[3:7] (9), xfrc flag (any
 * xfrc_applied entry nonzero), site_xpos (3), site Jacobian (3 x nv), M (nv x nv) */
int ctrlgym_out_size(const mjModel* m) {
  return 1 + m->nq + 2 * m->nv + m->na + m->nu + 2 + 1 + 9 + 1 + 3 + 3 * m->nv + m->nv * m->nv;
}

static void save(const mjModel* m, const mjData* d, double* s) {
  s[0] = d->time;
  s += 1;
  memcpy(s, d->qpos, sizeof(double) * m->nq); s += m->nq;
  memcpy(s, d->qvel, sizeof(double) * m->nv); s += m->nv;
  memcpy(s, d->act, sizeof(double) * m->na); s += m->na;
  memcpy(s, d->ctrl, sizeof(double) * m->nu); s += m->nu;
  memcpy(s, d->qfrc_applied, sizeof(double) * m->nv); s += m->nv;
  memcpy(s, d->xfrc_applied, sizeof(double) * 6 * m->nbody);
}

static void restore(const mjModel* m, mjData* d, const double* s) {
  d->time = s[0];
  s += 1;
  memcpy(d->qpos, s, sizeof(double) * m->nq); s += m->nq;
  memcpy(d->qvel, s, sizeof(double) * m->nv); s += m->nv;
  memcpy(d->act, s, sizeof(double) * m->na); s += m->na;
  memcpy(d->ctrl, s, sizeof(double) * m->nu); s += m->nu;
  memcpy(d->qfrc_applied, s, sizeof(double) * m->nv); s += m->nv;
  memcpy(d->xfrc_applied, s, sizeof(double) * 6 * m->nbody);
  memset(d->qacc, 0, sizeof(double) * m->nv);
  memset(d->qacc_warmstart, 0, sizeof(double) * m->nv);
  mj_forward(m, d);
}

static int state_ok(const mjModel* m, const mjData* d, double max_qvel) {
  for (int k = 0; k < 4; k++)
    if (d->warning[UNSTABLE[k]].number) return 0;
  for (int j = 0; j < m->nv; j++)
    if (!(fabs(d->qvel[j]) <= max_qvel)) return 0; /* NaN fails too */
  for (int j = 0; j < m->nq; j++)
    if (!isfinite(d->qpos[j])) return 0;
  return 1;
}

static void gather(const mjModel* m, const mjData* d, int kind, int site, int geom,
                   double* o) {
  const int nv = m->nv;
  *o++ = d->time;
  memcpy(o, d->qpos, sizeof(double) * m->nq); o += m->nq;
  memcpy(o, d->qvel, sizeof(double) * nv); o += nv;
  memcpy(o, d->act, sizeof(double) * m->na); o += m->na;
  memcpy(o, d->actuator_force, sizeof(double) * m->nu); o += m->nu;
  memcpy(o, d->qfrc_applied, sizeof(double) * nv); o += nv;
  o[0] = d->energy[0];
  o[1] = d->energy[1];
  o += 2;
  double hit = 0.0;
  if (geom >= 0)
    for (int c = 0; c < d->ncon; c++)
      if (d->contact[c].geom[0] == geom || d->contact[c].geom[1] == geom) hit = 1.0;
  *o++ = hit;
  if (m->nq >= 7 && m->jnt_type[0] == mjJNT_FREE)
    mju_quat2Mat(o, d->qpos + 3);
  else
    memset(o, 0, sizeof(double) * 9);
  o += 9;
  double pushed = 0.0;
  for (int j = 0; j < 6 * m->nbody; j++)
    if (d->xfrc_applied[j] != 0.0) pushed = 1.0;
  *o++ = pushed;
  if (kind == KIND_ARM) {
    memcpy(o, d->site_xpos + 3 * site, sizeof(double) * 3);
    mj_jacSite(m, d, o + 3, NULL, site);
    mj_fullM(m, d, o + 3 + 3 * nv);
  }
}

static void world_step(const mjModel* m, mjData* d, int nsteps, int kind, const double* u,
                       int nu_in, const double* xfrc, int xfrc_body, const double* params,
                       int site, int mdim, int geom, double max_qvel, double* s, double* work,
                       unsigned char* diverged, double* out) {
  save(m, d, s);
  for (int k = 0; k < 4; k++) d->warning[UNSTABLE[k]].number = 0;
  if (kind == KIND_ARM) {
    ctrlgym_arm_steps(m, d, nsteps, site, mdim, params, u, work);
  } else {
    memcpy(d->ctrl, u, sizeof(double) * nu_in);
    if (xfrc) memcpy(d->xfrc_applied + 6 * xfrc_body, xfrc, sizeof(double) * 6);
    if (kind == KIND_COULOMB) {
      /* params: [v_s, n, c_0..c_{n-1}, dof_0..dof_{n-1}] */
      const double v = params[0];
      const int n = (int)params[1];
      for (int k = 0; k < nsteps; k++) {
        for (int j = 0; j < n; j++) {
          const int dof = (int)params[2 + n + j];
          d->qfrc_applied[dof] = -params[2 + j] * tanh(d->qvel[dof] / v);
        }
        mj_step(m, d);
      }
    } else {
      for (int k = 0; k < nsteps; k++) mj_step(m, d);
    }
  }
  if (state_ok(m, d, max_qvel)) {
    *diverged = 0;
    if (kind == KIND_ARM) {
      mj_fwdPosition(m, d);
      mj_fwdVelocity(m, d);
    } else {
      mj_forward(m, d);
    }
  } else {
    *diverged = 1;
    restore(m, d, s);
  }
  gather(m, d, kind, site, geom, out);
}

/* u: nworld x nu_in (ctrl, or tau_null for the arm); xfrc: nworld x 6 or NULL;
 * save: nworld x ctrlgym_save_size; work: nworld x (9 nv + 7) (compiled.arm_work_size); out: nworld x
 * ctrlgym_out_size. */
void ctrlgym_batch_step(const mjModel* m, mjData** d, int nworld, int nthread, int nsteps,
                        int kind, const double* u, int nu_in, const double* xfrc, int xfrc_body,
                        const double* params, int site, int mdim, int geom, double max_qvel,
                        const unsigned char* active, double* save_buf, double* work,
                        unsigned char* diverged, double* out) {
  const int ss = ctrlgym_save_size(m), os = ctrlgym_out_size(m), ws = 8 * m->nv + 3 + 4 + m->nv;
#pragma omp parallel for schedule(static) num_threads(nthread) if (nthread > 1)
  for (int i = 0; i < nworld; i++) {
    if (!active[i]) continue;
    world_step(m, d[i], nsteps, kind, u + (size_t)i * nu_in, nu_in,
               xfrc ? xfrc + (size_t)6 * i : NULL, xfrc_body, params, site, mdim, geom,
               max_qvel, save_buf + (size_t)i * ss, work + (size_t)i * ws, diverged + i,
               out + (size_t)i * os);
  }
}

/* Gather the rows of worlds after a reset (no physics). */
void ctrlgym_batch_gather(const mjModel* m, mjData** d, int nworld, int kind, int site,
                          int geom, const unsigned char* active, double* out) {
  const int os = ctrlgym_out_size(m);
  for (int i = 0; i < nworld; i++)
    if (active[i]) gather(m, d[i], kind, site, geom, out + (size_t)i * os);
}
