"""Memory estimates for inference: what a prediction needs, what the machine has, and budgets.

The resolution a pair runs at (``max_side``), its estimated peak, and the budget check that
:func:`frsnet.predict` and ``frsnet predict`` share live here too (:func:`check_memory`).

The per-pixel costs are measured (docs/benchmarks.md, docs/scaling.md); :mod:`frsnet.api` and the
tiler (:mod:`frsnet.models.tiling`) use them to decide between whole-image and tiled prediction.
"""
from __future__ import annotations

import contextlib
import math
import re
from pathlib import Path

import torch

# Peak memory of an eval forward (the lean path of frsnet.ops.strips), measured for the larger
# frsnet_aa on CPU in fp32 by `frsnet bench` (docs/scaling.md): 0.49 GiB at 1280x720 and 2.53 GiB at
# 3840x2160, i.e. about 0.25 GiB fixed plus 300 B per pixel of the prediction resolution (before the
# lean path: 1.0-1.3 kB). 400 B leaves a third in hand for the allocator's slack.
MODEL_BYTES_PER_PIXEL = 400
FIXED_BYTES = 256 * 2**20
# What stays whole at full resolution: the decoded images (uint8 as decoded, both views: 6 B), the
# seed and the disparity (float32: 8 B), a view's transient float copy for the first pass (12 B) and
# the outputs written from them in row blocks (colour image, encoders, PLY). docs/scaling.md.
FULL_RES_BYTES_PER_PIXEL = 32
MIN_TILE_PIXELS = 1024 * 768
"""The smallest network pass (px) a memory budget must allow: below it even tiles (whose windows
carry a halo and the disparity search) are refused with :class:`InsufficientMemoryError`."""


class InsufficientMemoryError(MemoryError):
    """The estimated peak memory of a prediction exceeds what is available (message says how much)."""


def model_bytes(pixels: float) -> int:
    """Estimated working memory (bytes) of one network pass over ``pixels`` px."""
    return int(FIXED_BYTES + MODEL_BYTES_PER_PIXEL * pixels)


def pixels_for(budget: float) -> float:
    """px one network pass can cover within ``budget`` bytes of working memory (0 if none)."""
    return max(budget - FIXED_BYTES, 0) / MODEL_BYTES_PER_PIXEL


def gib(n: float) -> str:
    return f"{n / 2**30:.1f} GiB"


_UNITS = {"": 1, "B": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}


def parse_size(text: str | int | float) -> int:
    """``"8G"``, ``"512M"``, ``"1.5GiB"``, ``"2e9"`` or a number → bytes (binary units); ``ValueError``."""
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        value, unit = float(text), ""
    else:
        m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([KMGT]?)(?:i?B)?\s*", str(text), re.IGNORECASE)
        if not m:
            raise ValueError(f"cannot read a memory size from {text!r}; write e.g. 8G, 512M or 1.5GiB")
        value, unit = float(m.group(1)), m.group(2).upper()
    if not value > 0:
        raise ValueError(f"a memory size must be positive, got {text!r}")
    return int(value * _UNITS[unit])


def available_memory(device: torch.device | str = "cpu") -> int | None:
    """Bytes that can still be allocated on ``device`` (host RAM honouring cgroup limits); None if unknown."""
    device = torch.device(device)
    if device.type == "cuda":
        free, _ = torch.cuda.mem_get_info(device)
        return int(free)
    avail = None
    with contextlib.suppress(OSError, ValueError):
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    # a container's memory limit (cgroup v2, then v1) can be far below the machine's free memory
    for limit_file, usage_file in (
        ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
        ("/sys/fs/cgroup/memory/memory.limit_in_bytes", "/sys/fs/cgroup/memory/memory.usage_in_bytes"),
    ):
        with contextlib.suppress(OSError, ValueError):
            limit = Path(limit_file).read_text().strip()
            if limit != "max" and int(limit) < 2**60:
                left = int(limit) - int(Path(usage_file).read_text().strip())
                avail = left if avail is None else min(avail, left)
                break
    return avail


