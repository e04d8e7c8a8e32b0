"""stable-metarl: symmetry-aware, inference-based meta-reinforcement learning (STABLE)."""

__version__ = "0.1.0"
