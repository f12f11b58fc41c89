"""Keep freed CPU memory in the process: glibc ``malloc`` settings for PyTorch on the CPU.

PyTorch has no caching allocator on the CPU: every tensor is a ``malloc`` and every free a ``free``.
By default glibc serves blocks above its (dynamic) mmap threshold with a fresh ``mmap`` and gives them
back with ``munmap``, and trims the heap top when much is free, so a training step that makes and drops
the same multi-MiB activations every step pays a page fault per 4 KiB page, every time. Raising the
mmap threshold to 32 MiB and the trim threshold far above any working set keeps those pages in
the process and reuses them:

    M_MMAP_THRESHOLD = 32 MiB   (blocks below it come from the heap; glibc starts at 128 KiB)
    M_TRIM_THRESHOLD = 2 GiB    (free heap top kept up to this; mallopt takes an int)
    M_TOP_PAD        = 256 MiB  (each heap growth asks for this much extra)

— what ``MALLOC_MMAP_THRESHOLD_`` / ``MALLOC_TRIM_THRESHOLD_`` / ``MALLOC_TOP_PAD_`` do when set before
start-up, applied at run time with ``mallopt``. Measured: ``frsnet_aa_fast`` training at 192×384,
batch 4, one thread, 1.12 → 1.38 pairs/s (docs/training.md). The price: the resident size stays at
the peak the process reached (memory freed is not returned to the system), which is why
``frsnet train`` uses it (``train.tune_malloc``, on by default) and inference does not. Elsewhere than
glibc (macOS, Windows, musl) it does nothing.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import sys

M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD = -1, -2, -3  # glibc <malloc.h>

SETTINGS = {M_MMAP_THRESHOLD: 32 * 2**20, M_TRIM_THRESHOLD: 2**31 - 1, M_TOP_PAD: 256 * 2**20}


def _libc():
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
    except OSError:
        return None
    if not hasattr(libc, "mallopt") or not hasattr(libc, "gnu_get_libc_version"):
        return None  # not glibc (e.g. musl has no mallopt tunables)
    return libc


def tune_malloc(settings: dict[int, int] | None = None) -> bool:
    """Apply :data:`SETTINGS` (or ``settings``, ``{mallopt parameter: value}``) with glibc's ``mallopt``.

    Returns True when every setting was accepted, False where there is no glibc (nothing changed)."""
    libc = _libc()
    if libc is None:
        return False
    libc.mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    libc.mallopt.restype = ctypes.c_int
    ok = True
    for param, value in (settings or SETTINGS).items():
        ok &= libc.mallopt(int(param), int(min(value, 2**31 - 1))) == 1
    return bool(ok)