# ------------------------------------------------------------------ a pair's size and its budget
def prediction_size(height: int, width: int, max_side: int | None) -> tuple[int, int]:
    """Resolution the network runs at: the input size, downscaled so the longer side is ``<= max_side``."""
    if max_side is None or max(height, width) <= max_side:
        return height, width
    if max_side < 1:
        raise ValueError(f"max_side must be >= 1, got {max_side}")
    s = max_side / max(height, width)
    return max(1, round(height * s)), max(1, round(width * s))


def estimate_peak_bytes(height: int, width: int, max_side: int | None = None) -> tuple[int, int]:
    """Estimated peak memory ``(host_bytes, model_bytes)`` of predicting one ``height x width`` pair.

    ``model_bytes`` is what the network needs (on the device it runs on); ``host_bytes`` covers
    decoding the full-resolution images and writing the outputs.
    """
    ph, pw = prediction_size(height, width, max_side)
    return FULL_RES_BYTES_PER_PIXEL * height * width, FIXED_BYTES + MODEL_BYTES_PER_PIXEL * ph * pw


def suggest_max_side(height: int, width: int, budget: int) -> int:
    """Largest ``max_side`` (a multiple of 32) whose model memory fits in ``budget`` bytes (>= 32)."""
    px = pixels_for(budget)  # pixels we can afford
    aspect = min(height, width) / max(height, width)
    side = int(math.sqrt(px / aspect)) if aspect > 0 else 0
    return max(32, side // 32 * 32)


def check_whole(height: int, width: int, max_side: int | None, budget: int, name: str) -> None:
    """For a network that cannot be tiled: :class:`InsufficientMemoryError` with a ``--max-side``
    that fits unless the whole-image pass fits in ``budget`` bytes."""
    ph, pw = prediction_size(height, width, max_side)
    if model_bytes(ph * pw) > budget:
        raise InsufficientMemoryError(
            f"{name}: predicting at {pw}x{ph} needs about {gib(model_bytes(ph * pw))} but {gib(budget)} is "
            f"left and this network cannot be tiled; try --max-side {suggest_max_side(height, width, budget)}")


def check_memory(height: int, width: int, max_side: int | None, device: torch.device | str, name: str,
                 max_memory: int | None = None) -> int:
    """Bytes of working memory the network may use for this pair (the budget for
    :class:`~frsnet.models.tiling.Budgeted`: over it, the pair is predicted in tiles).

    ``max_memory``: bytes the prediction may use on the device the network runs on (the host's RAM,
    the decoded images and outputs included, on a CPU; the GPU's memory on CUDA); default: what is
    free there. Raises :class:`InsufficientMemoryError` (naming ``name``) when not even tiles fit.
    """
    device = torch.device(device)
    host, _ = estimate_peak_bytes(height, width, max_side)  # decoded images and outputs
    host_avail = available_memory("cpu")
    on_host = device.type != "cuda"
    if host_avail is not None and host >= host_avail:
        raise InsufficientMemoryError(
            f"{name}: even decoding a {width}x{height} image needs about {gib(host)} of memory but only "
            f"{gib(host_avail)} is available; downscale the image first"
        )
    free = available_memory(device) if not on_host else host_avail
    limit = max_memory if max_memory is not None else free
    if limit is None:
        return 2**62  # unknown: run whole
    if max_memory is not None and free is not None:
        limit = min(limit, free)
    budget = limit - host if on_host else limit
    need = model_bytes(MIN_TILE_PIXELS)
    if budget < need:
        what = f"{gib(host)} for the images and outputs and " if on_host else ""
        src = f"--max-memory {gib(max_memory)}" if max_memory is not None else f"{gib(limit)} free"
        raise InsufficientMemoryError(
            f"{name}: a {width}x{height} pair needs at least {what}{gib(need)} for the smallest tile, "
            f"but {src} leaves {gib(max(budget, 0))}"
        )
    return int(budget)
