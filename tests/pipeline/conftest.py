import numpy as np
import pytest


@pytest.fixture(scope="session")
def ict_dataset20(tmp_path_factory, ict_root):
    """20 sampled ICT heads written as a dataset folder (PLY + manifest + split)."""
    from spectralmesh.data.ict_dataset import build_ict_dataset

    return build_ict_dataset(tmp_path_factory.mktemp("ict20"), n=20, seed=0, src=ict_root, progress=False)


@pytest.fixture(scope="session")
def prepared20(tmp_path_factory, ict_dataset20):
    from spectralmesh.prepare import prepare

    cache = tmp_path_factory.mktemp("cache")
    from spectralmesh.features import BandSpec

    # the paper's bands (DR high band): the layout tests below check its 9 + 3 channels
    return prepare(ict_dataset20, tmp_path_factory.mktemp("prep") / "p", k=500, bands=BandSpec.paper(500),
                   cache_dir=cache, progress=False)
