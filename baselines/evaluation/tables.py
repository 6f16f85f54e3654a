"""Tables of evaluation results."""

from __future__ import annotations


def format_table(result: dict) -> str:
    """Markdown table: mean ± std per policy of every metric.

    Args:
        result: an :func:`~.evaluate.evaluate` result.

    Returns:
        The table, one row per policy.
    """
    keys = list(result["metrics"])
    units = result["metrics"]
    head = "| policy | " + " | ".join(f"{k} [{units[k]}]" for k in keys) + " |"
    sep = "|---" * (len(keys) + 1) + "|"
    lines = [head, sep]
    for spec, r in result["policies"].items():
        cells = [f"{r['mean'][k]:.4g} ± {r['std'][k]:.2g}" for k in keys]
        lines.append(f"| {spec} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
