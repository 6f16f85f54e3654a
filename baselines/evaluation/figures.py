"""Figures of an evaluation: returns per policy, and one rollout per policy."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_returns(result: dict, path: Path) -> str:
    """Bar chart of the mean return (± std) per policy.

    Args:
        result: an :func:`~.evaluate.evaluate` result.
        path: the PNG file.

    Returns:
        ``str(path)``.
    """
    plt = _plt()
    specs = list(result["policies"])
    fig, ax = plt.subplots(figsize=(1.6 + 1.2 * len(specs), 3.5))
    means = [result["policies"][s]["mean"]["return"] for s in specs]
    stds = [result["policies"][s]["std"]["return"] for s in specs]
    ax.bar(specs, means, yerr=stds, capsize=4, color="tab:blue")
    ax.set_ylabel("episode return")
    ax.set_title(f"{result['env_id']}: {result['episodes']} episodes, seeds {result['seed']}…")
    ax.tick_params(axis="x", rotation=20)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return str(path)


def plot_rollouts(result: dict, traces: dict, error_label: str, path: Path) -> str:
    """The error series (log scale) and the action norm of each policy's
    first episode; ``traces``: spec -> {"t", "error", "action"}.

    Args:
        result: an :func:`~.evaluate.evaluate` result (its ``seed``).
        traces: spec -> trace (``t`` [s], ``error``, ``action``).
        error_label: the error's axis label (the env's ERROR_SERIES label).
        path: the PNG file.

    Returns:
        ``str(path)``.
    """
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    for spec, tr in traces.items():
        a1.semilogy(tr["t"], np.maximum(tr["error"], 1e-16), label=spec)
        a2.plot(tr["t"], np.linalg.norm(tr["action"], axis=1), label=spec)
    a1.set_ylabel(error_label or "error")
    a2.set_ylabel("||action|| [env units]")
    a2.set_xlabel("time [s]")
    a1.legend(fontsize=8)
    a1.set_title(f"first episode (seed {result['seed']}) per policy")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return str(path)


def plot_evaluation(result: dict, traces: dict, error_label: str, out: Path) -> list[str]:
    """``eval_returns.png`` and ``eval_rollout.png`` in ``out``.

    Args:
        result: an :func:`~.evaluate.evaluate` result.
        traces: spec -> trace, as for :func:`plot_rollouts`.
        error_label: the error's axis label.
        out: the output directory.

    Returns:
        The two file paths.
    """
    return [
        plot_returns(result, out / "eval_returns.png"),
        plot_rollouts(result, traces, error_label, out / "eval_rollout.png"),
    ]
