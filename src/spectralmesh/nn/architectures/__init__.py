"""Band encoder/decoder architectures: registry (:mod:`.base`) and the registered plug-ins.

``vcconv`` (the paper's, default), ``spiralnet`` (SpiralNet++), ``neural3dmm`` (Neural 3DMM),
``feastnet`` (FeaStNet); see :mod:`.base` for the interface.
"""
from .base import Architecture, available_architectures, get_architecture, parameter_count, register_architecture
from .graph import GraphArtifacts, PooledArchitecture
from . import vcconv, spiralnet, neural3dmm, feastnet, linear  # noqa: E402,F401  (registration)

__all__ = ["Architecture", "register_architecture", "get_architecture", "available_architectures",
           "parameter_count", "GraphArtifacts", "PooledArchitecture"]
