"""Tiny environments that train in seconds, for tests of learning behaviour."""

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class _LineTask(gym.Env):
    """One action a in [-1, 1], an uninformative 2-D observation, 10-step episodes."""

    def __init__(self, horizon: int = 10):
        self.observation_space = spaces.Box(-1.0, 1.0, (2,), np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.horizon = horizon

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self.np_random.uniform(-1, 1, 2), {}

    def step(self, action):
        a = float(np.clip(action[0], -1, 1))
        self.t += 1
        reward, cost = self.score(a)
        obs = self.np_random.uniform(-1, 1, 2)
        return obs, reward, False, self.t >= self.horizon, {"cost": cost}


class ConstrainedLine(_LineTask):
    """Reward a + 1 per step; cost 2 max(0, a).

    Reward and cost conflict: a = 1 earns 20 and costs 20 per 10-step episode; a = 0 earns
    10 at no cost; under a limit of 8 per episode the best policy (a = 0.4) earns 14.
    """

    def score(self, a):
        return a + 1.0, 2.0 * max(0.0, a)


class Target(_LineTask):
    """Reward -(a - target)^2: tasks with different targets conflict."""

    def __init__(self, target: float, horizon: int = 10):
        super().__init__(horizon)
        self.target = target

    def score(self, a):
        return -((a - self.target) ** 2), 0.0
