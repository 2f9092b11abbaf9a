"""No continual mechanism: plain sequential fine-tuning across tasks."""

from safecrl.algos.hooks import Mechanism


class NoContinual(Mechanism):
    name = "continual"
