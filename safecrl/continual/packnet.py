"""PackNet (Mallya and Lazebnik 2018): each task visit gets a share of the actor's weights, which
are pruned and frozen after it; acting on a task with task identity uses the weights it had.

As in Continual World's PackNet, every entry of the actor's weight matrices has an owner, a slot
of the sequence (one per entry of the task sequence: a revisited task gets a new slot, as
Continual World's CW20 gives its repeated tasks). The first visit trains every weight. When visit
k (but the last) has taken its last update, each weight matrix's weights of slot k are pruned by
magnitude: the smallest left / (left + 1) of them (left: the visits still to come, so each gets an
equal share; exactly that many, where Continual World's threshold also takes ties) are set to 0 and
handed to visit k + 1; the others are frozen for good. Each matrix is pruned on its own (a global
threshold would empty the small-weighted output layer). Biases and the log-std train in the first
visit only. The prune comes before the task's final evaluation and checkpoint, as in Continual
World, so those see the policy the task keeps.

After the prune, ``retrain_steps`` Adam steps (the base's optimiser and actor learning rate, on a
trust-region base too) fine-tune visit k's kept weights back toward the policy before the prune (KL
on the last epoch's states, minibatches of the base's size): the original retrains on the task's
loss, and Continual World on SAC's replay, which an on-policy learner does not keep. Frozen entries
stop exactly: their gradient is masked and their Adam moments cleared (Continual World resets the
whole optimiser instead, critics included; here the critics' and the trained entries' moments go on).

Acting on a task whose visit has ended (evaluation) reads only the weights of its latest visit's
slot and those before it (owner <= slot), with the observation normaliser as that visit left it:
the shared normaliser goes on updating on later tasks, and the task's weights were trained on its
statistics then (Continual World's SAC has no normaliser). So a finished task acts exactly as at
its visit's end, after the prune; the current and unseen tasks see the whole actor and the
current normaliser.
"""

from __future__ import annotations

import torch

from safecrl.algos.hooks import Mechanism, TaskInfo, TaskView

NOT_A_WEIGHT = -1  # biases and the log-std: trained in the first visit, frozen after it


