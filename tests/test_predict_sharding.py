"""``frsnet predict`` on large batches: the split of pairs across ranks, ``--skip-existing`` resuming a
stopped batch, and two ``torchrun`` processes (gloo, CPU) writing every pair once."""
import os
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from frsnet.io.pfm import read_pfm
from predict_helpers import SRC, fake_model, make_pair, run_cli  # noqa: F401  (fake_model: a fixture)


@pytest.mark.parametrize("count", [0, 1, 2, 5, 17])
@pytest.mark.parametrize("world", [1, 2, 3, 8])
def test_shards_are_disjoint_and_complete(count, world):
    from frsnet.cli.predict import shard

    items = list(range(count))
    parts = [shard(items, r, world) for r in range(world)]
    assert sorted(x for p in parts for x in p) == items
    assert all(len(set(a) & set(b)) == 0 for i, a in enumerate(parts) for b in parts[i + 1:])
    assert max(map(len, parts)) - min(map(len, parts)) <= 1
    with pytest.raises(ValueError):
        shard(items, world, world)


def test_skip_existing_resumes_a_batch(tmp_path, fake_model, capsys):
    (tmp_path / "L").mkdir(), (tmp_path / "R").mkdir()
    for i in range(3):
        lp, rp = make_pair(tmp_path / "in", f"p{i}")
        Image.open(lp).save(tmp_path / "L" / f"{i}.png")
        Image.open(rp).save(tmp_path / "R" / f"{i}.png")
    out = tmp_path / "out"
    rc, so, se = run_cli([tmp_path / "L", tmp_path / "R", "-o", out], capsys)
    assert rc == 0 and len(fake_model.seen) == 3
    (out / "1_disp.pfm").unlink()  # pair 1 was cut short
    before = (out / "0_disp.png").stat().st_mtime_ns
    rc, so, se = run_cli([tmp_path / "L", tmp_path / "R", "-o", out, "--skip-existing"], capsys)
    assert rc == 0, se
    assert len(fake_model.seen) == 4  # only pair 1 again
    assert "1/3 pairs" in so and "2 skipped (outputs exist)" in so
    assert (out / "1_disp.pfm").is_file() and (out / "0_disp.png").stat().st_mtime_ns == before


def test_torchrun_two_processes_write_every_pair_once(tmp_path):
    """gloo on the CPU: two ranks split a batch; the outputs equal a single process's."""
    (tmp_path / "L").mkdir(), (tmp_path / "R").mkdir()
    for i in range(5):
        lp, rp = make_pair(tmp_path / "in", f"p{i}", h=48, w=96)
        Image.open(lp).save(tmp_path / "L" / f"{i}.png")
        Image.open(rp).save(tmp_path / "R" / f"{i}.png")
    env = {**os.environ, "PYTHONPATH": str(SRC) + os.pathsep + os.environ.get("PYTHONPATH", ""),
           "OMP_NUM_THREADS": "1"}
    from frsnet.registry import create_model
    from frsnet.weights_io import save_weights

    weights = tmp_path / "tiny.safetensors"  # the same weights in every process
    save_weights(create_model("frsnet_aa_tiny"), weights)
    common = ["predict", str(tmp_path / "L"), str(tmp_path / "R"), "--model", "frsnet_aa_tiny",
              "--weights", str(weights), "--device", "cpu", "--passes", "1"]
    one = subprocess.run([sys.executable, "-m", "frsnet.cli.main", *common, "-o", str(tmp_path / "one")],
                         capture_output=True, text=True, env=env, timeout=300)
    assert one.returncode == 0, one.stderr
    two = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2",
                          "--master_port", "29517", "-m", "frsnet.cli.main", *common, "-o", str(tmp_path / "two")],
                         capture_output=True, text=True, env=env, timeout=300)
    assert two.returncode == 0, two.stderr
    assert two.stdout.count("frsnet predict: 5/5 pairs") == 1 and "2 ranks" in two.stdout  # rank 0 reports
    names = sorted(p.name for p in (tmp_path / "one").iterdir())
    assert names == sorted(p.name for p in (tmp_path / "two").iterdir()) and len(names) == 15
    for n in names:
        if n.endswith(".pfm"):
            np.testing.assert_array_equal(read_pfm(tmp_path / "one" / n), read_pfm(tmp_path / "two" / n))
