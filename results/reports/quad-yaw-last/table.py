"""The per-policy table of a robustness run: at each swept value, the share
of successful episodes (%) and the median final position error of every
analytic policy and agent, then each group's pooled success rate, from the
episodes that ``train.py robustness`` stored in its ``robustness.json``.

    python results/reports/quad-yaw-last/table.py results/reports/quad-yaw-last/robustness-mass/robustness.json

prints the ``table.md`` beside that JSON (``tests/test_robustness_tables.py``
re-derives it).
"""

import json
import sys
from pathlib import Path

import numpy as np


def _cell(episodes) -> str:
    ok = 100 * np.mean([e["success"] for e in episodes])
    err = 100 * np.median([e["final_pos_error"] for e in episodes])  # [cm]
    return f"{ok:.0f} %, {err:.1f} cm" if err < 10 else f"{ok:.0f} %, {err:.0f} cm"


def table(result: dict) -> str:
    """One Markdown table per sweep of ``result`` (a loaded robustness.json)."""
    lines = []
    for sweep in result["sweeps"]:
        points = sweep["points"]
        lines.append(
            f"| {sweep['param']} | " + " | ".join(f"{pt['value']:g}" for pt in points) + " |"
        )
        lines.append("|---" * (len(points) + 1) + "|")
        for spec in points[0]["episodes"]:
            cells = [_cell(pt["episodes"][spec]) for pt in points]
            lines.append(
                f"| `{Path(spec.removeprefix('sb3:')).name}` | " + " | ".join(cells) + " |"
            )
        for group in result.get("groups") or {}:
            rates = [100 * pt["groups"][group]["success"][1] for pt in points]
            lines.append(f"| `{group}`, pooled | " + " | ".join(f"{r:.0f} %" for r in rates) + " |")
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    print(table(json.loads(Path(sys.argv[1]).read_text())), end="")
