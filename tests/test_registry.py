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


def test_a_declared_plugin_is_imported_on_its_first_lookup(tmp_path, monkeypatch):
    """A plug-in of a higher layer is declared by module name: listed, and loaded when asked for."""
    import sys

    reg = Registry("widget")
    (tmp_path / "widget_plugin_for_test.py").write_text(
        "from test_registry_target import REG\n@REG.register('late')\nclass Late:\n    pass\n")
    (tmp_path / "test_registry_target.py").write_text("REG = None\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    import test_registry_target

    test_registry_target.REG = reg
    reg.declare("late", "widget_plugin_for_test")
    assert "late" in reg and reg.names() == ["late"] and "widget_plugin_for_test" not in sys.modules
    assert reg.get("late").name == "late" and "widget_plugin_for_test" in sys.modules
    reg.declare("ghost", "test_registry_target")  # a module that does not register the name
    with pytest.raises(SpectralMeshError, match="widget 'ghost': test_registry_target did not register it"):
        reg.get("ghost")
    monkeypatch.delitem(sys.modules, "widget_plugin_for_test")


def test_the_validated_k_criterion_needs_no_import_by_the_caller():
    """``prepare(k="auto", k_criterion="validated")`` from Python: the library loads the criterion."""
    import subprocess
    import sys

    code = ("import sys; from spectralmesh.spectral.k_criteria import get_k_criterion; "
            "assert 'spectralmesh.workflows.choose_k' not in sys.modules; "
            "print(type(get_k_criterion('validated')).__module__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "spectralmesh.workflows.choose_k"
