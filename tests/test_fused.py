"""The fused update (safecrl/algos/fused.py) against a straightforward reference: autograd on
``ppo_loss``, torch's clip_grad_norm_ and torch.optim.Adam on ordinary copies of the nets."""

import copy

import numpy as np
import pytest
import torch

from safecrl.algos.fused import CRITICS
from safecrl.algos.gaussian import gaussian_kl_terms, likelihood_ratio_terms
from safecrl.algos.ppo import PPO, ppo_loss

OBS, ACT, N = 11, 3, 64


def learner(hidden=(64, 64), activation="tanh", **kw):
    return PPO.from_config(OBS, ACT, -np.ones(ACT), np.ones(ACT), hidden_sizes=list(hidden),
               activation=activation, seed=3, **kw)


def batch(seed=0):
    g = torch.Generator().manual_seed(seed)
    return {"obs": torch.randn(N, OBS, generator=g), "act": torch.randn(N, ACT, generator=g),
            "logp": torch.randn(N, generator=g), "adv": torch.randn(N, generator=g),
            "ret_r": torch.randn(N, generator=g), "ret_c": torch.randn(N, generator=g)}


def autograd_reference(ppo, mb, clip, entropy_coef):
    nets = [ppo.actor, ppo.reward_critic, ppo.cost_critic]
    params = [p for net in nets for p in net.parameters()]
    loss_pi, loss_v, loss_c = ppo_loss(ppo, mb, clip, entropy_coef)
    grads = torch.autograd.grad(loss_pi + loss_v + loss_c, params)
    return torch.stack([loss_pi, loss_v, loss_c]).detach(), grads, params


@pytest.mark.parametrize("hidden,activation,entropy_coef",
                         [((64, 64), "tanh", 0.0), ((32,), "relu", 0.01), ((16, 8, 8), "tanh", 0.0)])
def test_fused_ppo_gradients_equal_autograd_on_the_reference_loss(hidden, activation, entropy_coef):
    ppo, mb = learner(hidden, activation), batch()
    with torch.no_grad():  # a non-trivial std and critic outputs
        ppo.actor.log_std.copy_(torch.tensor([-0.5, 0.0, 0.3]))
        # behaviour log-probs near the current ones: ratios on both sides of the clip range
        mb["logp"] = ppo.actor.log_prob(mb["obs"], mb["act"]) + 0.3 * mb["logp"]
    ref_losses, ref_grads, params = autograd_reference(ppo, mb, 0.2, entropy_coef)
    out = ppo.nets.ppo_gradients(mb, 0.2, entropy_coef)
    ratio = torch.exp(ppo.actor.log_prob(mb["obs"], mb["act"]) - mb["logp"])
    clipped = ((ratio - 1).abs() > 0.2).float().mean()
    assert 0.1 < clipped < 0.9  # both branches of the clipped surrogate are exercised
    torch.testing.assert_close(out, torch.cat([ref_losses, clipped.view(1)]), rtol=1e-5, atol=1e-6)
    for p, g in zip(params, ref_grads):
        torch.testing.assert_close(p.grad, g, rtol=1e-4, atol=1e-6)


