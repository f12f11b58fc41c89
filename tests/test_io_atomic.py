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


# ------------------------------------------------------------------------------------ publish_together
import os  # noqa: E402
import stat  # noqa: E402

from frsnet.io.atomic import clean_stale_temps, is_temp_name, publish_together, temp_path_for  # noqa: E402


def _staged(tmp_path, names, old=()):
    for n in old:
        (tmp_path / n).write_bytes(b"old " + n.encode())
    items = []
    for n in names:
        t = temp_path_for(tmp_path / n)
        t.write_bytes(b"new " + n.encode())
        items.append((t, tmp_path / n))
    return items


@pytest.mark.parametrize("fail_at", [1, 2, 3])
def test_publish_together_rolls_back_when_a_rename_fails(tmp_path, monkeypatch, fail_at):
    names = ["a.png", "b.pfm", "c.png"]
    items = _staged(tmp_path, names, old=["b.pfm"])  # b replaces an older file, a and c are new
    real, calls = os.replace, []

    def flaky(src, dst):
        calls.append(dst)
        if len(calls) == fail_at:
            raise OSError(28, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(os, "replace", flaky)
    with pytest.raises(OSError, match="No space"):
        publish_together(items)
    monkeypatch.setattr(os, "replace", real)
    # exactly the state before: the new files gone, the replaced one back, no temporaries left
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.pfm"]
    assert (tmp_path / "b.pfm").read_bytes() == b"old b.pfm"


def test_publish_together_checks_every_destination_first(tmp_path):
    items = _staged(tmp_path, ["a.png", "b.png"])
    (tmp_path / "b.png").mkdir()  # a directory where the second file goes
    with pytest.raises(IsADirectoryError, match="b.png"):
        publish_together(items)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.png"]  # a.png never published


def test_publish_together_success_and_interrupt(tmp_path, monkeypatch):
    items = _staged(tmp_path, ["a.png", "b.png"], old=["a.png"])
    assert publish_together(items) == [tmp_path / "a.png", tmp_path / "b.png"]
    assert (tmp_path / "a.png").read_bytes() == b"new a.png"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.png", "b.png"]

    items = _staged(tmp_path, ["a.png", "b.png"])
    real, calls = os.replace, []

    def ctrl_c(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(src, dst)

    monkeypatch.setattr(os, "replace", ctrl_c)
    with pytest.raises(KeyboardInterrupt):
        publish_together(items)
    monkeypatch.setattr(os, "replace", real)
    assert (tmp_path / "a.png").read_bytes() == b"new a.png"  # the first run's files, as they were
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.png", "b.png"]


def test_published_files_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        atomic_write_bytes(tmp_path / "x.bin", b"1")
        with StagedOutputs() as out:
            out.stage(tmp_path / "y.png").write_bytes(b"2")
        os.umask(0o077)
        atomic_write_bytes(tmp_path / "z.bin", b"3")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "x.bin").stat().st_mode) == 0o644
    assert stat.S_IMODE((tmp_path / "y.png").stat().st_mode) == 0o644
    assert stat.S_IMODE((tmp_path / "z.bin").stat().st_mode) == 0o600


def test_temporary_names_and_stale_cleanup(tmp_path):
    t = temp_path_for(tmp_path / "000001.pfm")
    assert t.name.startswith(".000001.pfm.frsnet-tmp-") and t.suffix == ".pfm" and is_temp_name(t.name)
    dead = tmp_path / ".000002.pfm.frsnet-tmp-999999999-abcd.pfm"  # a SIGKILLed writer's (no such pid)
    dead.write_bytes(b"")
    keep = tmp_path / ".notes.txt"
    keep.write_bytes(b"mine")
    assert clean_stale_temps(tmp_path) == [dead]
    assert t.exists() and keep.exists()  # a live process's temporary and other hidden files stay


def test_remove_own_temps_sweeps_what_an_interrupt_left_untracked(tmp_path, monkeypatch):
    """An interrupt between creating a temporary and the caller's own clean-up (the race a SIGTERM to
    ``frsnet synth`` once hit: ``StagedOutputs.stage`` had created the file but not yet recorded it) leaves a
    file only the module knows about: the sweep the CLI runs as it stops removes it, and nothing published,
    removed, or created by another process."""
    from frsnet.io import atomic

    monkeypatch.setattr(atomic, "_LIVE", {})  # what other tests left registered is not this test's
    orphan = atomic.temp_path_for(tmp_path / "a.png")  # created, never handed to any clean-up
    with StagedOutputs() as out:  # published: the sweep must not touch it
        out.stage(tmp_path / "b.png").write_bytes(b"b")
    with atomic_path(tmp_path / "c.png") as tmp:
        tmp.write_bytes(b"c")
    removed_by_writer = atomic.temp_path_for(tmp_path / "d.png")
    atomic._remove_quietly(removed_by_writer)
    foreign = tmp_path / f".e.png{atomic.TMP_MARK}1-abcd.png"  # another process's, never in this registry
    foreign.write_bytes(b"e")
    assert orphan.exists()
    assert atomic.remove_own_temps() == [orphan]
    assert sorted(x.name for x in tmp_path.iterdir()) == sorted(["b.png", "c.png", foreign.name])
    assert atomic.remove_own_temps() == []  # nothing left to sweep


def test_remove_own_temps_leaves_a_parents_entries_alone(tmp_path, monkeypatch):
    from frsnet.io import atomic

    monkeypatch.setattr(atomic, "_LIVE", {})
    parent_tmp = atomic.temp_path_for(tmp_path / "p.png")
    real_getpid = os.getpid
    monkeypatch.setattr(atomic.os, "getpid", lambda: -12345)  # as in a forked child: another process id
    assert atomic.remove_own_temps() == []
    assert parent_tmp.exists()
    monkeypatch.setattr(atomic.os, "getpid", real_getpid)
    assert atomic.remove_own_temps() == [parent_tmp] and not parent_tmp.exists()
