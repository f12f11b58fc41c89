"""FRSNet: fast, memory-lean, scalable deep stereo matching (iCFR, Raza et al., CSCS 2021).

Public surface::

    import frsnet
    model = frsnet.create_model("frsnet_aa", weights="default").eval()
    disp = model(left, right)          # (B, 3, H, W) in [0, 1] or uint8 -> (B, 1, H, W) pixels
    frsnet.list_models()
"""
from __future__ import annotations

__version__ = "0.1.0"

from .registry import create_model, list_models, register_model  # noqa: E402


def predict(*args, **kwargs):
    """Predict disparity for numpy arrays / PIL images; see :func:`frsnet.api.predict`."""
    from .api import predict as _predict

    return _predict(*args, **kwargs)


def check_pair(left, right):
    """Do the views look swapped or not rectified? See :func:`frsnet.pair_check.check_pair`."""
    from .pair_check import check_pair as _check_pair

    return _check_pair(left, right)


def rectifier(calibration, unit: str | None = None, alpha: float = 0.0):
    """Rectify raw views of a calibrated rig: ``frsnet.rectifier("stereo.yml", unit="mm")(left, right)``;
    see :class:`frsnet.rectify.Rectifier` (OpenCV stereoCalibrate files, ROS camera_info pairs)."""
    from .rectify import Rectifier

    return Rectifier(calibration, unit, alpha)


def align_rows(left, right):
    """Without a calibration: ``(right_aligned, fit)``, the right view's rows put on the left's (shift and
    roll from feature matches, only when the pair check calls the pair not rectified); see
    :func:`frsnet.row_align.align_rows`."""
    from .row_align import align_rows as _align_rows

    return _align_rows(left, right)


__all__ = ["create_model", "list_models", "register_model", "predict", "check_pair", "rectifier", "align_rows",
           "__version__"]
