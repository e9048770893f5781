"""Figure helpers shared by the demo and the evaluation reports (spectralmesh.workflows.figures)."""


def test_scaled_tiles():
    import pytest

    from spectralmesh.errors import SpectralMeshError
    from spectralmesh.workflows.figures import TILE, scaled

    assert scaled(TILE, 1.0) == TILE and scaled((220, 260), 0.5) == (110, 130) and scaled((220, 260), 0.01) == (32, 32)
    for bad in (0, -1.0, float("nan"), True, "0.5"):
        with pytest.raises(SpectralMeshError, match="tile_scale"):
            scaled(TILE, bad)