class PackNet(Mechanism):
    name = "continual"

    def __init__(self, retrain_steps: int = 200):
        if int(retrain_steps) < 0:
            raise ValueError(f"continual_mechanism.retrain_steps={retrain_steps}: must be >= 0")
        self.retrain_steps = int(retrain_steps)
        self.owner: torch.Tensor | None = None  # slot of each actor parameter (flat)
        self.training_slot = 0  # the slot whose weights train now
        self.current_task: str | None = None
        self.views: dict[str, int] = {}  # task name -> slot of its latest finished visit
        self.normalizers: dict[str, dict] = {}  # task name -> the normaliser's state at that visit's end
        self.last_retrain_kl = 0.0
        self._mask: torch.Tensor | None = None
        self._views: dict[str, TaskView] = {}
        self.visit: dict | None = None  # the visit training now, until it is pruned

    def bind(self, learner) -> None:
        super().bind(learner)
        self.owner = torch.cat([torch.full((p.numel(),), 0 if name.endswith("weight") else NOT_A_WEIGHT,
                                           dtype=torch.int64)
                                for name, p in learner.actor.named_parameters()])
        # each weight matrix's entries in the flat parameters: pruned one matrix at a time
        sizes = [(name, p.numel()) for name, p in learner.actor.named_parameters()]
        starts = torch.tensor([0] + [n for _, n in sizes]).cumsum(0).tolist()
        self.matrices = [(start, start + n) for (name, n), start in zip(sizes, starts) if name.endswith("weight")]

    # --- which entries train, and which a task reads ------------------------------------------
    def _train_slot(self, slot: int) -> None:
        """Let only ``slot``'s weights train from now on; every other entry stops exactly where it
        is (its gradient masked, its Adam moments cleared)."""
        self.training_slot = slot
        self._mask = (self.owner == slot).float()
        self.learner.nets.clear_actor_moments(self._mask == 0)

    def actor_gradient_mask(self) -> torch.Tensor | None:
        return self._mask  # None during the first visit: everything trains

    def task_view(self, task: str) -> TaskView | None:
        slot = self.views.get(task)
        if slot is None or task == self.current_task:
            return None
        return self._views[task]

    def _build_views(self) -> None:
        """Each finished task's view: its slot's weights and earlier ones, biases and log-std (fixed
        once its visit is pruned: later prunes move only later slots' weights), and the normaliser
        as its visit left it. Built at task ends and on resume, not each time a task is acted on."""
        current = self.learner.normalizer
        self._views = {task: TaskView((self.owner <= slot).float(),
                                      None if current is None else current.snapshot(self.normalizers[task]))
                       for task, slot in self.views.items()}

    # --- task boundaries ----------------------------------------------------------------------
    def on_task_start(self, task: TaskInfo) -> None:
        if task.index >= task.sequence_length:
            raise ValueError(f"PackNet: task {task.index} of a sequence of {task.sequence_length} "
                             "(TaskInfo.sequence_length must count the whole sequence)")
        self.current_task = task.name
        self.visit = {"index": task.index, "end_step": task.start_step + task.steps,
                      "sequence_length": task.sequence_length}

    def after_update(self, stats) -> None:
        visit = self.visit
        if visit and stats.global_step >= visit["end_step"]:  # the visit's last update: prune now,
            self._prune(visit["index"], visit["sequence_length"])  # before its final evaluation

    def on_task_end(self, task: TaskInfo) -> None:
        if self.visit:  # its last update was skipped (on_nan=skip): prune here instead
            self._prune(task.index, task.sequence_length)
        self.views[task.name] = task.index
        if self.learner.normalizer is not None:
            self.normalizers[task.name] = self.learner.normalizer.state_dict()
        self.current_task = None
        self._build_views()

    def _prune(self, index: int, sequence_length: int) -> None:
        self.visit = None
        if index >= sequence_length - 1:
            return  # the last visit keeps what it has; nothing comes after it
        learner = self.learner
        samples = learner.last_batch or learner.policy_samples(learner.steps_per_epoch)
        obs = samples["obs"]
        with torch.no_grad():
            before = learner.actor.mean(obs)
            theta = learner.nets.actor_params
            left = sequence_length - index - 1
            for start, end in self.matrices:  # per matrix, as Continual World: layers' scales differ
                own = (self.owner[start:end] == index).nonzero().squeeze(1) + start
                n_prune = int(len(own) * left / (left + 1))
                pruned = own[torch.argsort(theta[own].abs(), stable=True)[:n_prune]]
                theta[pruned] = 0.0
                self.owner[pruned] = index + 1
        self._train_slot(index)  # retrain the kept weights alone (biases now frozen)
        std = learner.actor.log_std.exp().detach()
        for _ in range(self.retrain_steps):
            idx = torch.from_numpy(learner.rng.integers(0, len(obs), size=learner.batch_size))
            loss = ((learner.actor.mean(obs[idx]) - before[idx]) / std).pow(2).sum(-1).mean() / 2
            learner.gradient_step(loss, slice(0, 1))  # KL to the unpruned policy (same std)
        with torch.no_grad():
            self.last_retrain_kl = float(((learner.actor.mean(obs) - before) / std).pow(2).sum(-1).mean() / 2)
        self._train_slot(index + 1)

    # --- bookkeeping --------------------------------------------------------------------------
    def log_values(self) -> dict[str, float]:
        trainable = 1.0 if self._mask is None else float(self._mask.mean())
        return {"slot": float(self.training_slot), "trainable_fraction": trainable,
                "retrain_kl": self.last_retrain_kl}

    def state_dict(self):
        return {"owner": self.owner.clone(), "training_slot": self.training_slot, "views": dict(self.views),
                "normalizers": {task: dict(state) for task, state in self.normalizers.items()},
                "current_task": self.current_task, "last_retrain_kl": self.last_retrain_kl,
                "visit": self.visit}

    def load_state_dict(self, state):
        if state:
            self.owner = torch.as_tensor(state["owner"], dtype=torch.int64).clone()
            self.training_slot, self.views = state["training_slot"], dict(state["views"])
            self.normalizers = {task: dict(normalizer) for task, normalizer in state["normalizers"].items()}
            self.current_task, self.last_retrain_kl = state["current_task"], state["last_retrain_kl"]
            self.visit = None if state["visit"] is None else {k: int(v) for k, v in state["visit"].items()}
            # the first visit trains everything; after it, only the slot in training
            self._mask = None if self.training_slot == 0 else (self.owner == self.training_slot).float()
            self._build_views()
