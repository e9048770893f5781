"""Graph networks of the band VAEs: mesh hierarchy, architectures, layers, band encoder/decoder, model.

Architectures are plug-ins (:mod:`spectralmesh.nn.architectures`): ``vcconv`` (the paper's,
:mod:`.vcconv` layers), ``spiralnet`` and ``neural3dmm`` (:mod:`.spiral`), ``feastnet``
(:mod:`.feast`), all pooling on the hierarchy (:mod:`.hierarchy`, :mod:`.resample`).
The model directory reader, ``load_model``, is :func:`spectralmesh.train.artefact.load_model` (a
higher layer: this package does not import it).
"""
from .hierarchy import Hierarchy, Level, build_hierarchy, get_hierarchy, load_hierarchy, save_hierarchy
from .architectures import (Architecture, GraphArtifacts, available_architectures, get_architecture,
                            parameter_count, register_architecture)
from .model import NetworkBand, ModelConfig, SpectralMeshVAE, kl_divergence
from .vae import BandDecoder, BandEncoder, PooledDecoder, PooledEncoder
from .vcconv import DownBlock, ResidualDown, ResidualUp, UpBlock, VCConv, VCConvTranspose
from .spiral import SpiralConv
from .feast import FeaStConv
from .resample import Resample, Sampling


__all__ = ["Hierarchy", "Level", "build_hierarchy", "get_hierarchy", "load_hierarchy", "save_hierarchy",
           "Architecture", "GraphArtifacts", "available_architectures", "get_architecture", "parameter_count",
           "register_architecture", "NetworkBand", "ModelConfig", "SpectralMeshVAE", "kl_divergence",
           "BandEncoder", "BandDecoder", "PooledEncoder", "PooledDecoder", "VCConv", "VCConvTranspose",
           "ResidualDown", "ResidualUp", "DownBlock", "UpBlock", "SpiralConv", "FeaStConv", "Resample",
           "Sampling"]
