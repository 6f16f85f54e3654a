"""An env whose training fails on purpose, for the sweep's failure handling.

Importing this module registers ``ctrlgym-test/BrokenPendulum-v0``: the
pendulum of :mod:`pendulum_plugin` that raises ``RuntimeError`` on its 200th
step, so a sweep trial training on it fails while the others go on.
"""

from __future__ import annotations

import gymnasium as gym
import pendulum_plugin as P

ENV_ID = "ctrlgym-test/BrokenPendulum-v0"
BREAKS_AT = 200


class BrokenPendulumEnv(P.PendulumEnv):
    env_id = ENV_ID

    def _simulate(self, action) -> None:
        self._calls = getattr(self, "_calls", 0) + 1
        if self._calls >= BREAKS_AT:
            raise RuntimeError(f"broken on purpose at step {self._calls}")
        super()._simulate(action)


if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point=BrokenPendulumEnv)
