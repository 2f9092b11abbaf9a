"""The interface between the on-policy base and the mechanisms attached to it.

A mechanism (a safety or a continual mechanism) is a small object with its own state,
config and logged values. The base calls the hooks below at fixed points of training;
every hook has a do-nothing default, so a mechanism overrides only what it needs. The
base never knows which mechanisms it carries, and mechanisms never know about each other.

Before training: ``wrap_env(env)`` wraps every env copy the policy will ever step (training,
evaluation, a loaded policy's videos), for a mechanism that changes what the policy sees (Saute).
When acting on a named task with task identity (evaluation): ``task_view(task)``, the actor's
parameters to keep for that task and the observation normaliser to use (PackNet).

Order of calls during one epoch of training:

    on_task_start(task)                   once, when a task of the sequence begins
    ... rollout ...
    shape_rewards(rewards, costs)         before advantages are computed
    before_update(stats)                  once per epoch, before the policy update
    actor_gradient_mask()                 before every epoch's update (and every step a mechanism
                                          takes itself): the actor's parameters left frozen
    surrogate_advantage(adv_r, adv_c)     once per epoch: the advantage the actor maximises
    surrogate_samples(batch)              every actor gradient step: extra samples for the
                                          actor's surrogate (replay)
    surrogate_loss(batch, extra)          PPO base only, every actor gradient step: the actor's
                                          loss in place of the clipped surrogate (FOCOPS)
    surrogate_gradient(batch, extra,      the same loss in closed form of the actor's outputs,
                       mean, log_std)     if the mechanism gives one: the base then calls it
                                          instead, and takes the step in its batched fast path
    actor_loss(batch)                     every actor gradient step: extra loss terms
    actor_penalty(theta)                  every actor gradient step of a trust-region base: a
                                          closed-form term on the actor's parameters alone (value
                                          and gradient)
    actor_penalty_gradient(theta)         every PPO minibatch step instead: that term's gradient
                                          alone (by default, actor_penalty's)
    trust_region_step(region)             trust-region bases only: choose the actor's step
    after_actor_step(gradient, change)    after every actor step the base takes (PPO: each
                                          minibatch; TRPO: each epoch's; and the steps a mechanism
                                          takes through closed_form_actor_step or gradient_step,
                                          CUP's projection): the gradient of the actor's loss
                                          without the closed-form penalties, before clipping, and
                                          how the actor's parameters moved (SI)
    after_update(stats)                   once per epoch, after the policy update
    on_task_end(task)                     once, when the task's step budget is spent
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Protocol

import numpy as np
import torch

from safecrl.envs.task_sequence import TaskInfo  # noqa: F401  (part of the hook interface)


@dataclass(frozen=True)
class UpdateStats:
    """What the base knows at an update: the recent episodes and where training stands."""

    global_step: int
    epoch: int
    # over the base's sliding window of the current task's finished episodes (0 when empty)
    mean_episode_return: float
    mean_episode_cost: float
    mean_episode_length: float
    episodes_in_window: int


@dataclass
class TrustRegion:
    """The natural-gradient problem a trust-region base (TRPO) offers at each update.

    All vectors are flat over the actor's parameters. Surrogates are means over the
    epoch's batch of ratio * advantage; both are 0 at the current parameters.
    """

    reward_grad: torch.Tensor  # g: gradient of the reward surrogate (to maximise)
    cost_grad: torch.Tensor  # b: gradient of the cost surrogate (to keep down)
    solve: Callable[[torch.Tensor], torch.Tensor]  # H^-1 v by conjugate gradient (H: KL Hessian)
    hvp: Callable[[torch.Tensor], torch.Tensor]  # H v
    max_kl: float  # trust-region radius (target KL)
    # step -> (reward surrogate gain, cost surrogate change, KL to the old policy)
    evaluate: Callable[[torch.Tensor], tuple[float, float, float]]


@dataclass(frozen=True)
class TaskView:
    """How the policy acts on one task with task identity: ``keep``, a flat 0/1 tensor over the
    actor's parameters (``actor.parameters()`` order; the others read as 0), and ``normalizer``,
    an observation normaliser to use instead of the current one (a ``RunningNormalizer``
    snapshot; None: the current)."""

    keep: torch.Tensor
    normalizer: Any = None


class Learner(Protocol):
    """What a mechanism may use of the base it is bound to (``OnPolicyBase`` implements it;
    declared here, below the base, so that the interface imports nothing above it)."""

    obs_dim: int
    act_dim: int
    steps_per_epoch: int
    update_iters: int
    batch_size: int
    gamma: float
    gae_lambda: float
    rng: np.random.Generator  # the base's own: draws from it are saved and resumed with the base
    actor: torch.nn.Module  # GaussianActor: mean, log_std, log_prob, distribution
    reward_critic: torch.nn.Module
    cost_critic: torch.nn.Module
    nets: Any  # FlatNetworks: the three networks' flat parameters, Adam, closed forms
    normalizer: Any  # RunningNormalizer (state_dict, load_state_dict), or None: no normalisation
    batch: dict[str, torch.Tensor] | None  # the epoch's batch, during its update
    rollout: Any  # the epoch's RolloutBuffer ([T, N] arrays: raw_obs, cost, adv_r, ...), during its update
    last_batch: dict[str, torch.Tensor] | None  # the last updated batch

    def normalize(self, obs: np.ndarray, update: bool = False) -> np.ndarray: ...

    def policy_samples(self, n_steps: int) -> dict[str, torch.Tensor]: ...

    def gradient_step(self, loss: torch.Tensor, networks: slice = slice(0, 3)) -> None: ...

    def closed_form_actor_step(self, obs: torch.Tensor, rule: Callable) -> float: ...


class IncompatibleMechanism(ValueError):
    """A mechanism needs a hook that the chosen base does not call."""


class NumericalFault(FloatingPointError):
    """A NaN or inf reached the update (data, advantages, a loss or a gradient); raised
    before the parameters are touched."""


class Mechanism:
    """Base class of safety and continual mechanisms: every hook is a no-op."""

    name: str = "mechanism"

    def bind(self, learner: Learner) -> None:
        """Called once when attached; keep a reference if the mechanism needs the networks."""
        self.learner = learner

    def wrap_env(self, env: Any) -> Any:
        """The Gymnasium env every copy steps, wrapped (called before training, on every copy:
        training's, evaluation's, a loaded policy's). A wrapper that changes the observation
        changes it for everything downstream alike: the networks' input size, the normaliser,
        stored samples, Fishers, evaluation. Its plain attributes are saved with the env's state
        in checkpoints. Return ``env`` unchanged (the default) to leave it alone."""
        return env

    # --- task boundaries -------------------------------------------------------------
    def on_task_start(self, task: TaskInfo) -> None:
        pass

    def on_task_end(self, task: TaskInfo) -> None:
        pass

    # --- one epoch -------------------------------------------------------------------
    def shape_rewards(self, rewards: torch.Tensor, costs: torch.Tensor) -> torch.Tensor:
        return rewards

    def before_update(self, stats: UpdateStats) -> None:
        pass

    def actor_gradient_mask(self) -> torch.Tensor | None:
        """A flat 0/1 tensor over the actor's parameters (``actor.parameters()`` order): where it
        is 0 the parameter is frozen. Its gradient is zeroed before clipping and Adam (PPO), and
        a trust-region base solves in the remaining subspace, so no step moves a frozen entry.
        Adam's moments of an entry keep moving it after its gradient stops: a mechanism that
        freezes entries that have trained clears their moments (``nets.clear_actor_moments``)."""
        return None

    def surrogate_advantage(self, adv_r: torch.Tensor, adv_c: torch.Tensor) -> torch.Tensor:
        return adv_r

    def surrogate_samples(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor] | None:
        """Extra samples for the actor's surrogate in this minibatch (PPO) or epoch (TRPO):
        ``obs`` (normalised), ``act``, ``logp`` (behaviour log-prob) and ``adv``. Each counts
        like one of the batch's own samples: the surrogate is summed over both and divided by
        the batch's size. The critics see them only when they also carry ``ret_r`` and
        ``ret_c`` (targets for the reward and cost critics): then each critic's loss is the
        mean over both."""
        return None

    def surrogate_loss(self, batch: dict[str, torch.Tensor],
                       extra: dict[str, torch.Tensor] | None) -> torch.Tensor | None:
        """The actor's loss on this minibatch in place of the base's clipped surrogate (an
        update rule of its own, e.g. FOCOPS), differentiable in ``learner.actor``; ``extra``:
        the mechanisms' replayed samples for this step, each to count like one of the batch's.
        The base adds the critics' losses and the other mechanisms' terms. At most one
        mechanism may set it; only the PPO base calls it."""
        return None

    def surrogate_gradient(self, batch: dict[str, torch.Tensor], extra: dict[str, torch.Tensor] | None,
                           mean: torch.Tensor, log_std: torch.Tensor
                           ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Optional, with ``surrogate_loss``: the same loss in closed form, given the actor's
        means on the batch's rows then ``extra``'s ([rows, act_dim], no graph) and its log-std.
        Returns (loss, d loss / d mean, d loss / d log_std). Where it is set the base calls it
        instead of ``surrogate_loss`` and backpropagates by hand (``FlatNetworks.rule_gradients``),
        several times faster than autograd at these sizes; it must agree with autograd of
        ``surrogate_loss`` (test it so). ``safecrl.algos.gaussian`` has the Gaussian policy's terms
        with their gradients (``gaussian_kl_terms``, ``likelihood_ratio_terms``)."""
        raise NotImplementedError

    def actor_loss(self, batch: dict[str, torch.Tensor]) -> torch.Tensor | None:
        """An extra term for the actor's loss on this minibatch, differentiable in the
        learner's networks (compute what it needs from them, e.g. ``learner.actor``)."""
        return None

    def actor_penalty(self, theta: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor] | None:
        """An extra term of the actor's loss that depends only on its parameters ``theta``
        (flat, in ``actor.parameters()`` order), as (value, gradient) in closed form: the base
        adds the gradient straight to the actor's, with no autograd (EWC's quadratic penalty)."""
        return None

    def actor_penalty_gradient(self, theta: torch.Tensor) -> torch.Tensor | None:
        """``actor_penalty``'s gradient alone (None: none), for a base that never reads the
        value (PPO's minibatch steps). Override it where the value costs work the gradient does
        not need; it must equal ``actor_penalty(theta)[1]`` (None standing for zeros)."""
        term = self.actor_penalty(theta)
        return None if term is None else term[1]

    def trust_region_step(self, region: TrustRegion) -> torch.Tensor | None:
        """Return the actor's parameter step, or None to let the base take its own."""
        return None

    def after_actor_step(self, gradient: torch.Tensor, change: torch.Tensor) -> None:
        """After each actor step the base takes: ``gradient``, the actor's loss gradient at the
        step's start from everything but the closed-form penalties (``actor_penalty``), before
        clipping; ``change``, the actor's parameters after the step minus before (both flat, in
        ``actor.parameters()`` order; read-only views). Bases do the bookkeeping only when a
        mechanism overrides this hook. Steps dropped for non-finite values are not reported."""
        pass

    def after_update(self, stats: UpdateStats) -> None:
        pass

    def task_view(self, task: str) -> TaskView | None:
        """How to act on ``task`` with task identity, as evaluation does: the actor's parameters
        to keep and the normaliser's state to use. None: the actor and normaliser as they are."""
        return None

    # --- bookkeeping -----------------------------------------------------------------
    def log_values(self) -> dict[str, float]:
        """Scalars written to updates.csv and TensorBoard (prefixed with the name)."""
        return {}

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        pass
