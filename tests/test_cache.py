"""spectralmesh.cache.cached: reuse a valid entry, rebuild a corrupt or stale one, survive a read-only cache."""
import json

from spectralmesh.cache import cached


def _io(calls):
    def build():
        calls.append("build")
        return {"key": "k1"}

    def load(p):
        return json.loads(p.read_text())

    def save(a, p):
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(a))

    return build, load, save


def test_built_once_then_loaded(tmp_path):
    calls = []
    build, load, save = _io(calls)
    p = tmp_path / "c" / "a.json"
    assert cached(p, build, load, save) == {"key": "k1"} and p.is_file()
    assert cached(p, build, load, save) == {"key": "k1"}
    assert calls == ["build"]


def test_corrupt_or_stale_entry_is_rebuilt_and_replaced(tmp_path):
    calls = []
    build, load, save = _io(calls)
    p = tmp_path / "a.json"
    p.write_text("{not json")
    assert cached(p, build, load, save) == {"key": "k1"} and json.loads(p.read_text()) == {"key": "k1"}
    p.write_text(json.dumps({"key": "old"}))
    assert cached(p, build, load, save, valid=lambda a: a["key"] == "k1") == {"key": "k1"}
    assert calls == ["build", "build"] and json.loads(p.read_text()) == {"key": "k1"}


def test_unwritable_cache_and_use_cache_false(tmp_path):
    calls = []
    build, load, _ = _io(calls)

    def save(a, p):
        raise PermissionError("read-only")

    p = tmp_path / "a.json"
    assert cached(p, build, load, save) == {"key": "k1"}
    assert cached(p, build, load, save, use_cache=False) == {"key": "k1"} and not p.exists()
    assert calls == ["build", "build"]


def test_a_rebuilt_entry_is_named_and_a_loader_fault_is_not_hidden(tmp_path):
    """Issue 29: the entry that cannot be read is named when it is rebuilt; a bug in the loader
    (not an unreadable file) propagates instead of being taken for a corrupt entry."""
    import pytest

    calls, said = [], []
    build, load, save = _io(calls)
    p = tmp_path / "a.json"
    p.write_text("{not json")
    cached(p, build, load, save, say=said.append)
    p.write_text(json.dumps({"key": "old"}))
    cached(p, build, load, save, valid=lambda a: a["key"] == "k1", say=said.append)
    assert len(said) == 2 and all(str(p) in s for s in said)
    assert "cannot be read" in said[0] and "other inputs" in said[1]

    def buggy(path):
        raise TypeError("a bug in the loader")

    with pytest.raises(TypeError, match="a bug in the loader"):
        cached(p, build, buggy, save, say=said.append)
    assert calls == ["build", "build"]
