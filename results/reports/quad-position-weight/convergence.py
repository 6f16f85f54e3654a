"""How fast an agent's hover converges: roll it out on the default hover task
(episodes 1000-1019) for 20 s instead of the env's 10 s, and print, at
t = 2, 5, 10, 15 and 20 s, the median position error and the share of
episodes that would succeed if the episode ended then (still flying and
|p - p_des| < 5 cm, the env's success test at its own end, t = 10 s).

    python results/reports/quad-position-weight/convergence.py RUN_DIR [RUN_DIR ...]

A run directory or a shipped agent (``results/agents/NAME``).
"""

import sys

import gymnasium as gym
import numpy as np

import ctrlgym
from ctrlgym.baselines.rollout import rollout

TIMES = (2.0, 5.0, 10.0, 15.0, 20.0)  # [s]
SEEDS = range(1000, 1020)


def profile(run: str) -> np.ndarray:
    """|p - p_des| [m] at each of TIMES, per episode (inf once crashed)."""
    env = gym.make("ctrlgym/Quadrotor-v0", episode_seconds=max(TIMES))
    agent = ctrlgym.load_agent(run, env=env)
    marks = [round(t / env.unwrapped.action_dt) for t in TIMES]
    out = np.full((len(SEEDS), len(TIMES)), np.inf)
    for i, seed in enumerate(SEEDS):
        trace = rollout(env, agent, seed=seed, record=("pos_error",))
        # step k's error is row k; a step that crashed (terminated) does not count
        flying = trace.steps - (1 if trace.terminated else 0)
        for j, k in enumerate(marks):
            if k <= flying:
                out[i, j] = trace.info["pos_error"][k]
    return out


if __name__ == "__main__":
    for run in sys.argv[1:]:
        e = profile(run)
        cells = [
            f"{t:g} s: {100 * np.median(e[:, j]):.1f} cm, {100 * np.mean(e[:, j] < 0.05):.0f} %"
            for j, t in enumerate(TIMES)
        ]
        print(run, "| median |e| and success at", " | ".join(cells))
