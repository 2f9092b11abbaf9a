"""The on-policy base every algorithm shares.

It owns the actor, the reward and cost critics, observation normalisation, the rollout,
advantages (GAE for reward and cost) and the critic updates, and it calls the mechanisms'
hooks (see ``hooks.py``) at fixed points. A subclass supplies the policy update
(``_optimize``): PPO's clipped surrogate here, TRPO's natural-gradient step elsewhere.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np
import torch

from safecrl.algos.buffer import RolloutBuffer
from safecrl.algos.fused import FlatNetworks, unpack_policy_step
from safecrl.algos.hooks import IncompatibleMechanism, Mechanism, NumericalFault, TaskInfo, TaskView, UpdateStats
from safecrl.algos.networks import Critic, GaussianActor, RunningNormalizer, normalize_per_step
from safecrl.algos.settings import (EpisodeStats, Networks, Optimization, Returns, Rollout, Schedule, setting_keys,
                                    split_keys)
from safecrl.finite import all_finite




class OnPolicyBase:
    # hooks that only some bases call (and the base to use instead); a mechanism that
    # overrides one needs such a base
    OPTIONAL_HOOKS = {"trust_region_step": "a trust-region base: algo=cpo or algo=trpo",
                      "surrogate_loss": "the PPO base, e.g. algo=ppo",
                      "surrogate_gradient": "the PPO base, e.g. algo=ppo"}
    optional_hooks_called: tuple[str, ...] = ()

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        act_low: np.ndarray,
        act_high: np.ndarray,
        mechanisms: list[Mechanism] = (),
        total_steps: int = 1,
        seed: int = 0,
        *,
        schedule: Schedule = Schedule(),
        networks: Networks = Networks(),
        optimization: Optimization = Optimization(),
        returns: Returns = Returns(),
        rollout: Rollout = Rollout(),
        episodes: EpisodeStats = EpisodeStats(),
    ):
        torch.manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.act_low, self.act_high = np.asarray(act_low), np.asarray(act_high)
        self.steps_per_epoch, self.update_iters = schedule.steps_per_epoch, schedule.update_iters
        self.batch_size = schedule.batch_size
        self.gamma, self.cost_gamma = returns.gamma, returns.cost_gamma
        self.gae_lambda, self.cost_gae_lambda = returns.gae_lambda, returns.cost_gae_lambda
        self.max_grad_norm = optimization.max_grad_norm
        self.actor_lr, self.lr_schedule = optimization.actor_lr, optimization.lr_schedule
        self.total_steps = max(1, int(total_steps))
        # a run cut short of a protocol (an ablation over its first tasks) keeps the protocol's decay
        horizon = optimization.lr_schedule_steps
        self.lr_schedule_steps = self.total_steps if horizon is None else max(1, int(horizon))
        self.action_clip = bool(rollout.action_clip)
        self.episode_window_scope, self.episode_stats = episodes.episode_window_scope, episodes.episode_stats
        self.timeout_bootstrap = returns.timeout_bootstrap

        hidden, activation, init = list(networks.hidden_sizes), networks.activation, networks.weight_init
        self.actor = GaussianActor(obs_dim, act_dim, hidden, activation, networks.log_std_init, init)
        self.reward_critic = Critic(obs_dim, hidden, activation, init)
        self.cost_critic = Critic(obs_dim, hidden, activation, init)
        # one flat buffer and one Adam for all three networks (fused.py); the weight decay 2c is
        # the gradient of the reference library's L2 term c*|w|^2 on the critics
        opt = optimization
        self.nets = FlatNetworks(self.actor, self.reward_critic, self.cost_critic,
                                 lrs=(opt.actor_lr, opt.critic_lr), critic_weight_decay=2 * opt.critic_l2,
                                 max_grad_norm=opt.max_grad_norm, activation=activation, grad_clip=opt.grad_clip,
                                 critic_l2_placement=opt.critic_l2_placement, compile=opt.compile,
                                 compiled_tanh=opt.compiled_tanh, compiled_matmul=opt.compiled_matmul)
        self.normalizer = RunningNormalizer(obs_dim, rollout.obs_clip) if rollout.obs_normalize else None
        # OmniSafe's (2023) RewardNormalize / CostNormalize: each step's value standardised by the
        # running mean and std of all steps so far, clipped to +-5; the critics and advantages
        # learn from these, the episode statistics and the mechanisms keep the env's own values
        self.reward_normalizer = RunningNormalizer(1, 5.0) if returns.reward_normalize else None
        self.cost_normalizer = RunningNormalizer(1, 5.0) if returns.cost_normalize else None

        self.mechanisms = list(mechanisms)
        self._check_hooks()
        # the mechanisms that follow every actor step (the base then keeps the parameters' change)
        self.actor_step_watchers = [m for m in self.mechanisms
                                    if type(m).after_actor_step is not Mechanism.after_actor_step]
        for mechanism in self.mechanisms:
            mechanism.bind(self)
        # the recent finished episodes (of the current task, or of the run: episode_window_scope)
        # as (return, cost, length)
        self.recent_episodes: deque[tuple[float, float, int]] = deque(maxlen=episodes.episode_window)
        # episode_stats="epoch_running_mean": the window's means at each episode end of this epoch
        self.epoch_window_means: list[list[float]] = []
        self.batch: dict[str, torch.Tensor] | None = None  # the epoch's batch, during its update
        self.rollout: RolloutBuffer | None = None  # the epoch's rollout, during its update
        self.epoch = 0
        self.global_step = 0
        self.last_batch: dict[str, torch.Tensor] | None = None
        self.seen_tasks: list[str] = []  # task names begun so far, in order
        self.on_nan = "stop"  # or "skip": drop the faulty step or update, count it, go on
        self.skipped = 0  # steps or updates dropped for non-finite values, this epoch

    @classmethod
    def from_config(cls, obs_dim: int, act_dim: int, act_low: np.ndarray, act_high: np.ndarray,
                    mechanisms: list[Mechanism] = (), total_steps: int = 1, seed: int = 0, **keys):
        """The learner of a preset's flat ``algo`` keys (the runner's way in): each key goes to
        its settings object (``settings.py``), the rest to the subclass's own arguments."""
        own_names, _ = cls._own_arguments()
        shadowed = sorted(own_names & setting_keys())
        if shadowed:  # the key would reach the base's settings and never the subclass
            raise TypeError(f"{cls.__name__}.__init__ takes {', '.join(shadowed)}, a key of the base's settings "
                            "(safecrl/algos/settings.py): rename the argument, or read the base's attribute")
        settings, own = split_keys(keys)
        return cls(obs_dim, act_dim, act_low, act_high, mechanisms, total_steps, seed, **settings, **own)

    @classmethod
    def _own_arguments(cls) -> tuple[set[str], bool]:
        """The keyword arguments the ``__init__`` of ``cls`` and its parents below this base
        name, and whether every one of them passes further keywords on (``**kwargs``)."""
        import inspect

        names, forwards = set(), True
        for klass in cls.__mro__[:cls.__mro__.index(OnPolicyBase)]:
            if "__init__" in klass.__dict__:
                params = inspect.signature(klass.__dict__["__init__"]).parameters.values()
                names |= {p.name for p in params if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)} - {"self"}
                forwards &= any(p.kind == p.VAR_KEYWORD for p in params)
        return names, forwards

    @classmethod
    def config_keys(cls) -> set[str]:
        """The ``algo`` keys this class accepts: its own ``__init__``'s keyword arguments and its
        parents', and the settings objects' fields where those pass keywords on to this base."""
        names, forwards = cls._own_arguments()
        return names | setting_keys() if forwards else names

    def _check_hooks(self) -> None:
        for hook, base in self.OPTIONAL_HOOKS.items():
            users = [m for m in self.mechanisms
                     if getattr(type(m), hook) is not getattr(Mechanism, hook)]
            names = ", ".join(type(m).__name__ for m in users)
            if users and hook not in self.optional_hooks_called:
                raise IncompatibleMechanism(
                    f"{names} needs the {hook} hook, which {type(self).__name__} does not call "
                    f"(use {base})")
            if len(users) > 1:
                raise IncompatibleMechanism(f"{names} all set the {hook} hook; only one may")
        for m in self.mechanisms:  # a closed form of no loss, or of a parent's loss: refused
            gradient_from, loss_from = (next(k for k in type(m).__mro__ if hook in vars(k))
                                        for hook in ("surrogate_gradient", "surrogate_loss"))
            if gradient_from is not Mechanism and (loss_from is Mechanism or not issubclass(gradient_from, loss_from)):
                raise IncompatibleMechanism(
                    f"{type(m).__name__}'s surrogate_gradient ({gradient_from.__name__}) is not the closed "
                    f"form of its surrogate_loss ({loss_from.__name__}): override both")

    # --- acting ------------------------------------------------------------------------
    def normalize(self, obs: np.ndarray, update: bool = False) -> np.ndarray:
        if self.normalizer is None:
            return obs.astype(np.float32)
        if update:
            self.normalizer.update(obs)
        return self.normalizer(obs).astype(np.float32)

    @torch.no_grad()
    def _policy_step(self, obs_n: np.ndarray):
        obs_t = torch.from_numpy(obs_n)
        if self.nets.compiled:  # the three networks in one batched pass (fused.py), one array back
            return unpack_policy_step(self.nets.policy_step(obs_t).numpy(), self.act_dim)
        mean = self.actor.mean(obs_t)
        act = mean + self.actor.log_std.exp() * torch.randn_like(mean)
        logp = self.actor.log_prob(obs_t, act)
        return (act.numpy(), mean.numpy(), logp.numpy(),
                self.reward_critic(obs_t).numpy(), self.cost_critic(obs_t).numpy())

    @torch.no_grad()
    def _values(self, obs_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        obs_t = torch.from_numpy(obs_n)
        if self.nets.compiled:
            return tuple(x.numpy() for x in self.nets.values(obs_t))
        return self.reward_critic(obs_t).numpy(), self.cost_critic(obs_t).numpy()

    def env_action(self, act: np.ndarray) -> np.ndarray:
        """What the env receives: the sample clipped to the action bounds (``action_clip``, as
        SB3 and CleanRL), or the raw sample (the paper's code, OmniSafe: MuJoCo clamps the
        control itself, but Gymnasium charges its control cost on the raw action)."""
        return np.clip(act, self.act_low, self.act_high) if self.action_clip else act

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = False, task: str | None = None) -> np.ndarray:
        """Env-ready actions for raw observations (no learning, no normaliser update); ``task``:
        the task acted on, with task identity (a mechanism's ``task_view`` of it, if any)."""
        view = None if task is None else self.task_view(task)
        if view is not None and view.normalizer is not None:
            obs_t = torch.from_numpy(view.normalizer(np.atleast_2d(obs)).astype(np.float32))
        else:
            obs_t = torch.from_numpy(self.normalize(np.atleast_2d(obs)))
        mean = self.actor.mean(obs_t) if view is None else self.actor.masked_mean(obs_t, view.keep)
        act = mean if deterministic else torch.distributions.Normal(
            mean, self.actor.log_std.exp(), validate_args=False).sample()
        return self.env_action(act.numpy())

    def task_view(self, task: str) -> TaskView | None:
        """The mechanisms' view of ``task`` (or None): the parameters every one keeps, and the
        first normaliser given."""
        views = [v for v in (m.task_view(task) for m in self.mechanisms) if v is not None]
        if len(views) <= 1:
            return views[0] if views else None
        normalizer = next((v.normalizer for v in views if v.normalizer is not None), None)
        return TaskView(torch.stack([v.keep for v in views]).prod(0), normalizer)

    def gradient_mask(self) -> torch.Tensor | None:
        """The mechanisms' mask of the actor's trainable parameters (or None: all train)."""
        masks = [g for g in (m.actor_gradient_mask() for m in self.mechanisms) if g is not None]
        if any(g.shape != self.nets.actor_params.shape for g in masks):
            raise ValueError(f"actor_gradient_mask: one entry per actor parameter "
                             f"({self.nets.actor_params.numel()}) expected")
        if len(masks) <= 1:  # the usual case: no copy per step
            return masks[0].contiguous() if masks else None
        return torch.stack(masks).prod(0).contiguous()

    def collect(self, vec_env, n_steps: int, learning: bool = True):
        """Run the policy for exactly ``n_steps`` env steps (summed over the parallel envs).

        Returns the filled buffer and the finished episodes as (step offset, record) pairs.
        With ``learning=False`` nothing of the learner changes (normaliser, episode window,
        step count): a look at the current policy, e.g. for a Fisher estimate.
        """
        self.env = vec_env  # the current task's envs, for policy_samples()
        n_envs = vec_env.num_envs
        rows = math.ceil(n_steps / n_envs)
        buf = RolloutBuffer(rows, n_envs, self.obs_dim, self.act_dim)
        buf.log_std = self.actor.log_std.detach().clone()
        episodes = []
        self._collect_rows(vec_env, n_steps, buf, rows, learning, episodes)
        buf.value_r[rows], buf.value_c[rows] = self._values(self.normalize(vec_env.obs))
        if learning:
            self.global_step += n_steps
        return buf, episodes

    def _collect_rows(self, vec_env, n_steps: int, buf: RolloutBuffer, rows: int, learning: bool,
                      episodes: list) -> None:
        n_envs = vec_env.num_envs
        # with the compiled step: normalisation, policy step and the buffer's row in one call per
        # step (the same values as the calls below)
        env_obs = vec_env.obs
        stepper = self.nets.rollout_stepper(env_obs, buf, self.normalizer, learning)
        try:
            for t in range(rows):
                n = min(n_envs, n_steps - t * n_envs)
                if stepper is not None and vec_env.obs is not env_obs:  # the env replaced its array:
                    stepper = self._end_rollout_stepper(stepper)      # the calls from here on
                if stepper is not None:
                    stepper.step(t, n)
                    act = buf.act[t]
                else:
                    obs_n = self.normalize(vec_env.obs[:n], update=learning)
                    if n < n_envs:  # idle envs: their value here bootstraps their last step
                        obs_n = np.concatenate([obs_n, self.normalize(vec_env.obs[n:])])
                    act, mean, logp, v_r, v_c = self._policy_step(obs_n)
                    buf.raw_obs[t, :n] = vec_env.obs[:n]  # copied before the step overwrites it
                    buf.obs[t], buf.act[t], buf.act_mean[t], buf.logp[t] = obs_n, act, mean, logp
                    buf.value_r[t], buf.value_c[t] = v_r, v_c
                rew, cost, term, trunc, final_obs, finished = vec_env.step(self.env_action(act[:n]))
                buf.reward[t, :n], buf.cost[t, :n] = rew, cost
                buf.terminated[t, :n], buf.done[t, :n] = term, term | trunc
                buf.valid[t, :n] = True
                if final_obs:
                    idx = list(final_obs)
                    last = np.stack([final_obs[i] for i in idx])
                    # the paper's code fed the time-out's final observation to the critics as the env
                    # gave it (Gymnasium's final_observation bypasses NormalizeObservation)
                    last = self.normalize(last) if self.timeout_bootstrap == "normalized" else last.astype(np.float32)
                    b_r, b_c = self._values(last)
                    buf.bootstrap_r[t, idx], buf.bootstrap_c[t, idx] = b_r, b_c
                step_offset = t * n_envs
                if not (all_finite(rew) and all_finite(cost) and all_finite(vec_env.obs)):
                    raise NumericalFault(f"non-finite observation, reward or cost from the env at step "
                                         f"{self.global_step + step_offset + n:,} (task {vec_env.task})")
                for record in finished:
                    episodes.append((step_offset + record.env_index + 1, record))
                    if learning:
                        self.recent_episodes.append((record.ret, record.cost, record.length))
                        if self.episode_stats == "epoch_running_mean":
                            self.epoch_window_means.append(np.mean(self.recent_episodes, axis=0).tolist())
        finally:
            self._end_rollout_stepper(stepper)

    def _end_rollout_stepper(self, stepper) -> None:
        """Write the compiled rollout step's normaliser count back (the mean and variance it
        updated in place are the normaliser's own); returns None, the stepper's replacement."""
        if stepper is not None and self.normalizer is not None:
            self.normalizer.count = stepper.count
        return None

    def policy_samples(self, n_steps: int) -> dict[str, torch.Tensor]:
        """``n_steps`` fresh (normalised obs, action, cost) samples of the current policy on
        the current task, without learning from them."""
        buf, _ = self.collect(self.env, n_steps, learning=False)
        return buf.flat(obs=buf.obs, act=buf.act, cost=buf.cost)

    # --- learning ----------------------------------------------------------------------
    def update_stats(self) -> UpdateStats:
        """The episode statistics the mechanisms see: the window's means, or (``episode_stats=
        epoch_running_mean``, the paper's code) the mean over this epoch's episode ends of the
        window's running means (the window's means when no episode ended this epoch)."""
        if self.epoch_window_means:
            means = np.mean(self.epoch_window_means, axis=0)
        else:
            means = np.mean(self.recent_episodes, axis=0) if self.recent_episodes else np.zeros(3)
        return UpdateStats(
            global_step=self.global_step,
            epoch=self.epoch,
            mean_episode_return=float(means[0]),
            mean_episode_cost=float(means[1]),
            mean_episode_length=float(means[2]),
            episodes_in_window=len(self.recent_episodes),
        )

    def update(self, buf: RolloutBuffer) -> dict[str, float]:
        """One epoch's update: advantages, mechanism hooks, then the subclass's optimisation."""
        self.rollout = buf  # what the mechanisms may read of the epoch's [T, N] data
        rewards = torch.from_numpy(buf.reward)
        for mechanism in self.mechanisms:
            rewards = mechanism.shape_rewards(rewards, torch.from_numpy(buf.cost))
        # normalised after the shaping: a budget or a penalty counts the env's own costs
        rewards = normalize_per_step(self.reward_normalizer, rewards.numpy(), buf.valid)
        costs = normalize_per_step(self.cost_normalizer, buf.cost, buf.valid)
        adv_r, ret_r = buf.advantages(rewards, buf.value_r, buf.bootstrap_r,
                                      self.gamma, self.gae_lambda)
        adv_c, ret_c = buf.advantages(costs, buf.value_c, buf.bootstrap_c,
                                      self.cost_gamma, self.cost_gae_lambda)
        buf.adv_r = adv_r
        batch = buf.flat(obs=buf.obs, raw_obs=buf.raw_obs, act=buf.act, act_mean=buf.act_mean, logp=buf.logp,
                         adv_r=adv_r, adv_c=adv_c, ret_r=ret_r, ret_c=ret_c, cost=buf.cost,
                         value_r=buf.value_r[:-1], value_c=buf.value_c[:-1])  # the critics' at collection
        batch["adv_r"] = (batch["adv_r"] - batch["adv_r"].mean()) / (batch["adv_r"].std() + 1e-8)
        batch["adv_c"] = batch["adv_c"] - batch["adv_c"].mean()
        batch["log_std"] = buf.log_std
        self.batch = batch

        stats = self.update_stats()
        self.epoch_window_means.clear()
        for mechanism in self.mechanisms:
            mechanism.before_update(stats)
        adv = batch["adv_r"]
        for mechanism in self.mechanisms:
            adv = mechanism.surrogate_advantage(adv, batch["adv_c"])
        batch["adv"] = adv

        self.skipped = 0
        self.nets.actor_grad_mask = self.gradient_mask()
        finite = all(torch.isfinite(batch[k]).all() for k in ("adv", "adv_c", "ret_r", "ret_c"))
        if not finite:  # e.g. a NaN multiplier: the update would spread it into every parameter
            self.fault("non-finite advantages or returns (after the mechanisms' hooks)")
            self.epoch += 1  # skipped: no optimisation, and no mechanism learns from this batch
            return {"skipped": 1.0, "actor_lr": self.nets.lr[0]}
        self._set_actor_lr()
        info = self._optimize(batch)
        info["skipped"] = float(self.skipped)
        self.epoch += 1
        self.last_batch = batch
        for mechanism in self.mechanisms:
            mechanism.after_update(stats)
            info.update({f"{mechanism.name}/{k}": v for k, v in mechanism.log_values().items()})
        info["actor_lr"] = self.nets.lr[0]
        return info

    def _optimize(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        raise NotImplementedError

    def fault(self, reason: str) -> None:
        """A non-finite value where the update needs finite ones: stop (raise) or, with
        ``on_nan="skip"``, count it; the caller then leaves the parameters alone."""
        if self.on_nan != "skip":
            raise NumericalFault(f"{reason} at step {self.global_step:,} (epoch {self.epoch})")
        self.skipped += 1

    def gradients_finite(self, *losses: torch.Tensor) -> bool:
        """True when the flat gradient and the given losses hold no NaN or inf (one sum: a
        NaN or inf anywhere makes it non-finite)."""
        total = self.nets.grads.sum()
        for loss in losses:
            total = total + loss.sum()
        if bool(torch.isfinite(total)):
            return True
        self.fault("non-finite loss or gradient")
        return False

    def _set_actor_lr(self) -> None:
        if self.lr_schedule == "linear":  # to 0 over lr_schedule_steps (default: the whole run)
            lr = self.actor_lr * max(0.0, 1.0 - self.global_step / self.lr_schedule_steps)
            self.nets.lr[0] = lr

    def surrogate_samples(self, mb: dict[str, torch.Tensor]) -> dict[str, torch.Tensor] | None:
        """The mechanisms' extra surrogate samples for this batch, concatenated (or None)."""
        parts = [p for p in (m.surrogate_samples(mb) for m in self.mechanisms) if p is not None]
        if len(parts) <= 1:
            return parts[0] if parts else None
        keys = set.intersection(*(set(p) for p in parts))  # ret_r/ret_c only if every part has them
        return {k: torch.cat([p[k] for p in parts]) for k in keys}

    def replaced_surrogate(self, mb: dict[str, torch.Tensor],
                           extra: dict[str, torch.Tensor] | None) -> torch.Tensor | None:
        """A mechanism's actor loss in place of the base's surrogate (at most one sets it)."""
        for mechanism in self.mechanisms:
            loss = mechanism.surrogate_loss(mb, extra)
            if loss is not None:
                return loss
        return None

    def surrogate_rule(self):
        """The mechanism's closed form of its replaced surrogate (``surrogate_gradient``), bound
        to it, or None: none is set."""
        for mechanism in self.mechanisms:
            if type(mechanism).surrogate_gradient is not Mechanism.surrogate_gradient:
                return mechanism.surrogate_gradient
        return None

    def _mechanisms_sum(self, hook: str, *args) -> torch.Tensor | None:
        """The sum of the mechanisms' answers to ``hook(*args)`` (None when none gives one)."""
        total = None
        for mechanism in self.mechanisms:
            term = getattr(mechanism, hook)(*args)
            if term is not None:
                total = term if total is None else total + term
        return total

    def extra_actor_loss(self, mb: dict[str, torch.Tensor]) -> torch.Tensor | None:
        """Sum of the mechanisms' actor-loss terms for one minibatch (None when none add any)."""
        return self._mechanisms_sum("actor_loss", mb)

    def actor_penalty(self, theta: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor] | None:
        """Sum of the mechanisms' closed-form parameter penalties: (value, gradient) or None."""
        total = None
        for mechanism in self.mechanisms:
            term = mechanism.actor_penalty(theta)
            if term is not None:
                total = term if total is None else (total[0] + term[0], total[1] + term[1])
        return total

    def actor_penalty_gradient(self, theta: torch.Tensor) -> torch.Tensor | None:
        """The gradient of ``actor_penalty``'s sum alone, or None when no mechanism adds one."""
        return self._mechanisms_sum("actor_penalty_gradient", theta)

    def actor_snapshot(self) -> torch.Tensor | None:
        """The actor's parameters before a step, kept only when a mechanism follows actor steps."""
        return self.nets.actor_params.clone() if self.actor_step_watchers else None

    def report_actor_step(self, gradient: torch.Tensor, before: torch.Tensor | None) -> None:
        """``after_actor_step`` for the mechanisms that follow actor steps: ``gradient`` (the
        loss's, penalties excluded, before clipping) and the change from ``before`` (None: no
        mechanism follows them, nothing to do)."""
        if before is None:
            return
        change = self.nets.actor_params - before
        for mechanism in self.actor_step_watchers:
            mechanism.after_actor_step(gradient, change)

    def critic_losses(self, mb: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """Squared error of both critics against their lambda-returns."""
        loss_r = (self.reward_critic(mb["obs"]) - mb["ret_r"]).pow(2).mean()
        loss_c = (self.cost_critic(mb["obs"]) - mb["ret_c"]).pow(2).mean()
        return loss_r, loss_c

    def gradient_step(self, loss: torch.Tensor, networks: slice = slice(0, 3)) -> None:
        """One Adam step on ``loss`` for the chosen networks (0 actor, 1-2 critics; the others
        are left untouched); gradients clipped per network, as the reference does."""
        self.nets.actor_grad_mask = self.gradient_mask()
        self.nets.zero_grad()
        loss.backward()
        if self.gradients_finite(loss):
            before = self.actor_snapshot() if 0 in range(3)[networks] else None  # the actor moves
            self.nets.step(networks)
            self.report_actor_step(self.nets.actor_grads, before)

    def closed_form_actor_step(self, obs: torch.Tensor, rule) -> float:
        """One Adam step of the actor alone on a loss given in closed form of its outputs on
        ``obs`` (``rule(mean, log_std)`` -> (loss, d/d mean, d/d log_std), as
        ``FlatNetworks.rule_gradients``); dropped (or the run stops) when not finite. Returns
        the loss."""
        self.nets.actor_grad_mask = self.gradient_mask()
        self.nets.grads[self.nets.segment:].zero_()  # the critics' rows: no stale value in the finite check
        losses = self.nets.rule_gradients(obs, rule)
        if self.gradients_finite(losses):
            before = self.actor_snapshot()
            self.nets.step(slice(0, 1))
            self.report_actor_step(self.nets.actor_grads, before)
        return float(losses[0])

    def kl_from_old(self, batch: dict[str, torch.Tensor]) -> float:
        """Mean KL(old policy || current policy) over the epoch's batch."""
        with torch.no_grad():
            old = torch.distributions.Normal(batch["act_mean"], batch["log_std"].exp(), validate_args=False)
            mean = self.nets.actor_means(batch["obs"])
            new = self.actor.distribution(batch["obs"]) if mean is None else \
                torch.distributions.Normal(mean, self.actor.log_std.exp(), validate_args=False)
            return torch.distributions.kl_divergence(old, new).sum(-1).mean().item()

    # --- task boundaries, forwarded to the mechanisms -------------------------------------
    def on_task_start(self, task: TaskInfo) -> None:
        # episode statistics describe the current task only: a new body starts a new window
        # (episode_window_scope=run keeps it across switches, as the paper's code did)
        if self.episode_window_scope == "task":
            self.recent_episodes.clear()
        if task.name not in self.seen_tasks:
            self.seen_tasks.append(task.name)
        for mechanism in self.mechanisms:
            mechanism.on_task_start(task)

    def on_task_end(self, task: TaskInfo) -> None:
        for mechanism in self.mechanisms:
            mechanism.on_task_end(task)

    # --- checkpoints ---------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {
            "actor": self.actor.state_dict(),
            "reward_critic": self.reward_critic.state_dict(),
            "cost_critic": self.cost_critic.state_dict(),
            "optimizer": self.nets.state_dict(),
            "normalizer": self.normalizer.state_dict() if self.normalizer else None,
            "reward_normalizer": self.reward_normalizer.state_dict() if self.reward_normalizer else None,
            "cost_normalizer": self.cost_normalizer.state_dict() if self.cost_normalizer else None,
            "mechanisms": {m.name: m.state_dict() for m in self.mechanisms},
            "epoch": self.epoch,
            "global_step": self.global_step,
            "rng": self.rng.bit_generator.state,
            "recent_episodes": [list(e) for e in self.recent_episodes],
            "epoch_window_means": [list(m) for m in self.epoch_window_means],
            "seen_tasks": list(self.seen_tasks),
            # what a loaded policy needs to act with task identity (evaluate, videos)
            "task_views": {t: {"keep": v.keep, "normalizer": None if v.normalizer is None else v.normalizer.state_dict()}
                           for t in self.seen_tasks if (v := self.task_view(t)) is not None},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actor.load_state_dict(state["actor"])
        self.reward_critic.load_state_dict(state["reward_critic"])
        self.cost_critic.load_state_dict(state["cost_critic"])
        self.nets.load_state_dict(state["optimizer"])
        if self.normalizer and state["normalizer"]:
            self.normalizer.load_state_dict(state["normalizer"])
        for key in ("reward_normalizer", "cost_normalizer"):
            if getattr(self, key) and state.get(key):
                getattr(self, key).load_state_dict(state[key])
        for mechanism in self.mechanisms:
            mechanism.load_state_dict(state["mechanisms"].get(mechanism.name, {}))
        self.epoch, self.global_step = state["epoch"], state["global_step"]
        self.rng.bit_generator.state = state["rng"]
        self.recent_episodes.clear()
        self.recent_episodes.extend(tuple(e) for e in state["recent_episodes"])
        self.epoch_window_means = [list(m) for m in state.get("epoch_window_means", [])]
        self.seen_tasks = list(state.get("seen_tasks", []))
