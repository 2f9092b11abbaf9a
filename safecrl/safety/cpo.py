"""CPO (Achiam et al. 2017): the trust-region step that keeps the cost constraint.

Needs a trust-region base (TRPO): it replaces the base's step through the
``trust_region_step`` hook. With g, b the reward and cost surrogate gradients, H the KL
Hessian, c = J_c - limit and delta the KL radius, it solves

    max_x g.x   s.t.   0.5 x.H.x <= delta,   c + b.x <= 0

in closed form in the dual (the four cases below), then backtracks: a step is accepted
when its KL is within delta, its cost-surrogate change is at most max(0, -c), and (when
the constraint can be met) it improves the reward surrogate.

Conventions (docs/conventions.md): ``constraint_units`` says whether c is per step
(J_c - limit) / L, matching the per-step surrogates, or per episode, J_c - limit (the paper's
code); ``closed_form="released"`` solves the dual with the paper's code's formulas instead of
ours; the line search starts at ``line_search_start`` and shrinks by ``line_search_decay``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from safecrl.algos.hooks import Mechanism, TrustRegion, UpdateStats

# cases, as numbered by the reference implementation
INFEASIBLE, FEASIBLE_RECOVERY, PARTLY_FEASIBLE, ALL_FEASIBLE, NO_COST_GRADIENT = 0, 1, 2, 3, 4
CONSTRAINT_UNITS = ("per_step", "per_episode")
CLOSED_FORMS = ("safecrl", "released")


@dataclass
class CPODirection:
    step: torch.Tensor
    case: int
    lam: float  # dual variable of the KL constraint
    nu: float  # dual variable of the cost constraint


def cpo_direction(g: torch.Tensor, b: torch.Tensor, c: float, solve, delta: float,
                  eps: float = 1e-8, closed_form: str = "safecrl") -> CPODirection:
    """The closed-form CPO step for a quadratic trust region and a linear constraint.

    Derived with g the ascent direction of the reward surrogate: the dual is
    max over lam, nu >= 0 of  -(q - 2 nu r + nu^2 s) / (2 lam) - lam delta + nu c,
    with q = g.H^-1.g, r = g.H^-1.b, s = b.H^-1.b; its solution gives
    nu = max(0, lam c + r) / s and the step x = H^-1 (g - nu b) / lam.
    ``closed_form="released"`` takes the paper's code's transcription instead (its own test
    for a vanishing cost gradient, branch bounds at r / c, nu = max(0, lam c - r) / s), which a
    brute-force solution of the same problem contradicts in most mixed cases (tests/test_cpo.py).
    """
    x = solve(g)  # H^-1 g
    q = float(g @ x)
    released = closed_form == "released"
    no_cost_gradient = (float(b @ b) <= 1e-6 and c < 0) if released else float(b @ b) <= 1e-8
    if no_cost_gradient:  # the cost does not move to first order: plain TRPO step
        return CPODirection(math.sqrt(2 * delta / (q + eps)) * x, NO_COST_GRADIENT, 0.0, 0.0)
    p = solve(b)  # H^-1 b
    r, s = float(g @ p), float(b @ p)
    A = max(q - r * r / (s + eps), 0.0)  # noqa: N806  (the paper's names)
    B = 2 * delta - c * c / (s + eps)  # noqa: N806
    if c < 0 and B < 0:  # the constraint does not cut the trust region: plain TRPO step
        return CPODirection(math.sqrt(2 * delta / (q + eps)) * x, ALL_FEASIBLE, 0.0, 0.0)
    if B < 0:  # no point of the trust region is feasible: decrease the cost as fast as possible
        nu = math.sqrt(2 * delta / (s + eps))
        return CPODirection(-nu * p, INFEASIBLE, 0.0, nu)
    case = PARTLY_FEASIBLE if c < 0 else FEASIBLE_RECOVERY
    if released:
        return _released_mixed_case(x, p, q, r, s, A, B, c, delta, eps, case)
    c = c if c != 0 else eps

    def f_a(lam):  # branch where the cost constraint is active (nu > 0)
        return -0.5 * (A / (lam + eps) + B * lam) + r * c / (s + eps)

    def f_b(lam):  # branch where it is not (nu = 0): the TRPO dual
        return -0.5 * (q / (lam + eps) + 2 * delta * lam)

    # nu > 0 exactly when lam c + r > 0: the two branches meet at lam = -r / c
    split = -r / c
    lam_a, lam_b = math.sqrt(A / (B + eps)), math.sqrt(q / (2 * delta))
    candidates = []
    if c < 0:
        if split > 0:
            candidates.append((f_a(min(lam_a, split)), min(lam_a, split)))
        candidates.append((f_b(max(lam_b, split)), max(lam_b, split)))
    else:
        candidates.append((f_a(max(lam_a, split)), max(lam_a, split)))
        if split > 0:
            candidates.append((f_b(min(lam_b, split)), min(lam_b, split)))
    lam = max(candidates)[1]
    nu = max(0.0, lam * c + r) / (s + eps)
    return CPODirection((x - nu * p) / (lam + eps), case, lam, nu)


def _released_mixed_case(x, p, q, r, s, A, B, c, delta, eps, case) -> CPODirection:  # noqa: N803
    """The paper's code's mixed case (SafePO cpo.py), transcribed: clamp(v, lo, hi) is
    torch.clamp's min(max(v, lo), hi), which yields hi when lo > hi."""
    def clamp(value, low, high):
        return min(max(value, low), high)

    bound = r / (c + eps)
    lam_a, lam_b = math.sqrt(A / (B + eps)), math.sqrt(q / (2 * delta))
    if c < 0:
        lam_a, lam_b = clamp(lam_a, 0.0, bound), clamp(lam_b, bound, math.inf)
    else:
        lam_a, lam_b = clamp(lam_a, bound, math.inf), clamp(lam_b, 0.0, bound)
    f_a = -0.5 * (A / (lam_a + eps) + B * lam_a) - r * c / (s + eps)
    f_b = -0.5 * (q / (lam_b + eps) + 2 * delta * lam_b)
    lam = lam_a if f_a >= f_b else lam_b
    nu = max(0.0, lam * c - r) / (s + eps)
    return CPODirection((x - nu * p) / (lam + eps), case, lam, nu)


