"""Best of four restarts: for run r = 0..4, of the four training runs with
seeds r, r + 5, r + 10 and r + 15, print the directory of the one whose
selected checkpoint ranks highest on its validation episodes (seeds
5000-5019): the success rate first, then the mean return, as
``select_on: success`` ranks checkpoints within a run. Only validation
scores are read; the evaluation episodes (1000-1019) play no part.

    python results/reports/quad-restarts/pick.py runs/q43
    python results/reports/quad-restarts/pick.py results/reports/quad-restarts/seeds

(a run directory keeps its record in best/best.json; the copies committed
here keep it as best.json).
"""

import json
import sys
from pathlib import Path


def best(run: Path) -> dict:
    path = run / "best" / "best.json"
    return json.loads((path if path.exists() else run / "best.json").read_text())["best"]


def picks(top: Path) -> list[tuple[int, dict]]:
    out = []
    for r in range(5):
        scores = {}
        for seed in (r, r + 5, r + 10, r + 15):
            b = best(top / f"seed{seed}")
            scores[seed] = (b["success"], b["mean_return"])
        out.append((max(scores, key=scores.get), scores))
    return out


if __name__ == "__main__":
    top = Path(sys.argv[1])
    for r, (seed, scores) in enumerate(picks(top)):
        shown = {s: (round(a, 2), round(b, 1)) for s, (a, b) in scores.items()}
        print(top / f"seed{seed}", "  # run", r, "(validation success, return):", shown)
