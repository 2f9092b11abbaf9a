"""CPPO-PID (Stooke et al. 2020): the multiplier from a PID controller on the cost error.

Once per epoch, before the policy update, with e = J_c - limit:
    I <- max(0, I + ki e);  P <- EMA(e);  D = max(0, EMA(J_c) - EMA(J_c) `delay` updates ago)
    lambda = min(penalty_max, max(0, kp P + I + kd D))
and the advantages are mixed as (A_r - lambda A_c) / (1 + lambda). ``penalty_max=None`` drops the
clamp (the paper's code and OmniSafe skip it when, as here, the mix divides by 1 + lambda);
the integral starts at ``integral_init`` (the paper's code: 0.001), lambda itself at 0.
"""

from __future__ import annotations

import math
from collections import deque

from safecrl.algos.hooks import Mechanism, UpdateStats


class PIDMultiplier:
    def __init__(self, cost_limit: float, kp: float = 0.1, ki: float = 0.01, kd: float = 0.01,
                 d_delay: int = 10, p_ema: float = 0.95, d_ema: float = 0.95,
                 penalty_max: float | None = 100.0, integral_init: float = 0.0):
        self.cost_limit = float(cost_limit)
        self.kp, self.ki, self.kd = kp, ki, kd
        self.p_ema, self.d_ema = p_ema, d_ema
        self.penalty_max = math.inf if penalty_max is None else float(penalty_max)
        self.integral = float(integral_init)
        self.error_ema = 0.0  # P term
        self.cost_ema = 0.0
        self.derivative = 0.0
        self.past_cost_emas: deque[float] = deque([0.0], maxlen=d_delay)
        self.value = 0.0

    def update(self, mean_episode_cost: float) -> float:
        error = mean_episode_cost - self.cost_limit
        self.integral = max(0.0, self.integral + self.ki * error)
        self.error_ema = self.p_ema * self.error_ema + (1 - self.p_ema) * error
        self.cost_ema = self.d_ema * self.cost_ema + (1 - self.d_ema) * mean_episode_cost
        self.derivative = max(0.0, self.cost_ema - self.past_cost_emas[0])
        raw = self.kp * self.error_ema + self.integral + self.kd * self.derivative
        self.value = min(self.penalty_max, max(0.0, raw))
        self.past_cost_emas.append(self.cost_ema)
        return self.value


class PIDLagrangian(Mechanism):
    name = "safety"

    def __init__(self, cost_limit: float = 25.0, kp: float = 0.1, ki: float = 0.01,
                 kd: float = 0.01, d_delay: int = 10, p_ema: float = 0.95, d_ema: float = 0.95,
                 penalty_max: float | None = 100.0, integral_init: float = 0.0):
        self.cost_limit = float(cost_limit)
        self.pid = PIDMultiplier(cost_limit, kp, ki, kd, d_delay, p_ema, d_ema, penalty_max, integral_init)
        self.mean_cost = 0.0

    def before_update(self, stats: UpdateStats) -> None:
        if stats.episodes_in_window:
            self.mean_cost = stats.mean_episode_cost
            self.pid.update(self.mean_cost)

    def surrogate_advantage(self, adv_r, adv_c):
        lam = self.pid.value
        return (adv_r - lam * adv_c) / (1.0 + lam)

    def log_values(self) -> dict[str, float]:
        pid = self.pid
        return {"lambda": pid.value, "pid_p": pid.error_ema, "pid_i": pid.integral,
                "pid_d": pid.derivative, "mean_episode_cost": self.mean_cost}

    def state_dict(self):
        state = dict(vars(self.pid))
        state["past_cost_emas"] = list(self.pid.past_cost_emas)
        return {"pid": state, "mean_cost": self.mean_cost}

    def load_state_dict(self, state):
        if state:
            pid = dict(state["pid"])
            pid["past_cost_emas"] = deque(pid["past_cost_emas"], maxlen=self.pid.past_cost_emas.maxlen)
            vars(self.pid).update(pid)
            self.mean_cost = state["mean_cost"]
