"""What a benchmark records about the machine and its own process: resident memory from
``/proc/self/status``, available memory, the load average, the processor's name, and the
environment record every benchmark file starts with. Linux ``/proc`` readers return ``None``
elsewhere."""
from __future__ import annotations

import datetime as _dt
import os
import platform

import torch


def _proc_kb_field(path: str, field: str) -> int | None:
    """The ``field:  N kB`` line of a ``/proc`` file in bytes; None where unreadable or absent."""
    try:
        with open(path) as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def _proc_status_bytes(field: str) -> int | None:
    """A ``kB`` field of ``/proc/self/status`` (``VmHWM``, ``VmRSS``, ``VmSize``) in bytes; None off Linux."""
    return _proc_kb_field("/proc/self/status", field)


def available_memory_bytes() -> int | None:
    """``MemAvailable`` of ``/proc/meminfo`` in bytes (None where unknown)."""
    return _proc_kb_field("/proc/meminfo", "MemAvailable")


def _load() -> float | None:
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


def _now() -> str:
    return _dt.datetime.now().astimezone().isoformat(timespec="seconds")


def cpu_name() -> str:
    """The processor's model name (``lscpu``'s "Model name", from ``/proc/cpuinfo``)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def environment(device: str, precision: str) -> dict:
    meta = {
        "started": _now(), "device": device, "precision": precision, "torch": torch.__version__,
        "python": platform.python_version(), "host_cpu": cpu_name(), "cpu_count": os.cpu_count(),
        "torch_threads": torch.get_num_threads(), "load_before": _load(),
        "mem_available_bytes": available_memory_bytes(),
        "flops_note": "FlopCounterMode: conv/matmul counted as 2 x MACs; elementwise, grid_sample, softmax not counted",
    }
    if device == "cuda" and torch.cuda.is_available():
        meta["gpu"] = torch.cuda.get_device_name(0)
        meta["gpu_memory_bytes"] = torch.cuda.get_device_properties(0).total_memory
        meta["cuda"] = torch.version.cuda
    return meta
