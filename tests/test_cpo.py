"""CPO's closed-form step against a brute-force solution of the same quadratic problem."""

import math

import numpy as np
import pytest
import torch

from safecrl.safety.cpo import (ALL_FEASIBLE, FEASIBLE_RECOVERY, INFEASIBLE, NO_COST_GRADIENT,
                                PARTLY_FEASIBLE, cpo_direction)

H = np.array([1.0, 2.5])  # diagonal KL Hessian
DELTA = 0.5


def solve(v):
    return v / torch.tensor(H)


def brute_force(g, b, c, n=1201):
    """max g.x s.t. 0.5 x.H.x <= delta and c + b.x <= 0 on a fine grid (or, when nothing in
    the trust region is feasible, min b.x in it)."""
    r = math.sqrt(2 * DELTA / H.min()) * 1.01
    xs = np.linspace(-r, r, n)
    grid = np.stack(np.meshgrid(xs, xs), -1).reshape(-1, 2)
    inside = 0.5 * (grid**2 * H).sum(1) <= DELTA
    feasible = inside & (c + grid @ b <= 0)
    if feasible.any():
        return grid[np.argmax(np.where(feasible, grid @ g, -np.inf))]
    return grid[np.argmin(np.where(inside, grid @ b, np.inf))]


CASES = {  # (g, b, c) chosen to land in each case
    ALL_FEASIBLE: ([1.0, 0.5], [0.3, -0.2], -2.0),
    PARTLY_FEASIBLE: ([1.0, 1.0], [1.0, 0.0], -0.1),
    FEASIBLE_RECOVERY: ([1.0, 0.2], [1.0, 0.5], 0.3),
    INFEASIBLE: ([1.0, 0.0], [0.5, 0.2], 2.0),
    NO_COST_GRADIENT: ([0.4, -1.0], [0.0, 0.0], -1.0),
}


def assert_same_optimum(step, g, b, c, n=1201):
    best = brute_force(g, b, c, n)
    assert 0.5 * (step**2 * H).sum() <= DELTA * (1 + 1e-6)  # inside the trust region
    # the closed form is at least as good as every grid point, and the grid gets within its
    # resolution of it
    if c + best @ b <= 0:  # a feasible optimum exists: a feasible step, the best objective
        assert c + step @ b <= 1e-6
        assert best @ g - 1e-6 <= step @ g <= best @ g + 0.01
    else:  # recovery: the steepest cost decrease
        assert best @ b - 0.01 <= step @ b <= best @ b + 1e-6
    np.testing.assert_allclose(step, best, atol=0.03)


@pytest.mark.parametrize("case", list(CASES))
def test_step_matches_the_brute_force_optimum(case):
    g, b, c = (np.array(v) if isinstance(v, list) else v for v in CASES[case])
    d = cpo_direction(torch.tensor(g), torch.tensor(b), c, solve, DELTA)
    assert d.case == case
    assert_same_optimum(d.step.numpy(), g, b, c)


def test_random_problems_match_the_brute_force_optimum():
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(25):
        g, b, c = rng.normal(size=2), rng.normal(size=2), float(rng.normal() * 0.8)
        d = cpo_direction(torch.tensor(g), torch.tensor(b), c, solve, DELTA)
        seen.add(d.case)
        assert_same_optimum(d.step.numpy(), g, b, c, n=801)
    assert {INFEASIBLE, FEASIBLE_RECOVERY, PARTLY_FEASIBLE, ALL_FEASIBLE} <= seen


def actor_batch(learner, n: int) -> dict:
    """An epoch's batch for ``learner``'s actor step, drawn from its own policy (the KL's zero)."""
    obs = torch.randn(n, learner.obs_dim)
    with torch.no_grad():
        mean = learner.actor.mean(obs)
    act = mean + torch.randn(n, learner.act_dim)
    return {"obs": obs, "act": act, "act_mean": mean, "log_std": learner.actor.log_std.detach().clone(),
            "logp": learner.actor.log_prob(obs, act).detach(), "adv": torch.randn(n), "adv_c": torch.randn(n)}


