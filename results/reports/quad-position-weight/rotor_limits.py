"""Where an agent's rotor commands saturate as the plant's mass changes: on
episodes 1000-1004 of the default hover task with the plant's mass x0.7,
x1.0 and x1.3, the share of rotor commands at 0 N and at the maximum, and
the mean collective thrust against the weight.

    python results/reports/quad-position-weight/rotor_limits.py runs/qspd/D0
"""

import sys

import gymnasium as gym
import numpy as np

import ctrlgym
from ctrlgym.baselines.rollout import rollout

MASSES = (0.7, 1.0, 1.3)  # times the model's


def main(run: str) -> None:
    for scale in MASSES:
        env = gym.make("ctrlgym/Quadrotor-v0", plant={"mass": scale})
        agent = ctrlgym.load_agent(run, env=env)
        low, high = env.action_space.low, env.action_space.high
        u = np.concatenate([rollout(env, agent, seed=seed).actions for seed in range(1000, 1005)])
        weight = env.unwrapped.model.body_subtreemass[1] * ctrlgym.envs.multirotor.model.G
        print(
            f"mass x{scale}: rotor commands at 0 N / at the maximum {high[0]:.1f} N: "
            f"{100 * np.mean(u <= low):.0f} / {100 * np.mean(u >= high):.0f} %, mean collective "
            f"thrust {np.mean(u.sum(axis=1)):.1f} N (weight {weight:.1f} N)"
        )


if __name__ == "__main__":
    main(sys.argv[1])
