"""Memory estimates for inference: what a prediction needs, what the machine has, and budgets.

The per-pixel costs are measured (docs/benchmarks.md, docs/scaling.md); :mod:`frsnet.api` and the
tiler (:mod:`frsnet.models.tiling`) use them to decide between whole-image and tiled prediction.
"""
from __future__ import annotations

import contextlib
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
