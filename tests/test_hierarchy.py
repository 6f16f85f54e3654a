"""Prioritised task stacks (docs/theory.md (39)-(51); the `hierarchical` policy).

Stack of most tests: a 4-link planar arm (links 1 m, 1 kg) with 1. end-
effector (x, y), 2. elbow height (tip of link 2), 3. posture (J = I); see
``ctrlgym.baselines.experiments.hierarchy``.

Tolerances.
- Algebraic identities (priority J_k M^-1 tau_i = 0, block-diagonal inertia,
  projector recursion = augmented projector): backward-stable dense linear
  algebra on n = 4 matrices; errors <= c EPS kappa with kappa the product of
  the condition numbers of M and of the Phi_i involved (measured kappa < 1e4)
  and c = 64 as in tests/test_arm_dynamics.py; we check against
  64 EPS kappa (relative to the norms of the terms).
- Closed-loop priority (a): the controller is recomputed every physics step
  but its torque is held over the RK4 step (zero-order hold), while N_{i-1}
  changes with q inside the step, so a lower task leaks into a higher one by
  O(sim_dt |q_d| |tau_low|) in acceleration. Measured over 1 s at 1 kHz: the
  task-1 trajectory moves by <= 1.1e-4 m when task 2 or 3 is changed, and the
  deviation halves when sim_dt halves (first order, as a hold error must);
  the test bounds it by 5e-4 m and checks the first-order ratio 2 +- 0.3.
  The same change with (44) of docs/theory.md without N_i moves task 1 by 1.3e-2 m
  (checked > 5e-3 m).
"""

from __future__ import annotations

import json
import pickle
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from ctrlgym import controllers
from ctrlgym.baselines.experiments.hierarchy import ARM, push_experiment, run, stack
from ctrlgym.envs.arm import dynamics, hierarchy
from ctrlgym.envs.arm.redundant_arm import RedundantArmEnv
from ctrlgym.envs.arm.task_space import physics_step

ID = "ctrlgym/RedundantArm-v0"
EPS = np.finfo(float).eps
C_STABLE = 64.0


def _stack_env(**kw):
    return RedundantArmEnv(**ARM, task_stack=stack(), **kw)


# --- the default env is unchanged -----------------------------------------


def test_default_env_is_bit_identical_to_the_task_space_loop():
    """task_stack=None, push=None: the env's trajectory equals, bit for bit,
    the pre-existing code path (TaskSpaceController + physics_step)."""
    env = gym.make(ID).unwrapped
    ref = gym.make(ID).unwrapped
    assert env.stack_controller is None and env.push is None
    env.reset(seed=3)
    ref.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(30):
        a = rng.uniform(-10, 10, 2)
        env.step(a)
        for _ in range(ref.n_substeps):
            physics_step(ref.model, ref.data, ref._ctrl, a)
        np.testing.assert_array_equal(env.data.qpos, ref.data.qpos)
        np.testing.assert_array_equal(env.data.qvel, ref.data.qvel)
    assert env.observation_space.shape == (7,)
    assert set(env.obs_slices) == {"q", "q_dot", "task_error", "task_dot", "null_dot"}


