"""Where the speed lives: the actor and both critics in one flat buffer, trained together.

At the sizes of this field (64-wide MLPs, minibatch 64) a training step costs per torch
operation, not per multiply-add, so the minibatch step is written to use few operations:

* ``FlatNetworks`` moves the parameters of the actor and the two critics into one flat
  tensor (and their gradients into another). The modules keep working as before, since
  their parameters become views of that storage, so autograd, ``state_dict`` and
  ``torch.func`` see ordinary parameters. Each network occupies an equal-sized segment
  (a critic's single output is row 0 of an output layer as wide as the action, the
  rest stays zero), so the three networks' layers are also one batched tensor each.
* ``ppo_gradients`` runs the three networks as one batched MLP and writes the gradient of
  PPO's clipped surrogate plus both critics' squared errors into the flat gradient, by
  hand (chain rule written out). ``safecrl.algos.ppo.ppo_loss`` is the same loss written
  for autograd; a test checks the two agree on losses and gradients.
* ``step`` clips each network's gradient norm and applies Adam (torch's formula, L2
  weight decay for the critics) on the flat tensors: a handful of operations in all.
* ``train_step`` is the whole minibatch step (the two above, plus a closed-form actor penalty
  and the finite check) in one call: compiled C++ (``fused_step.cpp``, built once per machine
  into torch's extension cache, for every shape: ``safecrl/algos/compiled.py``) when ``compile``
  allows and a C++ compiler is there, else the eager path. At these sizes eager pays ~60 dispatched torch operations per
  step; the compiled step pays a few BLAS calls and plain loops. Its tanh (``compiled_tanh``) is
  a rational function within 6 float ulps of tanh, several times cheaper than ATen's (MKL's), which
  had been a third of the step; ``aten`` keeps MKL's rounding. Its matrix products
  (``compiled_matmul``) are oneDNN's brgemm micro-kernels, each net's product on its own, 2-5x
  MKL's ``sgemm`` at these sizes, and so are PPO's KL check's (``actor_means``); rollout
  inference (a few rows per step) then runs as plain loops, each output's sum in input order
  (several times cheaper than ATen's calls there). ``aten`` keeps ATen's batched products, the
  actor module in the KL check and ATen's products in rollout inference (MKL's rounding).

* ``rule_gradients`` takes any actor loss given in closed form of the actor's outputs (a
  mechanism's own surrogate: FOCOPS, CUP's projection) through the same batched pass; the
  Gaussian policy's terms such losses are built of, with their gradients, are
  ``gaussian_kl_terms`` and ``likelihood_ratio_terms`` (``safecrl/algos/gaussian.py``).

Gradients from any other loss (a mechanism's extra actor term, TRPO's critic regression)
reach the flat gradient through ordinary ``backward()``, which accumulates into the views.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from safecrl.algos.compiled import compiled_step_kernel, loaded_kernel
from safecrl.algos.gaussian import LOG_2PI

CRITICS = slice(1, 3)  # rows of the flat tensors: 0 actor, 1 reward critic, 2 cost critic
# per_network: each network's gradient norm clipped on its own (OmniSafe); joint: one norm over
# every network stepped together (the paper's code: clip_grad_norm_(policy.parameters()))
GRAD_CLIPS = ("per_network", "joint")
# where the critics' L2 term c*|w|^2 enters: after_clip, as torch's Adam(weight_decay=2c) adds it
# to the clipped gradient; in_loss, as a term of the loss (the paper's code and OmniSafe), so its
# gradient is clipped with the rest. They differ only where the clip binds: there, after_clip's
# decay outweighs the critics' clipped data gradient.
CRITIC_L2_PLACEMENTS = ("after_clip", "in_loss")
# the compiled step's tanh: a rational function (within 6 float ulps, several times cheaper than
# MKL's on these CPUs) or ATen's (MKL's vector tanh: the rounding of runs before 2026-12-24, and
# of the eager path)
COMPILED_TANHS = ("rational", "aten")
# the compiled minibatch and critic steps' matrix products, and the KL check's actor forward:
# oneDNN's brgemm micro-kernels (1.3-1.6x faster steps than MKL's sgemm at these sizes, another
# summation order in some shapes; the KL check's forward compiled, with the compiled tanh) or
# ATen's (MKL's products, the actor module in the KL check: the rounding of runs made before
# commit 699b228, 2026-12-24). Under brgemm rollout inference (a few rows a step) runs as plain
# loops over weights transposed once per collect, each output's sum in input order (ATen's calls
# cost several times the arithmetic there; the bootstrap values, once per collect or time-out,
# keep the batched forward); under aten through ATen's products.
COMPILED_MATMULS = ("brgemm", "aten")


def _linears(module: nn.Module) -> list[nn.Linear]:
    return [m for m in module.modules() if isinstance(m, nn.Linear)]


def unpack_policy_step(packed, act_dim: int) -> tuple:
    """``FlatNetworks.policy_step``'s columns as (action, mean, log-prob, reward value, cost
    value): views, no copies (of a tensor or its NumPy array alike)."""
    a = act_dim
    return packed[:, :a], packed[:, a:2 * a], packed[:, 2 * a], packed[:, 2 * a + 1], packed[:, 2 * a + 2]


class FlatNetworks:
    """Actor and critics sharing one flat parameter tensor, one flat gradient, one Adam."""

    def __init__(self, actor: nn.Module, reward_critic: nn.Module, cost_critic: nn.Module,
                 lrs: tuple[float, float], critic_weight_decay: float, max_grad_norm: float,
                 activation: str, betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8,
                 grad_clip: str = "per_network", critic_l2_placement: str = "after_clip",
                 compile: bool | str = False, compiled_tanh: str = "rational",
                 compiled_matmul: str = "brgemm"):
        if grad_clip not in GRAD_CLIPS:
            raise ValueError(f"algo.grad_clip={grad_clip!r}: allowed: {', '.join(GRAD_CLIPS)}")
        if critic_l2_placement not in CRITIC_L2_PLACEMENTS:
            raise ValueError(f"algo.critic_l2_placement={critic_l2_placement!r}: allowed: "
                             f"{', '.join(CRITIC_L2_PLACEMENTS)}")
        if compiled_tanh not in COMPILED_TANHS:
            raise ValueError(f"algo.compiled_tanh={compiled_tanh!r}: allowed: {', '.join(COMPILED_TANHS)}")
        if compiled_matmul not in COMPILED_MATMULS:
            raise ValueError(f"algo.compiled_matmul={compiled_matmul!r}: allowed: {', '.join(COMPILED_MATMULS)}")
        self.grad_clip = grad_clip
        self.l2_in_loss = critic_l2_placement == "in_loss"
        self.act_dim = actor.log_std.numel()
        self.activation = activation
        # the compiled step's activation code (fused_step.cpp's Activation)
        self._activation_code = 0 if activation != "tanh" else (2 if compiled_tanh == "rational" else 1)
        self._matmul_code = 1 if compiled_matmul == "brgemm" else 0  # fused_step.cpp's Matmul
        layers = [_linears(net) for net in (actor, reward_critic, cost_critic)]
        # layer shapes of the actor; the critics match except their 1-row output layer
        shapes = [(lin.out_features, lin.in_features) for lin in layers[0]]
        # segment layout, in actor.parameters() order: log_std, then each layer's weight and bias
        offsets, size = [], self.act_dim
        for out_f, in_f in shapes:
            offsets.append((size, size + out_f * in_f))  # weight, bias
            size += out_f * in_f + out_f
        self.segment = size
        self.params = torch.zeros(3 * self.segment)
        self.grads = torch.zeros(3 * self.segment)

        def view(flat, net, offset, shape):
            return flat.as_strided(shape, (shape[-1], 1) if len(shape) == 2 else (1,),
                                   net * self.segment + offset)

        with torch.no_grad():
            for net, net_layers in enumerate(layers):
                for lin, (w_off, b_off) in zip(net_layers, offsets):
                    for p, off in ((lin.weight, w_off), (lin.bias, b_off)):
                        target = view(self.params, net, off, tuple(p.shape))
                        target.copy_(p)
                        p.data = target  # the module's parameter now lives in the flat buffer
                        p.grad = view(self.grads, net, off, tuple(p.shape))
            log_std = actor.log_std
            target = view(self.params, 0, 0, (self.act_dim,))
            target.copy_(log_std)
            log_std.data = target
            log_std.grad = view(self.grads, 0, 0, (self.act_dim,))

        # the same storage seen as one batched tensor per layer: (3, out, in) and (3, 1, out)
        def stacked(flat):
            return [(flat.as_strided((3, o, i), (self.segment, i, 1), w),
                     flat.as_strided((3, 1, o), (self.segment, o, 1), b))
                    for (o, i), (w, b) in zip(shapes, offsets)]

        self.layers, self.layer_grads = stacked(self.params), stacked(self.grads)
        self.shapes, self.offsets = shapes, offsets
        self.weights_t = [w.transpose(1, 2) for w, _ in self.layers]  # (3, in, out) views
        # the actor's segment is its parameters in actor.parameters() order, with no padding
        self.actor_params, self.actor_grads = self.params[:self.segment], self.grads[:self.segment]
        self.log_std = self.params[:self.act_dim]
        self.log_std_grad = self.grads[:self.act_dim]

        # Adam state, one row per network
        self.lr = [lrs[0], lrs[1], lrs[1]]
        self.weight_decay = torch.tensor([[0.0], [critic_weight_decay], [critic_weight_decay]])
        self.betas, self.eps, self.max_grad_norm = betas, eps, max_grad_norm
        self.exp_avg = torch.zeros(3, self.segment)
        self.exp_avg_sq = torch.zeros(3, self.segment)
        self.steps = [0, 0, 0]
        self._consts: dict[float, torch.Tensor] = {}
        self.compiled = compiled_step_kernel(compile) is not None  # (a module: not kept, it won't copy)
        # the compiled step's per-layer views: weights, biases, and the gradient's
        self._views = ([w for w, _ in self.layers], [b for _, b in self.layers],
                       [w for w, _ in self.layer_grads], [b for _, b in self.layer_grads])
        self._weight_decay = self.weight_decay.view(-1).tolist()
        self._no_penalty = torch.empty(0)
        self._minibatch_step = None  # the compiled step's bound arguments (_bind_minibatch_step)
        # 0/1 over the actor's segment (None: all trainable): frozen entries' gradient is zeroed
        # before clipping and Adam, in every step (the mechanisms' actor_gradient_mask)
        self.actor_grad_mask: torch.Tensor | None = None
        self._stat_scales: dict[int, torch.Tensor] = {}
        self._grad_out: dict[int, torch.Tensor] = {}  # per minibatch size; critics' padding stays 0

    # --- gradients -------------------------------------------------------------------------
    def zero_grad(self) -> None:
        self.grads.zero_()

    def const(self, value: float) -> torch.Tensor:
        """``value`` as a cached 0-dim float32 tensor: an op with a Python float operand
        first converts it to a tensor (~3 us, as much as the op itself at these sizes)."""
        tensor = self._consts.get(value)
        if tensor is None:
            tensor = self._consts[value] = torch.tensor(value, dtype=torch.float32)
        return tensor

    def _forward(self, obs: torch.Tensor, nets: slice) -> list[torch.Tensor]:
        """The chosen networks as one batched MLP: every layer's activations, then the output."""
        hidden = [obs.expand(len(range(3)[nets]), *obs.shape)]
        for (_, b), w_t in zip(self.layers[:-1], self.weights_t):
            pre = torch.baddbmm(b[nets], hidden[-1], w_t[nets])
            hidden.append(pre.tanh_() if self.activation == "tanh" else pre.relu_())
        hidden.append(torch.baddbmm(self.layers[-1][1][nets], hidden[-1], self.weights_t[-1][nets]))
        return hidden

    def _backward(self, grad_out: torch.Tensor, hidden: list[torch.Tensor], nets: slice) -> None:
        """Chain rule from the outputs' gradient back through the layers, into the flat gradient."""
        c = self.const
        for layer in range(len(self.layers) - 1, -1, -1):
            gw, gb = self.layer_grads[layer]
            gw[nets].copy_(torch.bmm(grad_out.transpose(1, 2), hidden[layer]))
            torch.sum(grad_out, 1, keepdim=True, out=gb[nets])
            if layer:
                h = hidden[layer]
                grad_out = torch.bmm(grad_out, self.layers[layer][0][nets])
                if self.activation == "tanh":
                    grad_out.mul_(torch.addcmul(c(1.0), h, h, value=-1.0))  # tanh' = 1 - h^2
                else:
                    grad_out.masked_fill_(h <= c(0.0), 0.0)

    def _output_grad(self, key: tuple, like: torch.Tensor) -> torch.Tensor:
        """A reused zero buffer for the outputs' gradient; the critics' padding columns stay 0."""
        buffer = self._grad_out.get(key)
        if buffer is None:
            buffer = self._grad_out[key] = torch.zeros_like(like)
        return buffer

    def ppo_gradients(self, mb: dict[str, torch.Tensor], clip: float, entropy_coef: float = 0.0,
                      extra: dict[str, torch.Tensor] | None = None) -> torch.Tensor:
        """Write d(loss_pi + loss_v + loss_c)/d(params) into the flat gradient (replacing it).

        Same loss as ``ppo_loss``; ``extra`` samples join the actor's rows, and the critics' too
        when they carry ``ret_r`` and ``ret_c`` (replayed targets: the critics' losses are then
        means over both). Returns (loss_pi, loss_v, loss_c, clip fraction); loss_pi and the clip
        fraction over the minibatch's own samples.
        """
        c = self.const
        obs, act, logp, adv = mb["obs"], mb["act"], mb["logp"], mb["adv"]
        n = obs.shape[0]
        if extra is not None:  # one batched pass over both; the critics' rows past n get no gradient
            obs, act, logp, adv = (torch.cat([x, extra[k]]) for x, k in
                                   ((obs, "obs"), (act, "act"), (logp, "logp"), (adv, "adv")))
        own = slice(0, n)
        everything = slice(0, 3)
        targets = torch.stack([mb["ret_r"], mb["ret_c"]])
        if extra is not None and "ret_r" in extra:  # the critics regress on the replayed targets too
            targets = torch.cat([targets, torch.stack([extra["ret_r"], extra["ret_c"]])], dim=1)
        critic_rows = slice(0, targets.shape[1])
        m = critic_rows.stop
        hidden = self._forward(obs, everything)
        out = hidden.pop()
        mean = out[0]
        err = out[1:, critic_rows, 0] - targets  # critics' errors

        # the clipped surrogate; log pi = -z^2/2 - sum(log_std) - const, z = (a - mean) / std
        inv_std = torch.exp(-self.log_std)
        z = (act - mean) * inv_std
        normalizer = self.log_std.sum() + c(0.5 * LOG_2PI * self.act_dim)
        ratio = torch.exp(-torch.add(logp + normalizer, (z * z).sum(-1), alpha=0.5))
        ratio_clipped = torch.clamp(ratio, 1 - clip, 1 + clip)
        surr, surr_clipped = ratio * adv, ratio_clipped * adv

        # gradients with respect to the outputs: d loss_pi / d log pi = -ratio * adv / n where
        # min() picks the unclipped term (ties count: there both terms carry the gradient)
        d_log_prob = torch.where(surr <= surr_clipped, surr, c(0.0)) * c(-1.0 / n)
        grad_out = self._output_grad(("all", n, obs.shape[0], m), out)
        torch.mul(d_log_prob.unsqueeze(1) * z, inv_std, out=grad_out[0])
        torch.mul(err, c(2.0 / m), out=grad_out[1:, critic_rows, 0])
        log_std_grad = d_log_prob @ torch.addcmul(c(-1.0), z, z)  # d log pi / d log_std = z^2 - 1
        self.log_std_grad.copy_(log_std_grad - c(entropy_coef) if entropy_coef else log_std_grad)
        self._backward(grad_out, hidden, everything)

        with torch.no_grad():  # logged values: sums over the minibatch, then one multiply
            squared = (err * err).sum(1)
            stats = torch.cat([torch.minimum(surr[own], surr_clipped[own]).sum().view(1),
                               squared if m == n else squared * (n / m),
                               (ratio_clipped[own] != ratio[own]).sum().view(1)]) * self._stat_scale(n)
            if entropy_coef:
                stats[0] -= entropy_coef * (self.log_std + 0.5 * (1.0 + LOG_2PI)).sum()
            return stats

    def rule_gradients(self, obs: torch.Tensor, rule, targets: torch.Tensor | None = None) -> torch.Tensor:
        """Write the gradient of an actor loss given in closed form into the flat gradient, and
        with ``targets`` ([2, m]: reward and cost returns of obs's first m rows) both critics'
        squared errors too (all three networks' rows replaced; without targets, the actor's).

        ``rule(mean, log_std)`` gets the actor's means on ``obs`` ([rows, A], no graph) and its
        log-std, and returns (loss, d loss / d mean, d loss / d log_std). Returns (loss,
        loss_v, loss_c, 0), the critics' 0 without targets."""
        c = self.const
        nets = slice(0, 3) if targets is not None else slice(0, 1)
        hidden = self._forward(obs, nets)
        out = hidden.pop()
        loss, d_mean, d_log_std = rule(out[0], self.log_std)
        m = 0 if targets is None else targets.shape[1]
        grad_out = self._output_grad(("rule", obs.shape[0], m), out)
        grad_out[0].copy_(d_mean)
        stats = torch.zeros(4)
        if targets is not None:
            err = out[1:, :m, 0] - targets
            torch.mul(err, c(2.0 / m), out=grad_out[1:, :m, 0])
            stats[1:3] = (err * err).mean(1)
        self.log_std_grad.copy_(d_log_std)
        self._backward(grad_out, hidden, nets)
        stats[0] = loss.detach()
        return stats

    @property
    def kernel(self):
        """The compiled step's extension, or None: the eager step."""
        return loaded_kernel() if self.compiled else None

    def train_step(self, mb: dict[str, torch.Tensor], clip: float, entropy_coef: float = 0.0,
                   extra: dict[str, torch.Tensor] | None = None,
                   penalty_grad: torch.Tensor | None = None) -> tuple[torch.Tensor, bool]:
        """One whole minibatch step: PPO's gradient (as ``ppo_gradients``), plus the actor's
        closed-form ``penalty_grad``, then (if every value is finite) clipping and Adam on all
        three networks (as ``step``). Returns (loss_pi, loss_v, loss_c, clip fraction) and
        whether the step was taken; a non-finite step leaves every parameter untouched."""
        if self.kernel is None:
            losses = self.ppo_gradients(mb, clip, entropy_coef, extra)
            if penalty_grad is not None:
                self.actor_grads.add_(penalty_grad)
            ok = bool(torch.isfinite(self.grads.sum() + losses.sum()))
            if ok:
                self.step()
            return losses, ok
        n = mb["obs"].shape[0]
        samples = {k: mb[k] for k in ("obs", "act", "logp", "adv", "ret_r", "ret_c")}
        if extra is not None:  # actor rows; critic rows too when they carry targets
            samples.update({k: torch.cat([samples[k], extra[k]]) for k in extra if k in samples})
        return self._compiled_step(samples, n, penalty_grad, clip, entropy_coef, critics_only=False)

    def critic_step(self, mb: dict[str, torch.Tensor]) -> tuple[torch.Tensor, bool]:
        """The critics' regression step of a trust-region base: ``critic_gradients``, then (if
        finite) ``step(CRITICS)``; the actor is left alone. Returns (loss_v, loss_c) and whether
        the step was taken."""
        if self.kernel is None:
            losses = self.critic_gradients(mb)
            ok = bool(torch.isfinite(self.grads.sum() + losses.sum()))
            if ok:
                self.step(CRITICS)
            return losses, ok
        obs = mb["obs"]
        unused = torch.empty(obs.shape[0])
        samples = {"obs": obs, "act": torch.empty(obs.shape[0], self.act_dim), "logp": unused,
                   "adv": unused, "ret_r": mb["ret_r"], "ret_c": mb["ret_c"]}
        losses, ok = self._compiled_step(samples, obs.shape[0], None, 0.0, 0.0, critics_only=True)
        return losses[1:3], ok

    def _compiled_step(self, samples, n, penalty_grad, clip, entropy_coef, critics_only):
        step = self._minibatch_step or self._bind_minibatch_step()
        losses, ok = step.step(
            samples["obs"], samples["act"], samples["logp"], samples["adv"], samples["ret_r"], samples["ret_c"], n,
            self._no_penalty if penalty_grad is None else penalty_grad,
            self._no_penalty if self.actor_grad_mask is None else self.actor_grad_mask,
            clip, entropy_coef, self.lr, self.steps, critics_only)
        if ok:
            actor, critic, cost_critic = self.steps
            self.steps = [actor + (not critics_only), critic + 1, cost_critic + 1]
        return losses, ok

    def _bind_minibatch_step(self):
        """The compiled step with what stays for the networks' life bound once (the flat
        buffers, the layers' views, the optimiser's constants; ``fused_step.cpp``'s
        ``MinibatchStep``); not copied with the networks (``__getstate__``), bound again on use."""
        self._minibatch_step = self.kernel.MinibatchStep(
            self.params, self.grads, self.exp_avg, self.exp_avg_sq, *self._views, self.segment, self.act_dim,
            self._activation_code, self.max_grad_norm, self.grad_clip == "joint", self.l2_in_loss,
            self._weight_decay, *self.betas, self.eps, self._matmul_code)
        return self._minibatch_step

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_minibatch_step"] = None  # a pybind object does not copy: bound again on first use
        return state

    @torch.no_grad()
    def policy_step(self, obs: torch.Tensor) -> torch.Tensor:
        """A rollout step's policy work for a batch of normalised observations, packed in one
        (rows, 2A + 3) tensor: the actions (mean + std * noise, noise from torch's generator),
        the means, the log-probabilities (z is the noise) and the two critics' values
        (``unpack_policy_step`` names them). Compiled: one call; eager: the batched forward and
        the closed-form log-prob."""
        if self.kernel is not None:
            return self.kernel.policy_step(self._views[0], self._views[1], self.log_std, obs,
                                           self._activation_code, self._matmul_code)
        noise = torch.randn(obs.shape[0], self.act_dim)
        out = self._forward(obs, slice(0, 3))[-1]
        mean = out[0]
        logp = -0.5 * noise.pow(2).sum(-1) - self.log_std.sum() - 0.5 * LOG_2PI * self.act_dim
        return torch.cat([mean + self.log_std.exp() * noise, mean, logp[:, None], out[1:, :, 0].T], 1)

    def rollout_stepper(self, env_obs, buf, normalizer, learning: bool):
        """The compiled rollout step (``fused_step.cpp``'s ``RolloutStepper``): each ``step(t, n)``
        normalises ``env_obs`` (the vector env's (N, D) float64 observations, read in place) as
        ``normalizer`` does (its statistics first updated with the first n rows when
        ``learning``), runs ``policy_step`` on all N rows and writes ``buf``'s row t (observations
        raw and normalised, actions, means, log-probs, both values): the same values as those
        calls, one call per step. The normaliser's mean and variance are updated in place (fresh
        copies first, so no other holder of them sees a change); its count is the stepper's
        ``count`` until the caller writes it back. None where it does not apply: no compiled
        step, observations not float64 or not the buffer's shape (the calls then raise their own
        error), or one entry per row with several copies (NumPy sums such a column pairwise)."""
        if self.kernel is None or env_obs.dtype.name != "float64" or not env_obs.flags.c_contiguous \
                or env_obs.shape != buf.obs.shape[1:] or (env_obs.shape[1] < 2 and buf.num_envs > 1):
            return None
        on = normalizer is not None
        if on:
            normalizer.mean, normalizer.var = normalizer.mean.copy(), normalizer.var.copy()
        empty = torch.zeros(0, dtype=torch.float64)
        clip = math.nan if not on or normalizer.clip is None else float(normalizer.clip)
        return self.kernel.RolloutStepper(
            self._views[0], self._views[1], self.log_std, self._activation_code, self._matmul_code,
            torch.from_numpy(env_obs), on,
            torch.from_numpy(normalizer.mean) if on else empty, torch.from_numpy(normalizer.var) if on else empty,
            float(normalizer.count) if on else 0.0, float(normalizer.eps) if on else 0.0, clip, bool(learning),
            *(torch.from_numpy(a) for a in (buf.obs, buf.raw_obs, buf.act, buf.act_mean, buf.logp,
                                            buf.value_r, buf.value_c)))

    @torch.no_grad()
    def actor_means(self, obs: torch.Tensor) -> torch.Tensor | None:
        """The actor's means for a large batch of normalised observations (PPO's KL check over
        the epoch's batch) through the compiled forward (oneDNN's micro-kernels and the compiled
        tanh, several times faster than the module); None where the module computes them: no
        compiled step, or ``compiled_matmul=aten`` (the rounding of runs made before commit
        699b228, 2026-12-24)."""
        if self.kernel is None or self._matmul_code == 0:
            return None
        return self.kernel.actor_means(self._views[0], self._views[1], obs, self._activation_code)

    @torch.no_grad()
    def values(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Both critics' values for a batch of normalised observations."""
        if self.kernel is not None:
            out = self.kernel.forward(self._views[0], self._views[1], obs, self._activation_code)
        else:
            out = self._forward(obs, slice(0, 3))[-1]
        return out[1, :, 0], out[2, :, 0]

    def critic_gradients(self, mb: dict[str, torch.Tensor]) -> torch.Tensor:
        """Write d(loss_v + loss_c)/d(critic params) into the flat gradient (the critics' rows;
        the actor's are left alone). Same losses as ``OnPolicyBase.critic_losses``; returns them."""
        n = mb["obs"].shape[0]
        hidden = self._forward(mb["obs"], CRITICS)
        out = hidden.pop()
        err = out[:, :, 0] - torch.stack([mb["ret_r"], mb["ret_c"]])
        grad_out = self._output_grad(("critics", n), out)
        torch.mul(err, self.const(2.0 / n), out=grad_out[:, :, 0])
        self._backward(grad_out, hidden, CRITICS)
        with torch.no_grad():
            return (err * err).mean(1)

    @torch.no_grad()
    def actor_fisher(self, obs: torch.Tensor, act: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
        """(1/N) sum_n w_n (d log pi(a_n|s_n) / d theta)^2, flat in the actor's segment order.

        Closed form, no per-sample autograd: a linear layer's per-sample gradient is the outer
        product g_n h_n^T of its output gradient and input, so the weighted sum of its squares
        is (w * g^2)^T (h^2), one matrix product per layer."""
        actor = slice(0, 1)
        hidden = [h[0] for h in self._forward(obs, actor)]
        mean = hidden.pop()
        inv_std = torch.exp(-self.log_std)
        z = (act - mean) * inv_std
        fisher = torch.zeros(self.segment)
        fisher[:self.act_dim] = weights @ (z * z - 1.0).pow(2)  # d log pi / d log_std = z^2 - 1
        grad = z * inv_std  # d log pi / d mean, per sample
        w = weights.unsqueeze(1)
        for layer in range(len(self.layers) - 1, -1, -1):
            (weight, _), (out_f, _) = self.layers[layer], self.shapes[layer]
            w_off, b_off = self.offsets[layer]
            g2 = w * grad * grad
            fisher[w_off:b_off] = (g2.T @ (hidden[layer] * hidden[layer])).reshape(-1)
            fisher[b_off:b_off + out_f] = g2.sum(0)
            if layer:
                h = hidden[layer]
                grad = grad @ weight[0]
                grad = grad * (1.0 - h * h) if self.activation == "tanh" else grad * (h > 0)
        return fisher / len(obs)

    def _stat_scale(self, n: int) -> torch.Tensor:
        """(-1/n, 1/n, 1/n, 1/n): turns the sums above into loss_pi, loss_v, loss_c, clip fraction."""
        if n not in self._stat_scales:
            self._stat_scales[n] = torch.tensor([-1.0, 1.0, 1.0, 1.0]) / n
        return self._stat_scales[n]

    # --- the optimiser ---------------------------------------------------------------------
    @torch.no_grad()
    def step(self, networks: slice = slice(0, 3)) -> None:
        """Clip each network's gradient norm (or, ``grad_clip="joint"``, their joint norm) to
        ``max_grad_norm``, then one Adam step on the chosen networks (rows: 0 actor, 1 reward
        critic, 2 cost critic); others are left untouched, as torch's Adam leaves parameters
        without a gradient."""
        c = self.const
        if self.actor_grad_mask is not None and 0 in range(3)[networks]:
            self.actor_grads.mul_(self.actor_grad_mask)
        params = self.params.view(3, self.segment)[networks]
        grads = self.grads.view(3, self.segment)[networks]
        decay = self.weight_decay[networks]
        if self.l2_in_loss:  # the L2 term's gradient joins the data's before the clip; Adam adds none
            grads.addcmul_(params, decay)
            decay = torch.zeros_like(decay)
        if self.grad_clip == "joint":
            norms = torch.linalg.vector_norm(grads)
        else:
            norms = torch.linalg.vector_norm(grads, dim=1, keepdim=True)
        # the clip scales Adam's input, out of place: the flat gradient keeps the step's unclipped
        # one, as the compiled step leaves it (a mechanism's after_actor_step reads it)
        scale = torch.clamp(c(self.max_grad_norm) / (norms + c(1e-6)), max=1.0)

        # torch's Adam, with its bias corrections folded into two per-row coefficients:
        # p -= lr/bc1 * m / (sqrt(v)/sqrt(bc2) + eps) = (lr*sqrt(bc2)/bc1) * m / (sqrt(v) + eps*sqrt(bc2))
        beta1, beta2 = self.betas
        rows = range(3)[networks]
        for row in rows:
            self.steps[row] += 1
        bc1 = [1.0 - beta1 ** self.steps[row] for row in rows]
        bc2_sqrt = [math.sqrt(1.0 - beta2 ** self.steps[row]) for row in rows]
        coefs = torch.tensor([[self.lr[row] * s / b, self.eps * s] for row, s, b in zip(rows, bc2_sqrt, bc1)])
        grad = (grads * scale).addcmul(params, decay)
        m, v = self.exp_avg[networks], self.exp_avg_sq[networks]
        m.lerp_(grad, 1.0 - beta1)
        v.lerp_(grad * grad, 1.0 - beta2)
        params.addcdiv_(m * coefs[:, :1], v.sqrt().add_(coefs[:, 1:]), value=-1.0)

    @torch.no_grad()
    def clear_actor_moments(self, where: torch.Tensor) -> None:
        """Zero Adam's moments of the actor's entries where ``where`` is true: with their gradient
        masked to 0 from now on, they stay exactly where they are."""
        self.exp_avg[0].masked_fill_(where, 0.0)
        self.exp_avg_sq[0].masked_fill_(where, 0.0)

    def state_dict(self) -> dict:
        return {"exp_avg": self.exp_avg.clone(), "exp_avg_sq": self.exp_avg_sq.clone(),
                "steps": list(self.steps), "lr": list(self.lr)}

    def load_state_dict(self, state: dict) -> None:
        self.exp_avg.copy_(state["exp_avg"])
        self.exp_avg_sq.copy_(state["exp_avg_sq"])
        self.steps, self.lr = list(state["steps"]), list(state["lr"])
