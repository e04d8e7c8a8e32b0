"""Task inference: GMM-GRU encoder, symmetric prior, decoders, ELBO, task representations."""

from stable_metarl.inference.decoder import TransitionDecoder
from stable_metarl.inference.elbo import DecodeTargets, categorical_kl_to_uniform, elbo_loss, gaussian_kl
from stable_metarl.inference.encoder import MixtureEncoder, Posterior
from stable_metarl.inference.prior import SymmetricPrior
from stable_metarl.inference.task_representation import TaskRepresentation

__all__ = [
    "DecodeTargets",
    "MixtureEncoder",
    "Posterior",
    "SymmetricPrior",
    "TaskRepresentation",
    "TransitionDecoder",
    "categorical_kl_to_uniform",
    "elbo_loss",
    "gaussian_kl",
]
