"""stable-metarl: symmetry-aware, inference-based meta-reinforcement learning (STABLE)."""

__version__ = "0.1.0"

from stable_metarl import envs as _envs  # noqa: F401,E402  (registers the Gymnasium ids)
