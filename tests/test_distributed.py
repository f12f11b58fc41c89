"""DDP through torchrun on the CPU (gloo), and the resumable distributed sampler."""
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from frsnet.train.distributed import ResumableSampler, env_info

ROOT = Path(__file__).resolve().parents[1]


def test_sampler_splits_ranks_and_resumes():
    parts = [ResumableSampler(10, rank=r, world_size=3, seed=5) for r in range(3)]
    for p in parts:
        p.set_position(2)
    idx = [p.indices() for p in parts]
    assert all(len(i) == 4 for i in idx)  # ceil(10 / 3), padded by wrapping
    assert set(sum(idx, [])) == set(range(10))
    # same epoch -> same order; another epoch -> another order
    again = ResumableSampler(10, rank=1, world_size=3, seed=5)
    again.set_position(2)
    assert again.indices() == idx[1]
    big = ResumableSampler(1000, seed=5)
    first = big.indices()
    big.set_position(1)
    assert big.indices() != first and sorted(big.indices()) == list(range(1000))
    # resuming at position k yields exactly the tail
    again.set_position(2, start=3)
    assert list(again) == idx[1][3:] and len(again) == 1
    with pytest.raises(ValueError):
        ResumableSampler(0)


def test_env_info_defaults(monkeypatch):
    for k in ("RANK", "WORLD_SIZE", "LOCAL_RANK"):
        monkeypatch.delenv(k, raising=False)
    info = env_info()
    assert (info.rank, info.world_size, info.is_main, info.enabled) == (0, 1, True, False)


def test_torchrun_two_gloo_processes_end_identical(tmp_path):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    env["OMP_NUM_THREADS"] = "1"
    with socket.socket() as s:  # a free port for the rendezvous
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_addr", "127.0.0.1",
           "--master_port", str(port),
           "-m", "frsnet.cli.main", "train", "--config", str(ROOT / "configs" / "tiny_test.yaml"),
           f"out_dir={tmp_path}", "train.steps=4", "train.device=cpu",
           # two micro-batches per step: DDP reduces once, on the second (no_sync on the first)
           "train.accumulate=2", "data.length=16",
           f"debug.checksum_file={tmp_path}/sum_{{rank}}.txt"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        stdout, stderr = proc.communicate(timeout=300)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)  # torchrun and both workers
        stdout, stderr = proc.communicate()
        pytest.fail("torchrun run timed out:\n" + stderr[-4000:])
    assert proc.returncode == 0, stdout[-2000:] + stderr[-4000:]
    a, b = (tmp_path / "sum_0.txt").read_text(), (tmp_path / "sum_1.txt").read_text()
    assert a == b and len(a.strip()) == 64
    # rank 0 alone wrote the logs: one row per step, not two
    rows = (tmp_path / "train.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 4
    assert (tmp_path / "checkpoints" / "last.pt").is_file()
    assert (tmp_path / "frsnet_aa_tiny.safetensors").is_file()
