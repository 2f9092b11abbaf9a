"""No safety mechanism: the cost is observed and logged but does not affect learning."""

from safecrl.algos.hooks import Mechanism


class NoSafety(Mechanism):
    name = "safety"

    def __init__(self, cost_limit: float = 25.0):
        self.cost_limit = float(cost_limit)  # kept so reports can compare cost to the limit