def test_mechanism_terms_accumulate_into_the_flat_gradient():
    ppo, mb = learner(), batch(1)
    extra = lambda: 3.0 * ppo.actor.log_std.pow(2).sum() + ppo.actor.mean[0].weight.sum()  # noqa: E731
    params = [p for net in (ppo.actor, ppo.reward_critic, ppo.cost_critic) for p in net.parameters()]
    loss_pi, loss_v, loss_c = ppo_loss(ppo, mb, 0.2)
    ref = torch.autograd.grad(loss_pi + loss_v + loss_c + extra(), params)
    ppo.nets.ppo_gradients(mb, 0.2)
    extra().backward()
    for p, g in zip(params, ref):
        torch.testing.assert_close(p.grad, g, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("placement", ["after_clip", "in_loss"])
@pytest.mark.parametrize("grad_clip", ["per_network", "joint"])
def test_fused_steps_equal_clip_grad_norm_and_torch_adam(grad_clip, placement):
    """after_clip: torch's Adam(weight_decay=2c) on the clipped gradient. in_loss (the paper's code,
    OmniSafe): loss += c * sum(w^2) over the critics, then the clip, then Adam without decay. The
    clip binds here (max_grad_norm 0.5)."""
    ppo = learner(max_grad_norm=0.5, critic_lr=1e-3, critic_l2=1e-2, grad_clip=grad_clip,
                  critic_l2_placement=placement)
    nets = [ppo.actor, ppo.reward_critic, ppo.cost_critic]
    ref_nets = [copy.deepcopy(net) for net in nets]
    ref_opt = torch.optim.Adam([
        {"params": list(ref_nets[0].parameters()), "lr": 3e-4},
        {"params": [*ref_nets[1].parameters(), *ref_nets[2].parameters()], "lr": 1e-3,
         "weight_decay": 2e-2 if placement == "after_clip" else 0.0}])
    ref_ppo = copy.copy(ppo)
    ref_ppo.actor, ref_ppo.reward_critic, ref_ppo.cost_critic = ref_nets
    for i in range(5):
        mb = batch(10 + i)
        loss = sum(ppo_loss(ref_ppo, mb, 0.2))
        if placement == "in_loss":
            loss = loss + 1e-2 * sum(p.pow(2).sum() for net in ref_nets[1:] for p in net.parameters())
        ref_opt.zero_grad()
        loss.backward()
        if grad_clip == "joint":  # the paper's code: clip_grad_norm_(policy.parameters())
            torch.nn.utils.clip_grad_norm_([p for net in ref_nets for p in net.parameters()], 0.5)
        for net in ref_nets if grad_clip == "per_network" else ():
            torch.nn.utils.clip_grad_norm_(net.parameters(), 0.5)  # the clip binds: norms are larger
        ref_opt.step()
        ppo.nets.ppo_gradients(mb, 0.2)
        ppo.nets.step()
    for net, ref in zip(nets, ref_nets):
        for p, q in zip(net.parameters(), ref.parameters()):
            torch.testing.assert_close(p, q, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("max_grad_norm,same", [(1e6, True), (0.05, False)])
def test_the_l2_placements_part_only_where_the_clip_binds(max_grad_norm, same):
    """Unclipped, the L2 term's gradient is the same wherever it enters; clipped, in_loss scales
    it with the data's gradient, while after_clip adds it whole, so the critics part."""
    runs = {}
    for placement in ("after_clip", "in_loss"):
        ppo = learner(max_grad_norm=max_grad_norm, critic_l2=1e-2, grad_clip="joint",
                      critic_l2_placement=placement)
        for i in range(5):
            ppo.nets.ppo_gradients(batch(40 + i), 0.2)
            ppo.nets.step()
        runs[placement] = ppo.nets.params.clone()
    critics = slice(ppo.nets.segment, None)
    close = torch.allclose(runs["after_clip"][critics], runs["in_loss"][critics], rtol=1e-5, atol=1e-7)
    assert close == same
    if not same:  # after_clip's whole decay pulls the critics' weights further toward 0
        assert runs["after_clip"][critics].norm() < runs["in_loss"][critics].norm()


def test_an_unknown_critic_l2_placement_is_refused_naming_the_key():
    with pytest.raises(ValueError, match=r"algo\.critic_l2_placement='adam'.*allowed: after_clip, in_loss"):
        learner(critic_l2_placement="adam")


def test_a_masked_step_is_torch_adam_on_the_masked_gradient_and_leaves_frozen_entries_alone():
    """PackNet's mask: the frozen entries' gradient is zeroed before the norm is clipped, so the
    free entries step as torch's Adam does on the masked gradient (with its clip binding)."""
    ppo = learner(max_grad_norm=0.5)
    mask = (torch.arange(ppo.nets.segment) % 3 != 0).float()
    ppo.nets.actor_grad_mask = mask
    ref_actor = copy.deepcopy(ppo.actor)
    ref_opt = torch.optim.Adam(ref_actor.parameters(), lr=3e-4)
    ref_ppo = copy.copy(ppo)
    ref_ppo.actor = ref_actor
    frozen = ppo.nets.actor_params[mask == 0].clone()
    for i in range(5):
        mb = batch(20 + i)
        loss_pi, _, _ = ppo_loss(ref_ppo, mb, 0.2)
        ref_opt.zero_grad()
        loss_pi.backward()
        offset = 0
        for p in ref_actor.parameters():  # zero the frozen entries' gradient, then clip
            p.grad.mul_(mask[offset:offset + p.numel()].view_as(p))
            offset += p.numel()
        torch.nn.utils.clip_grad_norm_(ref_actor.parameters(), 0.5)
        ref_opt.step()
        ppo.nets.ppo_gradients(mb, 0.2)
        ppo.nets.step()
    assert torch.equal(ppo.nets.actor_params[mask == 0], frozen)
    for p, q in zip(ppo.actor.parameters(), ref_actor.parameters()):
        torch.testing.assert_close(p, q, rtol=1e-4, atol=1e-6)


def test_a_critic_only_step_leaves_the_actor_untouched():
    ppo, mb = learner(), batch(2)
    actor_before = [p.detach().clone() for p in ppo.actor.parameters()]
    critic_before = [p.detach().clone() for p in ppo.reward_critic.parameters()]
    loss_v, loss_c = ppo.critic_losses(mb)
    ppo.gradient_step(loss_v + loss_c, networks=CRITICS)
    assert all(torch.equal(p, q) for p, q in zip(ppo.actor.parameters(), actor_before))
    assert not all(torch.equal(p, q) for p, q in zip(ppo.reward_critic.parameters(), critic_before))


def test_modules_see_the_flat_buffer_and_round_trip_their_state():
    ppo, mb = learner(), batch(3)
    before = ppo.actor.mean(mb["obs"]).detach()
    ppo.nets.params[:ppo.nets.segment].add_(0.01)  # the actor's' parameters are views of this buffer
    assert not torch.allclose(ppo.actor.mean(mb["obs"]), before)
    state = copy.deepcopy(ppo.state_dict())
    ppo.nets.ppo_gradients(mb, 0.2)
    ppo.nets.step()
    fresh = learner()
    fresh.load_state_dict(state)
    fresh.load_state_dict(copy.deepcopy(ppo.state_dict()))
    torch.testing.assert_close(fresh.nets.params, ppo.nets.params)
    torch.testing.assert_close(fresh.nets.exp_avg, ppo.nets.exp_avg)
    assert fresh.nets.steps == ppo.nets.steps == [1, 1, 1]
    storage = fresh.nets.params.untyped_storage().data_ptr()
    assert all(p.untyped_storage().data_ptr() == storage for p in fresh.actor.parameters())  # aliased


def test_the_actor_segment_is_its_parameters_in_order():
    from safecrl.continual.ewc import flat_params

    ppo = learner((16, 8))
    torch.testing.assert_close(ppo.nets.actor_params, flat_params(ppo.actor).detach())
    ppo.nets.actor_grads.copy_(torch.arange(ppo.nets.segment, dtype=torch.float32))
    torch.testing.assert_close(torch.cat([p.grad.reshape(-1) for p in ppo.actor.parameters()]),
                               ppo.nets.actor_grads)


def test_fused_critic_gradients_equal_autograd_and_leave_the_actor_alone():
    ppo, mb = learner((32, 16)), batch(4)
    params = [p for net in (ppo.reward_critic, ppo.cost_critic) for p in net.parameters()]
    loss_v, loss_c = ppo.critic_losses(mb)
    ref = torch.autograd.grad(loss_v + loss_c, params)
    ppo.nets.actor_grads.fill_(7.0)
    losses = ppo.nets.critic_gradients(mb)
    torch.testing.assert_close(losses, torch.stack([loss_v, loss_c]).detach())
    for p, g in zip(params, ref):
        torch.testing.assert_close(p.grad, g, rtol=1e-4, atol=1e-6)
    assert torch.all(ppo.nets.actor_grads == 7.0)


def test_extra_surrogate_samples_join_the_actor_rows_only():
    ppo, mb = learner(), batch(5)
    extra = {k: v[:32] for k, v in batch(6).items() if k in ("obs", "act", "logp", "adv")}
    with torch.no_grad():
        extra["logp"] = ppo.actor.log_prob(extra["obs"], extra["act"]) + 0.3 * extra["logp"]
    params = [p for net in (ppo.actor, ppo.reward_critic, ppo.cost_critic) for p in net.parameters()]
    loss_pi, loss_v, loss_c = ppo_loss(ppo, mb, 0.2, extra=extra)
    ref_grads = torch.autograd.grad(loss_pi + loss_v + loss_c, params)
    out = ppo.nets.ppo_gradients(mb, 0.2, extra=extra)
    own_loss_pi, _, _ = ppo_loss(ppo, mb, 0.2)  # the logged loss is the minibatch's own
    torch.testing.assert_close(out[:3], torch.stack([own_loss_pi, loss_v, loss_c]).detach(),
                               rtol=1e-5, atol=1e-6)
    for p, g in zip(params, ref_grads):
        torch.testing.assert_close(p.grad, g, rtol=1e-4, atol=1e-6)


def test_replayed_targets_join_the_critics_rows_too():
    ppo, mb = learner(), batch(8)
    extra = {k: v[:40] for k, v in batch(9).items()}  # with ret_r and ret_c: the critics fit them too
    with torch.no_grad():
        extra["logp"] = ppo.actor.log_prob(extra["obs"], extra["act"]) + 0.3 * extra["logp"]
    params = [p for net in (ppo.actor, ppo.reward_critic, ppo.cost_critic) for p in net.parameters()]
    loss_pi, loss_v, loss_c = ppo_loss(ppo, mb, 0.2, extra=extra)
    ref_grads = torch.autograd.grad(loss_pi + loss_v + loss_c, params)
    out = ppo.nets.ppo_gradients(mb, 0.2, extra=extra)
    both = {k: torch.cat([mb[k], extra[k]]) for k in ("obs", "ret_r", "ret_c")}
    all_v, all_c = ppo.critic_losses(both)  # the critics' losses are means over all 104 rows
    torch.testing.assert_close(out[1:3], torch.stack([all_v, all_c]).detach(), rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(torch.stack([loss_v, loss_c]), torch.stack([all_v, all_c]))
    for p, g in zip(params, ref_grads):
        torch.testing.assert_close(p.grad, g, rtol=1e-4, atol=1e-6)
    ppo.nets.ppo_gradients(mb, 0.2, extra={k: v for k, v in extra.items() if not k.startswith("ret")})
    _, own_v, _ = ppo_loss(ppo, mb, 0.2)  # without targets, the same buffers: the critics' own rows
    critic_grads = torch.autograd.grad(own_v, list(ppo.reward_critic.parameters()))
    for p, g in zip(ppo.reward_critic.parameters(), critic_grads):
        torch.testing.assert_close(p.grad, g, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("hidden,activation", [((64, 64), "tanh"), ((32,), "relu")])
def test_the_closed_form_fisher_equals_per_sample_autograd(hidden, activation):
    from safecrl.continual.ewc import per_sample_fisher

    ppo, mb = learner(hidden, activation), batch(7)
    with torch.no_grad():
        ppo.actor.log_std.copy_(torch.tensor([-0.5, 0.0, 0.3]))
    weights = torch.rand(N)
    expected = per_sample_fisher(ppo.actor, mb["obs"], mb["act"], weights)  # torch.func reference
    torch.testing.assert_close(ppo.nets.actor_fisher(mb["obs"], mb["act"], weights), expected,
                               rtol=1e-4, atol=1e-7)


def test_the_gaussian_terms_and_their_gradients_equal_torch_distributions_and_autograd():
    g = torch.Generator().manual_seed(4)
    mean = torch.randn(N, ACT, generator=g, requires_grad=True)
    log_std = torch.tensor([-0.4, 0.1, 0.6], requires_grad=True)
    ref_mean, ref_log_std = torch.randn(N, ACT, generator=g), torch.tensor([0.2, -0.3, 0.0])
    act, logp_old = torch.randn(N, ACT, generator=g), torch.randn(N, generator=g)
    w = torch.randn(N, generator=g)
    new = torch.distributions.Normal(mean, log_std.exp())
    kl_ref = torch.distributions.kl_divergence(new, torch.distributions.Normal(ref_mean, ref_log_std.exp())).sum(-1)
    ratio_ref = torch.exp(new.log_prob(act).sum(-1) - logp_old)
    kl, kl_d_mean, kl_d_log_std = gaussian_kl_terms(mean.detach(), log_std.detach(), ref_mean, ref_log_std)
    ratio, r_d_mean, r_d_log_std = likelihood_ratio_terms(mean.detach(), log_std.detach(), act, logp_old)
    torch.testing.assert_close(kl, kl_ref.detach(), rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(ratio, ratio_ref.detach(), rtol=1e-5, atol=1e-6)
    for value, d_mean, d_log_std in ((kl_ref, kl_d_mean, w.sum() * kl_d_log_std),
                                     (ratio_ref, r_d_mean, w @ r_d_log_std)):
        ref_d_mean, ref_d_log_std = torch.autograd.grad((w * value).sum(), (mean, log_std), retain_graph=True)
        torch.testing.assert_close(w.unsqueeze(1) * d_mean, ref_d_mean, rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(d_log_std, ref_d_log_std, rtol=1e-5, atol=1e-6)


def test_rule_gradients_of_the_clipped_surrogate_equal_the_fused_ppo_gradients():
    """Any actor loss in closed form goes through the same batched pass: PPO's own, as a rule,
    gives ppo_gradients' gradient; without targets only the actor's rows are written."""
    ppo, mb = learner(), batch(2)
    with torch.no_grad():
        mb["logp"] = ppo.actor.log_prob(mb["obs"], mb["act"]) + 0.3 * mb["logp"]

    def unclipped(mean, log_std):  # -mean(ratio * adv): the surrogate with no clip
        ratio, d_mean, d_log_std = likelihood_ratio_terms(mean, log_std, mb["act"], mb["logp"])
        return -(ratio * mb["adv"]).mean(), -mb["adv"].unsqueeze(1) * d_mean / N, -(mb["adv"] @ d_log_std) / N

    expected = ppo.nets.ppo_gradients(mb, clip=1e6)
    reference = ppo.nets.grads.clone()
    losses = ppo.nets.rule_gradients(mb["obs"], unclipped, torch.stack([mb["ret_r"], mb["ret_c"]]))
    torch.testing.assert_close(losses[:3], expected[:3], rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(ppo.nets.grads, reference, rtol=1e-4, atol=1e-6)
    ppo.nets.grads.fill_(7.0)
    ppo.nets.rule_gradients(mb["obs"], unclipped)
    seg = ppo.nets.segment
    torch.testing.assert_close(ppo.nets.grads[:seg], reference[:seg], rtol=1e-4, atol=1e-6)
    assert bool((ppo.nets.grads[seg:] == 7.0).all())  # the critics' rows untouched