def test_the_kl_hessian_products_reuse_one_graph_and_equal_a_fresh_one_bit_for_bit():
    """TRPO builds the KL's gradient graph once per parameter state for all its Hessian-vector
    products; each product equals one from a graph built afresh, and a trial step (the line
    search writes the parameters, then restores them) makes it rebuild."""
    from torch.nn.utils import parameters_to_vector

    from safecrl.algos.hooks import Mechanism
    from safecrl.algos.trpo import TRPO

    seen = {}

    class Probe(Mechanism):
        name = "safety"

        def trust_region_step(self, region):
            params = list(learner.actor.parameters())

            def fresh(v):  # what every product computed before the graph was reused
                grads = parameters_to_vector(torch.autograd.grad(learner._kl(batch), params, create_graph=True))
                return parameters_to_vector(torch.autograd.grad(grads @ v, params)) + learner.cg_damping * v

            vs = [torch.randn_like(region.reward_grad) for _ in range(3)]
            seen["before"] = [(region.hvp(v), fresh(v)) for v in vs]
            region.evaluate(0.1 * region.reward_grad)  # a trial step: parameters written and restored
            seen["after"] = [(region.hvp(v), fresh(v)) for v in vs]
            return torch.zeros_like(region.reward_grad)

    torch.manual_seed(0)
    learner = TRPO.from_config(obs_dim=3, act_dim=2, act_low=-np.ones(2), act_high=np.ones(2), mechanisms=[Probe()],
                   hidden_sizes=[8, 8], seed=0, fisher_product="autograd")
    batch = actor_batch(learner, 50)
    learner._actor_step(batch)
    for when in ("before", "after"):
        for reused, fresh in seen[when]:
            assert torch.equal(reused, fresh), when


@pytest.mark.parametrize("activation", ["tanh", "relu"])
@pytest.mark.parametrize("kl_action_dims", ["sum", "mean"])
def test_the_analytic_fisher_products_equal_double_backward_through_the_kl(activation, kl_action_dims):
    """GaussianFisher (the default) against double backward through the trust region's KL at the
    KL's zero, on a TRPO learner's own batch, with PackNet-style frozen entries: the same
    mathematics, equal to float rounding; the conjugate gradient's solution and TRPO's step too."""
    from safecrl.algos.hooks import Mechanism
    from safecrl.algos.trpo import TRPO, conjugate_gradient

    seen = {}

    class Probe(Mechanism):
        name = "safety"

        def trust_region_step(self, region):
            vs = [torch.randn_like(region.reward_grad) for _ in range(3)]
            seen[learner.fisher_product] = ([region.hvp(v) for v in vs], region.solve(region.reward_grad))
            return None

    results = {}
    for product in ("analytic", "autograd"):
        torch.manual_seed(0)
        learner = TRPO.from_config(obs_dim=4, act_dim=3, act_low=-np.ones(3), act_high=np.ones(3), mechanisms=[Probe()],
                                   hidden_sizes=[16, 16], activation=activation, seed=0, weight_init="torch_default",
                                   kl_action_dims=kl_action_dims, fisher_product=product)
        with torch.no_grad():
            learner.actor.log_std.copy_(torch.tensor([-0.5, 0.0, 0.3]))
        learner.nets.actor_grad_mask = (torch.arange(learner.nets.actor_params.numel()) % 5 != 0).float()
        learner._actor_step(actor_batch(learner, 200))
        results[product] = learner.nets.actor_params.detach().clone()
    for fast, reference in zip(seen["analytic"][0], seen["autograd"][0]):
        assert torch.allclose(fast, reference, rtol=1e-5, atol=1e-7)
    assert torch.allclose(seen["analytic"][1], seen["autograd"][1], rtol=1e-4, atol=1e-6)
    assert torch.allclose(results["analytic"], results["autograd"], rtol=1e-4, atol=1e-6)


def test_an_unknown_fisher_product_is_refused():
    from safecrl.algos.trpo import TRPO

    with pytest.raises(ValueError, match=r"algo.fisher_product='fast': allowed: analytic, autograd"):
        TRPO.from_config(3, 2, -np.ones(2), np.ones(2), fisher_product="fast")
