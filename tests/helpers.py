"""Mechanisms used by the tests, attached through the config like real ones."""

from safecrl.algos.hooks import Mechanism

EVENTS: list[tuple] = []


class RecordingMechanism(Mechanism):
    """Records every task boundary with the learner's global step at that moment."""

    name = "recorder"

    def __init__(self, fail_at_task_end: int = -1):
        self.fail_at_task_end = fail_at_task_end
        EVENTS.clear()

    def on_task_start(self, task):
        EVENTS.append(("start", task.index, task.name, task.visit, self.learner.global_step))

    def on_task_end(self, task):
        EVENTS.append(("end", task.index, task.name, task.visit, self.learner.global_step))
        if task.index == self.fail_at_task_end:
            raise RuntimeError("failure injected by the test")


class NaNLoss(Mechanism):
    """Adds a NaN to the actor's loss from epoch ``at_epoch`` on (a numerical fault)."""

    name = "continual"

    def __init__(self, at_epoch: int = 1):
        self.at_epoch = at_epoch

    def actor_loss(self, batch):
        if self.learner.epoch >= self.at_epoch:
            return self.learner.actor.log_std.sum() * float("nan")
        return None
