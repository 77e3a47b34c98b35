"""Device selection: ``cpu``, ``cuda`` or ``cuda:N``, defaulting to CUDA when Warp sees a GPU."""

from __future__ import annotations

import re

import warp as wp

_DEVICE_PATTERN = re.compile(r"^(cpu|cuda|cuda:\d+)$")


def init_warp() -> None:
    """Initialise Warp once, quietly."""
    wp.config.quiet = True
    wp.init()


def resolve_device(name: str | None = None) -> str:
    """Return a Warp device name for ``name``.

    ``None`` or ``"auto"`` picks ``"cuda:0"`` when Warp sees a GPU, else ``"cpu"``. Anything
    else must be ``cpu``, ``cuda`` or ``cuda:N`` for an existing device; otherwise ValueError.
    """
    init_warp()
    n_gpu = wp.get_cuda_device_count()
    if name is None or name == "auto":
        return "cuda:0" if n_gpu > 0 else "cpu"
    if not isinstance(name, str) or not _DEVICE_PATTERN.match(name):
        raise ValueError(f"device: got {name!r}; allowed: 'cpu', 'cuda', 'cuda:N' or 'auto'")
    if name == "cpu":
        return name
    index = 0 if name == "cuda" else int(name.split(":")[1])
    if index >= n_gpu:
        here = ", ".join(["'cpu'"] + [f"'cuda:{k}'" for k in range(n_gpu)])
        raise ValueError(f"device: got {name!r}, but Warp sees {n_gpu} CUDA device"
                         f"{'s' if n_gpu != 1 else ''} here; allowed: {here} or 'auto'")
    return f"cuda:{index}"


def device_description(device: str) -> str:
    """Human-readable device name, e.g. ``'cuda:0 (NVIDIA H100 80GB HBM3)'`` or the CPU model."""
    init_warp()
    d = wp.get_device(device)
    if d.is_cpu:
        try:
            with open("/proc/cpuinfo") as f:
                for line in f:
                    if line.startswith("model name"):
                        return f"cpu ({line.split(':', 1)[1].strip()})"
        except OSError:
            pass
        return "cpu"
    return f"{device} ({d.name})"
