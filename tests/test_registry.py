"""The shared name -> class registry behind representations and architectures."""
import pytest

from spectralmesh.errors import SpectralMeshError
from spectralmesh.nn.architectures.base import ARCHITECTURES, get_architecture
from spectralmesh.registry import Registry
from spectralmesh.representations.base import REPRESENTATIONS, get_representation


def test_register_sets_the_name_and_lists_it():
    reg = Registry("widget")

    @reg.register("b")
    class B:
        pass

    @reg.register("a")
    class A:
        pass

    assert A.name == "a" and reg.get("b") is B
    assert reg.names() == ["a", "b"] and list(reg) == ["a", "b"] and "a" in reg
    assert reg.find("zzz") is None
    reg.register("a")(A)  # the same class again (a module imported twice) is fine


def test_a_second_class_under_a_taken_name_is_refused():
    reg = Registry("widget")
    reg.register("a")(type("A", (), {}))
    with pytest.raises(SpectralMeshError, match="widget 'a' registered twice"):
        reg.register("a")(type("A2", (), {}))


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(SpectralMeshError, match=r"unknown architecture 'vcconvv' \(choose from .*vcconv"):
        get_architecture("vcconvv")
    with pytest.raises(SpectralMeshError, match=r"unknown representation 'dr_nrom' \(choose from dr, dr_norm"):
        get_representation("dr_nrom")


def test_the_plug_ins_are_registered():
    assert {"vcconv", "spiralnet", "neural3dmm", "feastnet"} <= set(ARCHITECTURES.names())
    assert {"euclidean", "euclidean_std", "dr", "dr_norm", "dr_norm_vertex"} <= set(REPRESENTATIONS.names())
