"""``data.crops``: every batch cut to one of several shapes, drawn per batch, the same after a resume."""
from pathlib import Path

import numpy as np
import pytest
import torch

from frsnet.train import trainer as T
from frsnet.train.config import load_config
from frsnet.train.data import batch_crop

TINY = Path(__file__).resolve().parents[1] / "configs" / "tiny_test.yaml"


def _batch(b=3, h=10, w=14, seed=0):
    g = torch.Generator().manual_seed(seed)
    return {"left": torch.rand(b, 3, h, w, generator=g), "right": torch.rand(b, 3, h, w, generator=g),
            "disp": torch.rand(b, 1, h, w, generator=g) * 20, "valid": torch.rand(b, 1, h, w, generator=g) > 0.3,
            "name": [f"p{i}" for i in range(b)]}


def test_batch_crop_is_one_window_of_a_drawn_shape():
    crops = [[4, 6], [10, 5], [7, 14]]
    for s in range(20):
        batch = _batch(seed=s)
        out = batch_crop(batch, crops, np.random.default_rng([s, 0xC409]))
        # the same draws, in the documented order: the shape, then the window's top, then its left
        rng = np.random.default_rng([s, 0xC409])
        ch, cw = crops[int(rng.integers(len(crops)))]
        y0, x0 = int(rng.integers(10 - ch + 1)), int(rng.integers(14 - cw + 1))
        for k in ("left", "right", "disp", "valid"):
            ref = torch.empty((batch[k].shape[0], batch[k].shape[1], ch, cw), dtype=batch[k].dtype)
            for i in range(ch):  # explicit copy, pixel row by pixel row
                for j in range(cw):
                    ref[:, :, i, j] = batch[k][:, :, y0 + i, x0 + j]
            assert torch.equal(out[k], ref), k
        assert out["name"] == batch["name"]


def test_batch_crop_draws_every_shape_and_every_position():
    crops = [[4, 6], [10, 5]]
    shapes, lefts = set(), set()
    batch = _batch()
    batch["left"] = torch.arange(14.0).expand(3, 3, 10, 14).clone()  # column index as the pixel value
    for s in range(200):
        out = batch_crop(batch, crops, np.random.default_rng(s))
        shapes.add(tuple(out["left"].shape[-2:]))
        lefts.add(int(out["left"][0, 0, 0, 0]))
    assert shapes == {(4, 6), (10, 5)}
    assert lefts == set(range(14 - 5 + 1))  # every left edge either shape can have, and no other


def test_batch_crop_refuses_a_shape_larger_than_the_items():
    with pytest.raises(ValueError, match="does not fit"):
        batch_crop(_batch(h=10, w=14), [[12, 6]], np.random.default_rng(0))


@pytest.mark.parametrize("bad, match", [
    ("data.crops=[]", "non-empty list"),
    ("data.crops=[[48]]", "non-empty list"),
    ("data.crops=[[0,96]]", "non-empty list"),
    ("data.crops=[48,96]", "non-empty list"),
    ("data.crops=[[48,97]]", "must fit the items"),
])
def test_config_refuses_bad_crops(tmp_path, bad, match):
    with pytest.raises(ValueError, match=match):
        load_config(TINY, [f"out_dir={tmp_path}", bad])


def test_config_needs_items_of_one_size_for_real_data(tmp_path):
    with pytest.raises(ValueError, match="data.crop="):
        load_config(TINY, [f"out_dir={tmp_path}", "data.name=kitti", "data.root=x", "data.crops=[[24,48]]"])
    load_config(TINY, [f"out_dir={tmp_path}", "data.name=kitti", "data.root=x", "data.crop=[48,96]",
                       "data.crops=[[24,48],[48,96]]"])


def test_trainer_cuts_each_step_and_a_resume_cuts_the_same(tmp_path, monkeypatch):
    seen = []

    def recording(batch, crops, rng):
        out = batch_crop(batch, crops, rng)
        seen.append((tuple(out["left"].shape[-2:]), float(out["left"].sum())))
        return out

    monkeypatch.setattr(T, "batch_crop", recording)
    args = ["data.crops=[[48,48],[24,96]]", "train.checkpoint_every=2", "val.every=0", "resume=auto"]
    T.train(load_config(TINY, [f"out_dir={tmp_path / 'one'}", "train.steps=4", *args]))
    straight = list(seen)
    assert len(straight) == 4 and {s for s, _ in straight} <= {(48, 48), (24, 96)}
    seen.clear()
    T.train(load_config(TINY, [f"out_dir={tmp_path / 'two'}", "train.steps=2", *args]))
    T.train(load_config(TINY, [f"out_dir={tmp_path / 'two'}", "train.steps=4", *args]))
    assert seen == straight
