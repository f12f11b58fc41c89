"""All-or-nothing writes: a failure leaves neither the target nor a temporary file behind."""
import pytest

from frsnet.io.atomic import StagedOutputs, atomic_path, atomic_write_bytes


def test_atomic_write_replaces(tmp_path):
    p = tmp_path / "a.bin"
    p.write_bytes(b"old")
    atomic_write_bytes(p, b"new")
    assert p.read_bytes() == b"new"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.bin"]


def test_atomic_path_error_keeps_old_file(tmp_path):
    p = tmp_path / "a.bin"
    p.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_path(p) as tmp:
            assert tmp.parent == tmp_path and tmp.suffix == ".bin"
            tmp.write_bytes(b"half")
            raise RuntimeError("boom")
    assert p.read_bytes() == b"old"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.bin"]


def test_staged_outputs_all_or_nothing(tmp_path):
    with pytest.raises(RuntimeError):
        with StagedOutputs() as out:
            out.stage(tmp_path / "x.png").write_bytes(b"1")
            out.stage(tmp_path / "y.pfm").write_bytes(b"2")
            raise RuntimeError("third writer failed")
    assert list(tmp_path.iterdir()) == []
    with StagedOutputs() as out:
        out.stage(tmp_path / "x.png").write_bytes(b"1")
        out.write_with(tmp_path / "y.pfm", lambda t: t.write_bytes(b"2"))
    assert out.written == [tmp_path / "x.png", tmp_path / "y.pfm"]
    assert sorted(x.name for x in tmp_path.iterdir()) == ["x.png", "y.pfm"]


def test_staged_output_never_written_is_an_error(tmp_path):
    with pytest.raises(OSError, match="not written"):
        with StagedOutputs() as out:
            out.stage(tmp_path / "x.png").write_bytes(b"1")
            out.stage(tmp_path / "forgotten.png")
    assert list(tmp_path.iterdir()) == []
