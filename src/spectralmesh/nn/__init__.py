"""Graph networks of the band VAEs: mesh hierarchy, architectures, layers, band encoder/decoder, model.

Architectures are plug-ins (:mod:`spectralmesh.nn.architectures`): ``vcconv`` (the paper's,
:mod:`.vcconv` layers), ``spiralnet`` and ``neural3dmm`` (:mod:`.spiral`), ``feastnet``
(:mod:`.feast`), all pooling on the hierarchy (:mod:`.hierarchy`, :mod:`.resample`).
``load_model`` (the model directory reader) lives in :mod:`spectralmesh.train.artefact` and is
re-exported here.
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


def load_model(path, device="cpu"):
    """See :func:`spectralmesh.train.artefact.load_model`."""
    from ..train.artefact import load_model as _load

    return _load(path, device)


__all__ = ["Hierarchy", "Level", "build_hierarchy", "get_hierarchy", "load_hierarchy", "save_hierarchy",
           "Architecture", "GraphArtifacts", "available_architectures", "get_architecture", "parameter_count",
           "register_architecture", "NetworkBand", "ModelConfig", "SpectralMeshVAE", "kl_divergence",
           "BandEncoder", "BandDecoder", "PooledEncoder", "PooledDecoder", "VCConv", "VCConvTranspose",
           "ResidualDown", "ResidualUp", "DownBlock", "UpBlock", "SpiralConv", "FeaStConv", "Resample",
           "Sampling", "load_model"]
