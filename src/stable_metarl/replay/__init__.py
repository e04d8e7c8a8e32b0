from stable_metarl.replay.episodic import EpisodicReplay

__all__ = ["EpisodicReplay"]
