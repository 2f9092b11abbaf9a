"""safecrl: safe continual reinforcement learning."""

from safecrl import envs as _envs  # noqa: F401  (registers the Gymnasium ids)

__version__ = "0.1.0"
