"""glibc malloc tuning (frsnet/allocator.py): accepted, effective (no mmap per large tensor), used by training."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from frsnet.allocator import _libc, tune_malloc

ROOT = Path(__file__).resolve().parents[1]
GLIBC = _libc() is not None

# in a fresh process: how many mmapped blocks a 24 MiB tensor adds (glibc's mallinfo2().hblks)
PROBE = """
import ctypes, sys, torch
class Info(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in
                ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks", "keepcost")]
libc = ctypes.CDLL("libc.so.6"); libc.mallinfo2.restype = Info
if sys.argv[1] == "tuned":
    from frsnet.allocator import tune_malloc
    assert tune_malloc()
size = int(sys.argv[2])
before = libc.mallinfo2().hblks
t = torch.empty(size // 4)
print(libc.mallinfo2().hblks - before)
"""


def _mmapped_blocks(mode: str, size: int) -> int:
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""))
    r = subprocess.run([sys.executable, "-c", PROBE, mode, str(size)], capture_output=True, text=True, env=env,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    return int(r.stdout.strip())


@pytest.mark.skipif(not GLIBC, reason="glibc's mallopt only (elsewhere tune_malloc does nothing)")
def test_tuned_malloc_serves_large_tensors_from_the_heap():
    assert _mmapped_blocks("plain", 64 * 2**20) == 1  # above the raised threshold too: mmapped either way
    assert _mmapped_blocks("tuned", 64 * 2**20) == 1
    assert _mmapped_blocks("tuned", 24 * 2**20) == 0  # below the raised threshold: the heap, reusable


@pytest.mark.skipif(not GLIBC, reason="glibc's mallopt only")
def test_settings_are_accepted_and_a_bad_one_is_reported():
    assert tune_malloc() is True
    assert tune_malloc({1: 2**20}) is False  # M_MXFAST beyond glibc's largest fast-bin size: refused


def test_training_tunes_it_by_default(tmp_path, monkeypatch):
    import frsnet.allocator
    from frsnet.train import trainer as T
    from frsnet.train.config import load_config

    calls = []
    monkeypatch.setattr(frsnet.allocator, "tune_malloc", lambda *a: calls.append(1) or True)
    base = [f"out_dir={tmp_path / 'a'}", "train.steps=1", "val.every=0", "data.length=2", "data.mode=layers"]
    T.train(load_config(ROOT / "configs" / "tiny_test.yaml", base))
    assert calls == [1]
    base[0] = f"out_dir={tmp_path / 'b'}"
    T.train(load_config(ROOT / "configs" / "tiny_test.yaml", base + ["train.tune_malloc=false"]))
    assert calls == [1]
