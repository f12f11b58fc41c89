"""The weights shipped inside the package (issue 8): they load, match their metadata and predict sanely."""
import numpy as np
import pytest
import torch

import frsnet
from frsnet import weights_io

BUNDLED = weights_io.list_bundled()


def test_default_model_has_bundled_weights():
    assert "frsnet_aa" in BUNDLED, "create_model('frsnet_aa', weights='default') needs src/frsnet/weights/frsnet_aa.safetensors"


@pytest.mark.parametrize("name", BUNDLED)
def test_metadata_matches_the_weights_model(name):
    path = weights_io.bundled_weights_path(name)
    meta = weights_io.read_metadata(path)
    assert meta["model"] == name
    model = frsnet.create_model(name, weights="default")
    assert model.max_disparity == meta["max_disparity"]
    for key in ("recipe", "steps", "data", "metrics"):
        assert key in meta, f"metadata of {name} lacks {key!r}"
    assert path.stat().st_size <= 20 * 2**20


@pytest.mark.parametrize("name", BUNDLED)
def test_training_history_is_lines_of_prose(name):
    """Each history entry describes a run in words (session 16 once stored the path of the history
    file instead of its lines)."""
    history = weights_io.read_metadata(weights_io.bundled_weights_path(name)).get("training_history", [])
    assert isinstance(history, list)
    for line in history:
        assert isinstance(line, str) and len(line) >= 30 and " " in line, f"not a history line: {line!r}"


@pytest.mark.parametrize("name", BUNDLED)
def test_prediction_on_a_real_crop_is_finite_and_in_range(name):
    skdata = pytest.importorskip("skimage.data", reason="scikit-image ships the Motorcycle pair")
    left, right, _ = skdata.stereo_motorcycle()
    crop = (slice(200, 296), slice(250, 442))  # 96x192, textured part of the bike
    model = frsnet.create_model(name, weights="default").eval()
    to_t = lambda a: torch.from_numpy(np.ascontiguousarray(a[crop])).permute(2, 0, 1)[None]  # noqa: E731
    with torch.no_grad():
        disp = model(to_t(left), to_t(right))
    assert disp.shape == (1, 1, 96, 192)
    assert torch.isfinite(disp).all()
    assert float(disp.min()) >= 0.0 and float(disp.max()) <= model.max_disparity + 1
    # a trained model does not predict a constant map on a textured real crop
    assert float(disp.std()) > 0.05
