"""Equivariant layers with automatically derived weights (MDP homomorphic networks)."""

from stable_metarl.nn.basis import clear_basis_cache, intertwiner_basis
from stable_metarl.nn.equivariance import act, equivariance_error
from stable_metarl.nn.gru import EquivariantGRU
from stable_metarl.nn.heads import InvariantHead, TanhGaussianHead, tanh_gaussian_sample
from stable_metarl.nn.linear import EquivariantLinear, EquivariantWeight
from stable_metarl.nn.mlp import EquivariantMLP, regular_hidden

__all__ = [
    "act",
    "equivariance_error",
    "EquivariantGRU",
    "EquivariantLinear",
    "EquivariantMLP",
    "EquivariantWeight",
    "InvariantHead",
    "TanhGaussianHead",
    "clear_basis_cache",
    "intertwiner_basis",
    "regular_hidden",
    "tanh_gaussian_sample",
]