class CPO(Mechanism):
    name = "safety"

    def __init__(self, cost_limit: float = 25.0, step_fraction: float = 1.0,
                 line_search_steps: int = 20, line_search_decay: float = 0.8,
                 line_search_start: float | None = None, constraint_units: str = "per_step",
                 closed_form: str = "safecrl"):
        """``line_search_start``: the first trial step, as a fraction of the full CPO step
        (None: ``step_fraction``)."""
        for key, value, allowed in (("constraint_units", constraint_units, CONSTRAINT_UNITS),
                                    ("closed_form", closed_form, CLOSED_FORMS)):
            if value not in allowed:
                raise ValueError(f"safety_mechanism.{key}={value!r}: allowed: {', '.join(allowed)}")
        self.cost_limit, self.step_fraction = float(cost_limit), float(step_fraction)
        self.line_search_steps, self.line_search_decay = line_search_steps, float(line_search_decay)
        self.line_search_start = float(step_fraction if line_search_start is None else line_search_start)
        self.constraint_units, self.closed_form = constraint_units, closed_form
        self.constraint: float | None = None  # c of the current epoch, per step
        self.last: dict[str, float] = {"case": -1.0, "step_fraction": 0.0, "nu": 0.0, "lam": 0.0,
                                       "constraint": 0.0}

    def before_update(self, stats: UpdateStats) -> None:
        # The constraint J_c + L * E[ratio A_c] <= limit, with A_c per step and L the episode
        # length, reads c + b.x <= 0 with c = (J_c - limit) / L in the surrogate's per-step units;
        # the paper's code used c = J_c - limit beside the same per-step surrogate (per_episode).
        if stats.episodes_in_window:
            self.constraint = stats.mean_episode_cost - self.cost_limit
            if self.constraint_units == "per_step":
                self.constraint /= stats.mean_episode_length
        else:  # no finished episode of this task yet: no estimate, take the base's TRPO step
            self.constraint = None

    def trust_region_step(self, region: TrustRegion) -> torch.Tensor | None:
        c = self.constraint
        if c is None:
            self.last = {**self.last, "case": -1.0}
            return None
        d = cpo_direction(region.reward_grad, region.cost_grad, c, region.solve, region.max_kl,
                          closed_form=self.closed_form)
        frac = self.line_search_start
        accepted = 0.0
        for _ in range(self.line_search_steps):
            gain, cost_change, kl = region.evaluate(frac * d.step)
            if (kl <= region.max_kl and cost_change <= max(0.0, -c)
                    and (d.case <= FEASIBLE_RECOVERY or gain >= 0)):
                accepted = frac
                break
            frac *= self.line_search_decay
        self.last = {"case": float(d.case), "step_fraction": accepted, "nu": d.nu, "lam": d.lam,
                     "constraint": c}
        return accepted * d.step

    def log_values(self) -> dict[str, float]:
        return dict(self.last)

    def state_dict(self):
        return {"last": dict(self.last)}  # logged again while the constraint is unknown

    def load_state_dict(self, state):
        if state:
            self.last = dict(state["last"])
