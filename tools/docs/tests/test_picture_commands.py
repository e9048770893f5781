"""The docs' picture commands that drive a browser or Blender (tools/docs/studio_pictures.py,
tools/docs/blender_picture.py): their command lines and one-line errors, without running either."""
import pytest


@pytest.mark.parametrize("name", ["studio_pictures", "blender_picture"])
def test_help(name, capsys):
    import importlib

    mod = importlib.import_module(f"tools.docs.{name}")
    with pytest.raises(SystemExit) as e:
        mod.main(["--help"])
    assert e.value.code == 0 and f"python -m tools.docs.{name}" in capsys.readouterr().out


@pytest.mark.parametrize("name, flag", [("studio_pictures", "--model"), ("studio_pictures", "--pose-map"),
                                        ("blender_picture", "--model")])
def test_a_missing_folder_is_one_line(name, flag, tmp_path, capsys):
    import importlib

    mod = importlib.import_module(f"tools.docs.{name}")
    out = tmp_path / ("pictures" if name == "studio_pictures" else "x.png")
    assert mod.main([flag, str(tmp_path / "nowhere"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"spectralmesh: error: {flag} {tmp_path / 'nowhere'}: no such "
                   f"{'pose map' if flag == '--pose-map' else 'model'} folder"]
    assert not out.exists()


def test_studio_pictures_needs_a_folder_to_read(tmp_path, capsys):
    from tools.docs.studio_pictures import main

    with pytest.raises(SystemExit) as e:
        main(["--out", str(tmp_path)])
    assert e.value.code == 2 and "give --model, --pose-map or both" in capsys.readouterr().err


def test_blender_picture_without_blender_is_one_line(tmp_path, monkeypatch, capsys):
    from tools.docs.blender_picture import main

    monkeypatch.setenv("PATH", str(tmp_path))  # no blender on it
    assert main(["--model", str(tmp_path), "--out", str(tmp_path / "x.png")]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "spectralmesh: error: blender not found on the PATH: apt-get install blender python3-numpy"]


def test_the_kits_they_drive_with_are_there():
    """Both commands drive the page and Blender with the product tests' kits (tests/studio/browser_kit.py,
    tests/apps/export/blender_kit.py): they import without starting anything."""
    from tools.docs import blender_picture, studio_pictures

    assert callable(studio_pictures._kit().press) and callable(studio_pictures._kit().open_studio_page)
    assert callable(blender_picture._kit().run_blender) and blender_picture._kit().SCRIPT.is_file()
