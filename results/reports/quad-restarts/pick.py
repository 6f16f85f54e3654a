"""Best of K restarts (K = 4 by default): for run r = 0..4, of the K training
runs with seeds r, r + 5, ..., r + 5 (K - 1), print the directory of the one
whose selected checkpoint ranks highest on its validation episodes (seeds
5000-5019): the success rate first, then the mean return, as
``select_on: success`` ranks checkpoints within a run. Only validation
scores are read; the evaluation episodes (1000-1019) play no part.

    python results/reports/quad-restarts/pick.py runs/q43
    python results/reports/quad-restarts/pick.py results/reports/quad-restarts/seeds
    python results/reports/quad-restarts/pick.py runs/qspd 2 D   # 2 restarts, dirs D0..D9

Arguments: the folder of the runs, K, and the prefix of the run folders
before the seed (``seed``: ``seed0``, ``seed1``, ...). A run directory keeps
its record in best/best.json; the copies committed under results/ keep it
as best.json.
"""

import json
import sys
from pathlib import Path

RUNS = 5


def best(run: Path) -> dict:
    path = run / "best" / "best.json"
    return json.loads((path if path.exists() else run / "best.json").read_text())["best"]


def picks(top: Path, restarts: int = 4, prefix: str = "seed") -> list[tuple[int, dict]]:
    """Per run r: (the picked seed, {seed: (validation success, return)})."""
    out = []
    for r in range(RUNS):
        scores = {}
        for seed in range(r, r + RUNS * restarts, RUNS):
            b = best(top / f"{prefix}{seed}")
            scores[seed] = (b["success"], b["mean_return"])
        out.append((max(scores, key=scores.get), scores))
    return out


if __name__ == "__main__":
    top = Path(sys.argv[1])
    restarts = int(sys.argv[2]) if len(sys.argv) > 2 else 4
    prefix = sys.argv[3] if len(sys.argv) > 3 else "seed"
    for r, (seed, scores) in enumerate(picks(top, restarts, prefix)):
        shown = {s: (round(a, 2), round(b, 1)) for s, (a, b) in scores.items()}
        print(top / f"{prefix}{seed}", "  # run", r, "(validation success, return):", shown)
