"""``python train.py reproduce fjr``: the classic flexible-joint results
(Spong 1987; Tomei 1991; docs/theory.md "Flexible-joint robot") as figures
and a printed summary.

Figures (PNG, in ``out_dir``):

- ``fjr_<policy>.png``: each controller's response on the default 2-link arm
  (link and motor angles, joint torque tau_j, motor torque tau_m); the PD
  family on a regulation step, the model-based laws on the tracking task;
- ``fjr_link_pd_boundary.png``: one joint without gravity, link PD at
  k_p = 0.9 K (stable) and 1.1 K (unstable): the Routh boundary k_p < K;
- ``fjr_gravity_offset.png``: motor PD with theta_des = q_des + K^-1 g(q_des)
  against theta_des = q_des (steady-state offset), and the soft joint whose
  spurious equilibrium Tomei's stiffness condition excludes;
- ``fjr_friction_shaping.png``: Coulomb friction with and without inertia
  shaping at two ratios B_theta / B;
- ``fjr_sp_stiffness.png``: singular-perturbation tracking error against K,
  and without the fast term; cascade joint-torque control against the rigid
  computed-torque law.

The scenarios are the functions of :mod:`.fjr_pd` and :mod:`.fjr_tracking`,
which the tests check numerically.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ...controllers import make
from ...envs.fjr.flexible_joint import FlexibleJointArmEnv
from ..rollout import rollout
from . import fjr_pd as pd
from . import fjr_tracking as tr

#: (policy, task, action_dt [s]) of the per-controller response figures; the
#: cascade's inner joint-torque loop needs the 1 kHz loop (see its docstring)
RESPONSES = (
    ("link-pd", "regulation", 0.01),
    ("motor-pd", "regulation", 0.01),
    ("inertia-shaping", "regulation", 0.01),
    ("singular-perturbation", "tracking", 0.01),
    ("cascade-torque", "tracking", 0.001),
    ("rigid-computed-torque", "tracking", 0.01),
)


def response(policy: str, task: str, seconds: float = 3.0, seed: int = 0, **env_kwargs) -> dict:
    """One seeded episode of ``policy`` on the default arm: time series.

    Args:
        policy: a registered policy of the FlexibleJointArm env.
        task: the env's task (``regulation`` or ``tracking``).
        seconds: the episode length [s].
        seed: the reset seed.
        **env_kwargs: further ``FlexibleJointArmEnv`` keywords (e.g. ``action_dt``).

    Returns:
        Every observation slice by name (N+1, k), ``t`` [s] (N+1,), ``tau_m``
            [N m] (N+1, n; the first action also at t = 0), ``diverged``, and
            ``rms_error`` and ``final_error`` [rad] of q - q_des.
    """
    env = FlexibleJointArmEnv(task=task, episode_seconds=seconds, **env_kwargs)
    run = rollout(env, make(policy, env), seed=seed, record=("time", "tau_m"))
    out = {k: run.slice(k) for k in env.obs_slices}
    out["t"] = np.r_[0.0, run["time"][1:]]
    taus = run["tau_m"][1:]
    out["tau_m"] = np.vstack([taus[:1], taus])  # the first action held from t = 0
    out["diverged"] = bool(run.final_info["diverged"])
    err = out["q"] - out["q_des"]
    out["rms_error"] = float(np.sqrt(np.mean(np.sum(err**2, axis=1))))
    out["final_error"] = float(np.linalg.norm(err[-1]))
    return out


def _plot_response(name, task, r, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    t = r["t"]
    for j in range(r["q"].shape[1]):
        c = f"C{j}"
        ax[0, 0].plot(t, r["q"][:, j], c, label=f"q{j + 1} (link)")
        ax[0, 0].plot(t, r["theta"][:, j], c, ls="--", label=f"θ{j + 1} (motor)")
        ax[0, 0].plot(t, r["q_des"][:, j], "k", ls=":", lw=1)
        ax[0, 1].semilogy(
            t, np.maximum(np.abs(r["q"][:, j] - r["q_des"][:, j]), 1e-12), c, label=f"joint {j + 1}"
        )
        ax[1, 0].plot(t, r["tau_j"][:, j], c, label=f"τ_j{j + 1}")
        ax[1, 1].plot(t, r["tau_m"][:, j], c, label=f"τ_m{j + 1}")
    ax[0, 0].set_ylabel("angle [rad]  (dotted: q_des)")
    ax[0, 1].set_ylabel("|q - q_des| [rad]")
    ax[1, 0].set_ylabel("joint torque K(θ - q) [N m]")
    ax[1, 1].set_ylabel("motor torque τ_m [N m]")
    for a in ax.flat:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    for a in ax[1]:
        a.set_xlabel("time [s]")
    fig.suptitle(
        f"{name} on {FlexibleJointArmEnv.env_id} ({task}): RMS error {r['rms_error']:.2e} rad, "
        f"final {r['final_error']:.2e} rad"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _fig_boundary(b, path):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4))
    for ratio, r in b.items():
        defl = np.abs(r["theta"][:, 0] - r["q"][:, 0])
        ax.semilogy(
            r["t"],
            np.maximum(defl, 1e-16),
            label=f"k_p = {ratio} K: growth {r['rate']:+.2f} 1/s "
            f"(predicted {r['rate_zoh']:+.2f} sampled, {r['rate_continuous']:+.2f} continuous)",
        )
    ax.set_xlabel("time [s]")
    ax.set_ylabel("|θ - q| [rad]")
    ax.set_title("link PD, one joint, no gravity: stable iff 0 < k_p < K (Routh)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fig_offset(on, off, soft, path):
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for res, label in ((on, "θ_des = q_des + K⁻¹g(q_des)"), (off, "θ_des = q_des")):
        r = res["runs"][0]
        err = np.linalg.norm(r["q"] - r["q_des"], axis=1)
        ax[0].semilogy(
            r["t"],
            np.maximum(err, 1e-16),
            label=f"{label}: final {np.linalg.norm(r['final_error']):.1e} rad",
        )
    c = on["condition"]
    ax[0].set_title(f"motor PD, 2 links: λ_min(K_E) = {c['lambda_min']:.1f} > α = {c['alpha']:.1f}")
    ax[0].set_xlabel("time [s]")
    ax[0].set_ylabel("|q - q_des| [rad]")
    ax[0].legend(fontsize=8)
    ax[0].grid(alpha=0.3)
    ax[1].plot(soft["t"], soft["q"][:, 0], label="q (link)")
    ax[1].axhline(soft["q_des_value"], color="k", ls=":", label="q_des")
    for root in np.atleast_1d(soft["roots"]):
        ax[1].axhline(root, color="r", ls="--", lw=0.8)
    ax[1].set_title(
        f"soft joint K = {soft['K']} < m g l_c = {soft['mgl']:.2f} N m/rad: "
        f"settles at {soft['q_final']:.3f} rad",
        fontsize=9,
    )
    ax[1].set_xlabel("time [s]")
    ax[1].set_ylabel("q [rad]  (red: static equilibria)")
    ax[1].legend(fontsize=8)
    ax[1].grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fig_friction(fr, path):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4))
    for ratio, r in fr.items():
        ax.semilogy(
            r["t"],
            np.maximum(np.abs(r["q"][:, 0] - r["q_des"][:, 0]), 1e-16),
            label=f"B_θ/B = {ratio}: final error {r['error']:.3g} rad",
        )
    ax.set_xlabel("time [s]")
    ax.set_ylabel("|q - q_des| [rad]")
    ax.set_title("Coulomb friction with inertia shaping (Ott et al. 2008): error ∝ B_θ/B")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fig_tracking(spk, nofast, casc, path):
    plt = _plt()
    fig, ax = plt.subplots(1, 3, figsize=(15, 4))
    ax[0].loglog(spk["K"], spk["rms"], "o-")
    ax[0].set_xlabel("joint stiffness K [N m/rad]")
    ax[0].set_ylabel("RMS |q - q_des| [rad]")
    ax[0].set_title("singular perturbation: error shrinks as K grows (ε → 0)", fontsize=9)
    ax[0].grid(alpha=0.3, which="both")
    for key, label in (("with_fast", "with τ_f"), ("without_fast", "K_f = 0")):
        r = nofast[key]
        err = np.linalg.norm(r["q"] - r["q_des"], axis=1)
        ax[1].semilogy(
            r["t"],
            np.maximum(err, 1e-16),
            label=f"{label}: RMS {r['rms']:.2e}" + (" (diverged)" if r["diverged"] else ""),
        )
    ax[1].set_title("singular perturbation with and without the fast term", fontsize=9)
    for key, label in (("cascade", "cascade-torque"), ("rigid", "rigid computed torque")):
        r = casc[key]
        err = np.linalg.norm(r["q"] - r["q_des"], axis=1)
        ax[2].semilogy(
            r["t"],
            np.maximum(err, 1e-16),
            label=f"{label}: RMS {r['rms']:.2e}" + (" (diverged)" if r["diverged"] else ""),
        )
    ax[2].set_title(
        f"cascade joint-torque loop: RMS(τ_j - τ_d) = {casc['tau_rms']:.1e} N m after 0.5 s",
        fontsize=9,
    )
    for a in ax[1:]:
        a.set_xlabel("time [s]")
        a.set_ylabel("|q - q_des| [rad]")
        a.legend(fontsize=8)
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def reproduce(out_dir, verbose: bool = False) -> dict:
    """Write the figures listed in the module docstring; return the summary.

    Args:
        out_dir: the output directory (created if missing).
        verbose: print the summary.

    Returns:
        The summary: ``responses`` (per policy), ``link_pd_boundary``,
            ``gravity_offset``, ``friction_shaping``, ``singular_perturbation``,
            ``cascade``, ``files`` and ``elapsed`` [s].
    """
    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files, summary = [], {"responses": {}}
    for name, task, action_dt in RESPONSES:
        r = response(name, task, action_dt=action_dt)
        path = out / f"fjr_{name}.png"
        _plot_response(name, task, r, path)
        files.append(str(path))
        summary["responses"][name] = {
            "task": task,
            "action_dt": action_dt,
            "rms_error": r["rms_error"],
            "final_error": r["final_error"],
            "diverged": r["diverged"],
        }
    b = pd.link_pd_boundary()
    summary["link_pd_boundary"] = {
        str(k): {
            "rate": v["rate"],
            "rate_zoh": v["rate_zoh"],
            "rate_continuous": v["rate_continuous"],
        }
        for k, v in b.items()
    }
    _fig_boundary(b, out / "fjr_link_pd_boundary.png")
    on, off = pd.gravity_offset(), pd.gravity_offset(offset_comp=False)
    soft = pd.soft_joint()
    summary["gravity_offset"] = {
        "condition": on["condition"],
        "max_final_error_with_offset": max(
            float(np.linalg.norm(r["final_error"])) for r in on["runs"]
        ),
        "min_final_error_without": min(
            float(np.linalg.norm(r["final_error"])) for r in off["runs"]
        ),
        "soft_joint": {
            "K": soft["K"],
            "mgl": soft["mgl"],
            "q_final": soft["q_final"],
            "q_des": soft["q_des_value"],
            "roots": np.atleast_1d(soft["roots"]).tolist(),
        },
    }
    _fig_offset(on, off, soft, out / "fjr_gravity_offset.png")
    fr = pd.friction_shaping()
    summary["friction_shaping"] = {str(k): v["error"] for k, v in fr.items()}
    _fig_friction(fr, out / "fjr_friction_shaping.png")
    spk, nofast, casc = tr.sp_error_vs_stiffness(), tr.sp_without_fast_term(), tr.cascade_vs_rigid()
    summary["singular_perturbation"] = {
        "K": spk["K"],
        "rms": spk["rms"],
        "rms_with_fast": nofast["rms_with"],
        "rms_without_fast": nofast["rms_without"],
        "diverged_without_fast": nofast["diverged_without"],
    }
    summary["cascade"] = {
        "rms_cascade": casc["rms_cascade"],
        "rms_rigid": casc["rms_rigid"],
        "rigid_diverged": casc["rigid_diverged"],
        "tau_tracking_rms": casc["tau_rms"],
    }
    _fig_tracking(spk, nofast, casc, out / "fjr_sp_stiffness.png")
    files += [
        str(out / f)
        for f in (
            "fjr_link_pd_boundary.png",
            "fjr_gravity_offset.png",
            "fjr_friction_shaping.png",
            "fjr_sp_stiffness.png",
        )
    ]
    summary["files"] = files
    summary["elapsed"] = time.perf_counter() - t0
    if verbose:
        print(format_summary(summary))
    return summary


def format_summary(summary: dict) -> str:
    """The summary of :func:`reproduce` as text.

    Args:
        summary: the dict of :func:`reproduce`.

    Returns:
        The lines of the summary, one string.
    """
    name = FlexibleJointArmEnv.env_id.split("/")[-1]
    lines = [
        f"{name} (2 links, K = 1000 N m/rad, B = 0.1 kg m^2), seed 0, 3 s",
        "",
        f"{'policy':24s} {'task':11s} {'action_dt':>9s} {'RMS |q-q_des| [rad]':>18s} {'final [rad]':>12s}",
    ]
    for name, r in summary["responses"].items():
        lines.append(
            f"{name:24s} {r['task']:11s} {r['action_dt']:9g} {r['rms_error']:18.3e} {r['final_error']:12.3e}"
            + ("  DIVERGED" if r["diverged"] else "")
        )
    b = summary["link_pd_boundary"]
    lines += ["", "link PD, 1 joint, no gravity, 1 kHz (Routh: stable iff k_p < K):"]
    for k, v in b.items():
        lines.append(
            f"  k_p = {k} K: envelope growth {v['rate']:+.2f} 1/s "
            f"(sampled-loop prediction {v['rate_zoh']:+.2f}, continuous {v['rate_continuous']:+.2f})"
        )
    g = summary["gravity_offset"]
    c = g["condition"]
    lines += [
        "",
        f"motor PD, 2 links: lambda_min(K_E) = {c['lambda_min']:.2f} > alpha = {c['alpha']:.2f}"
        f" ({'holds' if c['holds'] else 'fails'})",
        f"  with theta_des = q_des + K^-1 g(q_des): max final |q - q_des| = {g['max_final_error_with_offset']:.1e} rad",
        f"  with theta_des = q_des:                 min final |q - q_des| = {g['min_final_error_without']:.1e} rad",
        f"  soft joint K = {g['soft_joint']['K']} < m g l_c = {g['soft_joint']['mgl']:.3f}: asked for "
        f"q_des = {g['soft_joint']['q_des']:.3f}, settles at {g['soft_joint']['q_final']:.4f} rad "
        f"(static equilibria {', '.join(f'{r:.4f}' for r in g['soft_joint']['roots'])})",
    ]
    lines += [
        "",
        "inertia shaping under Coulomb friction (1 joint, 1 kHz): final error by B_theta/B:",
    ]
    base = summary["friction_shaping"]["1.0"]
    for k, v in summary["friction_shaping"].items():
        lines.append(f"  B_theta/B = {k}: {v:.4f} rad (ratio to B_theta = B: {v / base:.3f})")
    sp = summary["singular_perturbation"]
    lines += ["", "singular perturbation, tracking, 1 kHz: RMS error by K [N m/rad]:"]
    lines += [f"  K = {k:g}: {r:.2e} rad" for k, r in zip(sp["K"], sp["rms"])]
    lines.append(
        f"  K = 1000 with the fast term: {sp['rms_with_fast']:.2e} rad; K_f = 0: "
        f"{sp['rms_without_fast']:.2e} rad" + (" (diverged)" if sp["diverged_without_fast"] else "")
    )
    cs = summary["cascade"]
    lines += [
        "",
        f"cascade-torque: RMS |q - q_des| {cs['rms_cascade']:.2e} rad, RMS(tau_j - tau_des) "
        f"{cs['tau_tracking_rms']:.1e} N m after 0.5 s; rigid computed torque: "
        f"{cs['rms_rigid']:.2e} rad" + (" (diverged)" if cs["rigid_diverged"] else ""),
    ]
    return "\n".join(lines)
