"""Photo sources of the synthetic generator (frsnet/data/synthetic/photos.py); no test needs the
photo cache (scripts/fetch_photos.py) or the network: folders are made here."""
import numpy as np
import pytest
from PIL import Image

from frsnet.data import synthetic as S
from frsnet.data.synthetic import PhotoFolder, SyntheticStereoDataset
from frsnet.data.synthetic.photos import photo_source

H, W = 48, 96
COLOURS = [(200, 40, 40), (40, 200, 40), (40, 40, 200)]


@pytest.fixture
def photo_dir(tmp_path):
    """Three small PNGs, each one dominant colour with some texture."""
    rng = np.random.default_rng(0)
    for i, c in enumerate(COLOURS):
        tex = S.value_noise(rng, 120, 200, 1, base_cell=8)
        img = np.clip(np.array(c, np.float32) * (0.8 + 0.4 * tex), 0, 255).astype(np.uint8)
        Image.fromarray(img).save(tmp_path / f"p{i}.png")
    (tmp_path / "notes.txt").write_text("not an image")
    return tmp_path


def test_folder_loads_lazily_downscaled_and_bounded(photo_dir):
    f = PhotoFolder(photo_dir, max_side=100, max_bytes=1)
    assert len(f) == 3 and f.files == ["p0.png", "p1.png", "p2.png"]
    a = f[1]
    assert a.dtype == np.float32 and a.shape == (60, 100, 3) and 0 <= a.min() and a.max() <= 1
    assert abs(float(a[..., 1].mean()) - 200 / 255) < 0.05  # the green one
    f[0]
    assert len(f._cache) == 1  # max_bytes: only the most recent photo stays decoded
    np.testing.assert_array_equal(f[1], a)  # re-read from disk: the same array


def test_manifest_kinds_select_photos(photo_dir):
    (photo_dir / "MANIFEST.tsv").write_text(
        "file\tpackage\tversion\toriginal_path\tlicence\twidth\theight\ttexture\tkind\n"
        "p0.png\tx\t1\t/a\tGPL-2+\t200\t120\t0.5\tphoto\n"
        "p1.png\tx\t1\t/b\tGPL-2+\t200\t120\t0.5\tgraphic\n"
        "p2.png\tx\t1\t/c\tGPL-2+\t200\t120\t0.5\tphoto\n"
        "gone.png\tx\t1\t/d\tGPL-2+\t200\t120\t0.5\tphoto\n")
    assert PhotoFolder(photo_dir).files == ["p0.png", "p2.png"]
    assert PhotoFolder(photo_dir, kinds=None).files == ["p0.png", "p1.png", "p2.png"]


def test_dataset_with_a_photo_folder(photo_dir):
    kw = dict(size=(H, W), length=10, seed=1, max_disp=16, photometric=False)
    a = SyntheticStereoDataset(mode="photo", photos=str(photo_dir), **kw)
    b = SyntheticStereoDataset(mode="photo", photos=photo_dir, **kw)
    sk = SyntheticStereoDataset(mode="photo", photos="skimage", **kw)
    assert a.photos == str(photo_dir.resolve())
    for i in range(4):
        s, t = a.sample(i), b.sample(i)
        for k in ("left", "right", "disp", "noc"):
            np.testing.assert_array_equal(getattr(s, k), getattr(t, k))
        assert not np.array_equal(s.left, sk.sample(i).left)
        # the left view is a crop of one of the three photos: one channel dominates
        m = s.left.reshape(-1, 3).mean(0)
        assert m.max() > 0.55 and np.sort(m)[1] < 0.3
        assert 0 <= s.disp.min() and s.disp.max() <= 16
    # layered scenes texture layers with them; deterministic too
    la = SyntheticStereoDataset(mode="layers", photos=str(photo_dir), **kw)
    lb = SyntheticStereoDataset(mode="layers", photos=str(photo_dir), **kw)
    for i in range(2):
        np.testing.assert_array_equal(la.sample(i).right, lb.sample(i).right)


def test_pairs_do_not_depend_on_the_process_cache(photo_dir):
    """A fresh folder (nothing decoded) and one that has read every photo give the same pairs."""
    from frsnet.data.synthetic import photos as P

    kw = dict(size=(H, W), length=10, seed=4, mode="mixed", max_disp=16, photos=str(photo_dir))
    warm = [SyntheticStereoDataset(**kw).sample(i).left for i in range(3)]
    P._FOLDERS.clear()
    cold = [SyntheticStereoDataset(**kw).sample(i).left for i in (2, 1, 0)][::-1]
    for x, y in zip(warm, cold):
        np.testing.assert_array_equal(x, y)


def test_auto_uses_the_cache_only_when_present(photo_dir, monkeypatch, tmp_path):
    monkeypatch.setenv("FRSNET_PHOTO_DIR", str(photo_dir))
    assert photo_source("auto") == str(photo_dir.resolve())
    monkeypatch.setenv("FRSNET_PHOTO_DIR", str(tmp_path / "missing"))
    assert photo_source("auto") == "skimage"
    kw = dict(size=(H, W), length=4, seed=3, mode="mixed", max_disp=16)
    for i in range(2):
        np.testing.assert_array_equal(SyntheticStereoDataset(photos="auto", **kw).sample(i).left,
                                      SyntheticStereoDataset(**kw).sample(i).left)
    # "none": procedural textures only
    assert photo_source("none") == "none"
    s = SyntheticStereoDataset(photos="none", **kw).sample(0)
    assert np.isfinite(s.left).all()


def test_bad_photo_folders(tmp_path):
    with pytest.raises(FileNotFoundError):
        SyntheticStereoDataset((H, W), photos=str(tmp_path / "nope"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no images"):
        SyntheticStereoDataset((H, W), photos=str(tmp_path / "empty"))


def test_synth_cli_photo_and_camera_options(tmp_path, capsys):
    from frsnet.cli.main import main

    out = tmp_path / "s"
    assert main(["synth", str(out), "--count", "1", "--height", "48", "--width", "96", "--camera", "default",
                 "--photos", "none"]) == 0
    assert (out / "left" / "000000.png").is_file()
    capsys.readouterr()
    bad = tmp_path / "bad"
    assert main(["synth", str(bad), "--count", "1", "--height", "48", "--width", "96",
                 "--photos", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--photos" in err and not bad.exists()