# --- keyword validation -----------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"task_stack": []}, "at least one task"),
        ({"task_stack": "posture"}, "sequence of task dicts"),
        ({"task_stack": [{"kind": "orientation"}]}, r"task_stack\[0\]: kind"),
        ({"task_stack": [{"kind": "posture"}, 3]}, r"task_stack\[1\] must be a dict"),
        ({"task_stack": [{"kind": "position", "body": "link9", "target": (1, 1)}]}, r"\[0\]: body"),
        ({"task_stack": [{"kind": "position", "axes": "z", "target": (1,)}]}, r"\[0\]: axes"),
        ({"task_stack": [{"kind": "position", "axes": "xy", "target": (1,)}]}, r"\[0\]: target"),
        (
            {"task_stack": [{"kind": "position", "axes": "xy"}]},
            r"\[0\]: a position task needs a target",
        ),
        ({"task_stack": [{"kind": "position", "target": (9, 9)}]}, "outside the point's reach"),
        ({"task_stack": [{"kind": "posture", "kp": -1.0}]}, r"\[0\]: kp must be"),
        ({"task_stack": [{"kind": "posture", "target": (0, 0, 0)}]}, r"\[0\]: target must be 4"),
        ({"task_stack": [{"kind": "posture", "gain": 1.0}]}, r"unknown key\(s\) \['gain'\]"),
        (
            {"task_stack": [{"kind": "posture"}], "backend": "compiled"},
            "task_stack needs backend='numpy'",
        ),
        ({"push": {"force": (1, 0), "when": 1.0}}, r"push: unknown key\(s\) \['when'\]"),
        ({"push": {"start": 1.0}}, "push: needs a force"),
        ({"push": {"force": (1, 0), "duration": 0.0}}, "push: duration must be"),
        ({"push": {"force": (1, 0), "body": "base"}}, "push: body"),
        ({"push": (1, 0)}, "push must be a dict"),
    ],
)
def test_bad_keywords_raise_naming_the_entry(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RedundantArmEnv(n_links=4, link_lengths=1.0, **kwargs)


def test_stack_env_layout_and_checkers():
    env = _stack_env()
    obs, info = env.reset(seed=1)
    s = env.obs_slices
    assert obs.shape == env.observation_space.shape == (2 * 4 + 2 * 7 + 0,)
    assert s["null_dot"].stop - s["null_dot"].start == 0
    assert (s["task1_error"], s["task2_error"], s["task3_error"]) == (
        slice(8, 10),
        slice(10, 11),
        slice(11, 15),
    )
    p = hierarchy.task_point(env.model, env.data, env.task_stack[1])
    assert obs[s["task2_error"]][0] == pytest.approx(p[1] - 1.2, abs=1e-15)
    assert info["task_errors"].shape == (3,) and info["task_error"] == info["task_errors"][0]
    # a 2-task stack leaves n - 3 = 1 null coordinate
    env2 = RedundantArmEnv(**ARM, task_stack=stack()[:2])
    assert env2.observation_space.shape == (2 * 4 + 2 * 3 + 1,)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        for kw in (
            {"task_stack": stack()},
            {"task_stack": stack()[:2], "push": {"force": (0, 5)}},
            {"push": {"body": "link1", "force": (1, 2), "start": 0.0}},
        ):
            gym_check_env(gym.make(ID, **ARM, **kw).unwrapped, skip_render_check=True)
            sb3_check_env(gym.make(ID, **ARM, **kw), warn=False)
    clone = pickle.loads(pickle.dumps(env))
    a = np.array([1.0, -1.0, 0.5, 0.0])
    np.testing.assert_array_equal(env.step(a)[0], clone.step(a)[0])


# --- the push ---------------------------------------------------------------


def test_push_is_a_force_at_the_point():
    """xfrc_applied as set by Push acts as J_p^T F with J_p the Jacobian of
    the chosen point (force at the point, not at the COM)."""
    env = RedundantArmEnv(**ARM, push={"body": "link2", "offset": 0.7, "force": (3.0, -4.0)})
    m, d = env.model, env.data
    rng = np.random.default_rng(5)
    for _ in range(10):
        dynamics.set_state(m, d, rng.uniform(-np.pi, np.pi, 4), rng.normal(size=4))
        d.qfrc_applied[:] = 0.0
        d.xfrc_applied[:] = 0.0
        mujoco.mj_forward(m, d)
        a0 = d.qacc.copy()
        env.push.apply(m, d)
        mujoco.mj_forward(m, d)
        Mda = dynamics.mass_matrix(m, d) @ (d.qacc - a0)
        jac = np.zeros((3, 4))
        b = m.body("link2").id
        p = d.xpos[b] + d.xmat[b].reshape(3, 3)[:, 0] * 0.7
        mujoco.mj_jac(m, d, jac, None, p, b)
        expected = jac.T @ np.array([3.0, -4.0, 0.0])
        np.testing.assert_allclose(Mda, expected, rtol=0, atol=1e-11 * np.abs(expected).max())
        # failing variant: the force at the COM (no moment) is a different torque
        jc = np.zeros((3, 4))
        mujoco.mj_jac(m, d, jc, None, d.xipos[b], b)
        assert np.abs(jc.T @ np.array([3.0, -4.0, 0.0]) - expected).max() > 0.1


def test_push_is_applied_only_in_its_window():
    kw = dict(**ARM, task_stack=stack(), action_dt=0.001)
    env = RedundantArmEnv(
        **kw, push={"body": "link2", "force": (0.0, 30.0), "start": 0.0505, "duration": 0.02}
    )
    ref = RedundantArmEnv(**kw)
    opts = {"q": np.array([0.3, 0.5, -0.4, 0.2]), "q_dot": np.zeros(4)}
    env.reset(seed=0, options=opts)
    ref.reset(seed=0, options=opts)
    active = []
    for k in range(100):
        o, *_, info = env.step(np.zeros(4))
        o_ref, *_ = ref.step(np.zeros(4))
        active.append(info["push_active"])
        if k < 51:  # steps 0..50 start before 0.0505 s: untouched, bit for bit
            np.testing.assert_array_equal(o, o_ref)
    # steps starting at t = 0.051 .. 0.070 s (indices 51..70) carry the push
    assert [k for k, a in enumerate(active) if a] == list(range(51, 71))
    assert np.abs(o - o_ref).max() > 1e-3
    assert not np.any(env.data.xfrc_applied)


# --- (a) strict priority ----------------------------------------------------


class _NoProjector(hierarchy.StackController):
    """Failing variant: docs/theory.md (44) without N_i (tau_i = J_i^T F_i)."""

    def apply(self, tau_null):
        m, d = self.model, self.data
        r = hierarchy.stack_torque(m, d, self.tasks, None, self.sigma_min)
        terms = hierarchy.stack_terms(m, d, self.tasks)
        tau = r["taus"][0] + sum(t[1].T @ F for t, F in zip(terms[1:], r["forces"][1:]))
        d.qfrc_applied[:] = tau


def _run_env(task_stack, seconds, sim_dt=0.001, controller=None):
    env = RedundantArmEnv(
        **ARM, task_stack=task_stack, sim_dt=sim_dt, action_dt=0.01, episode_seconds=seconds
    )
    if controller is not None:
        env.stack_controller = controller(env.model, env.data, env.task_stack)
    obs, _ = env.reset(seed=0, options={"q": np.array([0.3, 0.5, -0.4, 0.2]), "q_dot": np.zeros(4)})
    rows = [obs]
    for _ in range(int(round(seconds / 0.01))):
        rows.append(env.step(np.zeros(4))[0])
    o = np.array(rows)
    return {i: o[:, env.obs_slices[f"task{i}_error"]] for i in (1, 2, 3)}


def _posture_changed():
    st = stack()
    st[2] = dict(st[2], kp=100.0, kd=20.0, target=(0.5, 0.5, 0.5, 0.5))
    return st


@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_a_lower_tasks_do_not_move_higher_tasks_to_integration_error():
    devs = {}
    for dt in (0.001, 0.0005):
        base = _run_env(stack(), 1.0, dt)
        elbow = _run_env(stack(elbow_y=1.0, elbow_kp=400.0, elbow_kd=40.0), 1.0, dt)
        post = _run_env(_posture_changed(), 1.0, dt)
        assert np.abs(elbow[2] - base[2]).max() > 0.1  # task 2 did change
        assert np.abs(post[3] - base[3]).max() > 0.5  # task 3 did change
        devs[dt] = (
            np.abs(elbow[1] - base[1]).max(),
            np.abs(post[1] - base[1]).max(),
            np.abs(post[2] - base[2]).max(),
        )
        print(
            f"sim_dt {dt}: task-1 deviation (task 2 changed) {devs[dt][0]:.3g} m, "
            f"(task 3 changed) {devs[dt][1]:.3g} m; task-2 deviation {devs[dt][2]:.3g} m"
        )
    for k in range(3):
        assert devs[0.001][k] < 5e-4
        assert 1.7 < devs[0.001][k] / devs[0.0005][k] < 2.3  # first order in sim_dt
    # failing variant: without the projector the elbow change moves task 1
    base = _run_env(stack(), 1.0, controller=_NoProjector)
    elbow = _run_env(
        stack(elbow_y=1.0, elbow_kp=400.0, elbow_kd=40.0), 1.0, controller=_NoProjector
    )
    assert np.abs(elbow[1] - base[1]).max() > 5e-3  # measured 1.3e-2 m: 100x the hold error


def _random_state(rng, m, d):
    q = rng.uniform(-np.pi, np.pi, 4)
    dynamics.set_state(m, d, q, rng.normal(size=4))


def test_a_priority_holds_algebraically_at_random_states():
    """J_k M^-1 tau_i = 0 for k < i (continuous-time strict priority) and the
    projector recursion (45) equals the augmented projector of docs/theory.md (40)."""
    env = _stack_env()
    m, d = env.model, env.data
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(30):
        _random_state(rng, m, d)
        r = hierarchy.stack_torque(m, d, env.task_stack, tau_null=rng.normal(size=4) * 10)
        terms = hierarchy.stack_terms(m, d, env.task_stack)
        M = dynamics.mass_matrix(m, d)
        kappa = np.linalg.cond(M) * max(
            1.0 / max(s[s > 1e-9 * s[-1]].min(), 1e-300) * s[-1] for s in r["sigmas"]
        )
        for i in range(1, 3):
            for k in range(i):
                acc = terms[k][1] @ np.linalg.solve(M, r["taus"][i])
                scale = (
                    np.abs(terms[k][1]).max() * np.abs(np.linalg.solve(M, r["taus"][i])).max()
                    + 1e-300
                )
                worst = max(worst, np.abs(acc).max() / scale / kappa)
                assert np.abs(acc).max() <= C_STABLE * EPS * kappa * scale
        # N_2 from the recursion = I - J_bar_aug J_aug for tasks 1..2 (full rank 3)
        Ja = np.vstack([terms[0][1], terms[1][1]])
        Lam = np.linalg.inv(Ja @ np.linalg.solve(M, Ja.T))
        Na = np.eye(4) - np.linalg.solve(M, Ja.T) @ Lam @ Ja
        assert np.abs(r["N"][2] - Na).max() <= C_STABLE * EPS * np.linalg.cond(
            Ja @ np.linalg.solve(M, Ja.T)
        ) * np.linalg.cond(M)
    print(f"worst priority leak / (EPS-free bound): {worst / EPS:.3g} EPS kappa")


# --- (b) compatible vs conflicting lower tasks --------------------------------


@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_b_compatible_tasks_are_achieved_and_conflicts_degrade_gracefully():
    comp = run(stack(), 3.0)
    assert not comp["diverged"]
    assert comp["norms"][-1, 0] < 1e-6 and comp["norms"][-1, 1] < 1e-6
    conf_kw = dict(
        task_stack=stack(ee=(3.0, 0.0), elbow_y=-1.9), seconds=3.0, q0=(0.0, -0.6, 0.6, 0.3)
    )
    conf = run(**conf_kw)
    late = conf["t"] > 1.0
    # with the ee at (3, 0) the elbow reaches at most y = -sqrt(2^2 - 1.5^2) = -1.3229 m
    best = 1.9 - np.sqrt(4.0 - 1.5**2)
    print(
        f"conflict: final errors {conf['norms'][-1]}, bound {best:.4f} m, max |tau| after 1 s "
        f"{np.abs(conf['tau'][late]).max():.3g} N m, min eig Phi_2 {conf['sigma'][late, 1].min():.3g}"
    )
    assert not conf["diverged"] and np.all(np.isfinite(conf["tau"]))
    assert conf["norms"][-1, 0] < 1e-5  # task 1 still exact
    assert best - 1e-9 <= conf["norms"][-1, 1] < best + 0.01  # task 2 near its best
    assert np.abs(conf["tau"][late]).max() < 100.0  # bounded, no blow-up
    assert conf["sigma"][late, 1].min() < hierarchy.SIGMA_MIN  # the damping was needed
    # failing variant: (nearly) no regularisation blows up at the algorithmic singularity
    bad = run(**conf_kw, sigma_min=1e-8)
    assert bad["diverged"] or np.abs(bad["tau"]).max() > 1e4


def test_regularised_inverse_schedule():
    V = np.linalg.qr(np.random.default_rng(2).normal(size=(3, 3)))[0]
    s = np.array([1e-14, 0.02, 2.0])
    Lam, Pinv, s_out = hierarchy.regularised_inverse((V * s) @ V.T, 0.1)
    g = np.array([0.0, 0.02 / 0.01, 0.5])
    np.testing.assert_allclose(Lam, (V * g) @ V.T, atol=1e-12)
    np.testing.assert_allclose(Pinv, (V * np.array([0.0, 50.0, 0.5])) @ V.T, atol=1e-9)
    assert np.abs(Lam).max() <= 1 / 0.1 + 1e-12


# --- (c) external wrench vs the task's own control torque ----------------------


@pytest.mark.slow  # fast tier: moved for its time (docs/contributing.md, "Test tiers")
def test_c_external_push_disturbs_higher_tasks_but_own_torque_does_not():
    _, _, _, dev = push_experiment(force=30.0, start=1.0, duration=0.2, seconds=1.6)
    print("max deviations from the undisturbed run:", dev)
    # both move task 2 (the elbow) by about the same amount ...
    assert dev["external"]["task2"] > 0.05 and dev["control"]["task2"] > 0.05
    # ... but only the external wrench moves task 1 (docs/theory.md (51)); the control
    # torque N_1^T J_2^T F only by the hold error (cf. test (a))
    assert dev["external"]["task1"] > 5e-3
    assert dev["control"]["task1"] < 5e-5  # measured 9.2e-6 m
    assert dev["external"]["task1"] > 300 * dev["control"]["task1"]


# --- (d) block-diagonal inertia in stacked coordinates ---------------------------


def test_d_inertia_in_stacked_coordinates_is_block_diagonal():
    """v = B q_d with B = [J_1; J_{2|1}; Z_bar] (Z_bar: null coordinates of
    tasks 1-2): B^-T M B^-1 = blockdiag(Lambda_1, Lambda_{2|1}, Lambda_n)
    (docs/theory.md (49)), and J_aug B^-1 is block lower triangular, so
    B^-T J_aug^T is block upper triangular (docs/theory.md (51))."""
    env = RedundantArmEnv(**ARM, task_stack=stack()[:2])
    m, d = env.model, env.data
    rng = np.random.default_rng(3)
    blocks = [slice(0, 2), slice(2, 3), slice(3, 4)]
    worst = 0.0
    n_ok = 0
    while n_ok < 50:
        _random_state(rng, m, d)
        r = hierarchy.stack_torque(m, d, env.task_stack)
        if min(float(s[0]) for s in r["sigmas"]) < hierarchy.SIGMA_MIN:
            continue  # near-singular draws: Lambda_i is damped there, not Phi_i^-1
        terms = hierarchy.stack_terms(m, d, env.task_stack)
        M = dynamics.mass_matrix(m, d)
        Ja = np.vstack([terms[0][1], terms[1][1]])
        _, Zb, Lam_n = dynamics.null_coordinates(Ja, M)
        B = np.vstack([r["J_restricted"][0], r["J_restricted"][1], Zb])
        Binv = np.linalg.inv(B)
        Mv = Binv.T @ M @ Binv
        kappa = np.linalg.cond(B) ** 2 * np.linalg.cond(M)
        tol = C_STABLE * EPS * kappa * np.abs(Mv).max()
        for a in range(3):
            for b in range(3):
                if a != b:
                    off = np.abs(Mv[blocks[a], blocks[b]]).max()
                    worst = max(worst, off / (EPS * kappa * np.abs(Mv).max()))
                    assert off <= tol
        for blk, L in zip(blocks, [r["Lambdas"][0], r["Lambdas"][1], Lam_n]):
            np.testing.assert_allclose(Mv[blk, blk], L, rtol=0, atol=tol)
        T = Ja @ Binv  # rows: task 1 (2), task 2 (1); columns: blocks
        assert np.abs(T[0:2, 2:4]).max() <= tol and np.abs(T[2:3, 3:4]).max() <= tol
        assert np.abs(T[2:3, 0:2]).max() > 1e-3  # task 2's point does load block 1
        # failing variant: kinematic (pseudo-inverse) projector instead of M-consistent
        J1 = terms[0][1]
        Nk = np.eye(4) - np.linalg.pinv(J1) @ J1
        Bk = np.vstack([J1, terms[1][1] @ Nk, Zb])
        Mk = np.linalg.inv(Bk).T @ M @ np.linalg.inv(Bk)
        assert np.abs(Mk[0:2, 2:3]).max() > 1e3 * tol
        n_ok += 1
    print(f"worst off-diagonal block: {worst:.3g} EPS kappa")


# --- the hierarchical policy -------------------------------------------------


def test_policy_torque_passes_the_env_projector_unchanged():
    """On the plain env (task 1 built in), tau_null = sum_{i>=2} tau_i lies in
    the range of N_1^T: N_1^T tau_null = tau_null, and the env's built-in law
    with that tau_null is exactly the stack's tau (task 1 + the policy's)."""
    env = RedundantArmEnv(n_links=4, link_lengths=1.0, x_target=2.0, action_dt=0.001, tau_max=1e6)
    pol = controllers.make("hierarchical", env)
    obs, _ = env.reset(seed=4)
    s = env.obs_slices
    for _ in range(20):
        q, qd = obs[s["q"]], obs[s["q_dot"]]
        tau_null, _ = pol.predict(obs)
        r = pol.torques(q, qd)
        np.testing.assert_array_equal(tau_null, np.sum(r["taus"][1:], axis=0))
        M = dynamics.mass_matrix(pol.model, pol.data)
        J1 = dynamics.site_jacobian(pol.model, pol.data, pol.model.site("ee").id)[:1]
        NT = dynamics.nullspace_projector_T(J1, M)
        tol = C_STABLE * EPS * np.linalg.cond(M) * np.abs(tau_null).max()
        np.testing.assert_allclose(NT @ tau_null, tau_null, rtol=0, atol=tol)
        env._refresh()
        env._ctrl.apply(tau_null)
        assert env._ctrl.manipulability > env.singularity_threshold  # no damping here
        scale = np.abs(r["tau"]).max()
        np.testing.assert_allclose(
            env.data.qfrc_applied, r["tau"], rtol=0, atol=C_STABLE * EPS * np.linalg.cond(M) * scale
        )
        obs, *_ = env.step(tau_null)


def test_policy_conformance_single_batched_clipping_and_stack_env():
    env = gym.make(ID, n_links=4, link_lengths=1.0, x_target=2.0, tau_max=0.5)
    pol = controllers.make("hierarchical", env, kp=50.0, kd=5.0)
    obs = np.array([env.reset(seed=s)[0] for s in range(3)])
    batch, st = pol.predict(obs)
    assert st is None and batch.shape == (3, 4)
    for i in range(3):
        np.testing.assert_array_equal(pol.predict(obs[i])[0], batch[i])
    assert np.all(np.abs(batch) <= 0.5) and np.any(np.abs(batch) == 0.5)
    with pytest.raises(ValueError, match="kp must be"):
        controllers.make("hierarchical", env, kp=0.0)
    with pytest.raises(ValueError, match="task_stack must be"):
        controllers.make("hierarchical", env, task_stack="posture")
    with pytest.raises(ValueError, match=r"hierarchical: task_stack\[0\]: body"):
        controllers.make(
            "hierarchical", env, task_stack=({"kind": "position", "body": "x", "target": 1.0},)
        )
    # a custom lower stack, on an env that already has a 2-task stack
    env2 = gym.make(ID, **ARM, task_stack=stack()[:2])
    pol2 = controllers.make(
        "hierarchical", env2, task_stack=({"kind": "posture", "kp": 4.0, "kd": 4.0},)
    )
    assert len(pol2.higher) == 2 and len(pol2.lower) == 1
    obs2, _ = env2.reset(seed=0)
    a, _ = pol2.predict(obs2)
    assert a.shape == (4,) and np.all(np.isfinite(a))


def test_train_eval_with_task_stack(tmp_path, capsys):
    from ctrlgym.baselines.cli import main

    st = json.dumps(stack()[:2]).replace("null", "None")
    code = main(
        [
            "eval",
            "--policy",
            "hierarchical",
            "--policy",
            "zero",
            "--episodes",
            "1",
            "--env-kw",
            "n_links=4",
            "--env-kw",
            "link_lengths=1.0",
            "--env-kw",
            f"task_stack={st}",
            "--env-kw",
            "episode_seconds=0.2",
            "--out",
            str(tmp_path / "ev"),
        ]
    )
    assert code == 0, capsys.readouterr().err
    data = json.loads((tmp_path / "ev" / "eval.json").read_text())
    assert set(data["policies"]) == {"hierarchical", "zero"}


@pytest.mark.parametrize("name", ["nullspace-pi", "gradient"])
def test_single_task_policies_refuse_a_stack_env(name):
    from ctrlgym import controllers
    from ctrlgym.envs.arm.redundant_arm import RedundantArmEnv

    env = RedundantArmEnv(
        n_links=4,
        link_lengths=1.0,
        task="xy",
        x_target=2.0,
        y_target=1.0,
        task_stack=[{"kind": "position", "body": "link4", "axes": "xy", "target": (2.0, 1.0)}],
    )
    with pytest.raises(ValueError, match="task_stack"):
        controllers.make(name, env)
