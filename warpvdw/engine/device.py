"""Device selection: ``cpu``, ``cuda`` or ``cuda:N``, defaulting to CUDA when Warp sees a GPU."""

from __future__ import annotations

import os
import re
import sys
import tempfile

import warp as wp

_DEVICE_PATTERN = re.compile(r"^(cpu|cuda|cuda:\d+)$")


#: Set by `init_warp` when Warp found no CUDA driver (its own warning is not printed).
NO_CUDA_DRIVER = "no NVIDIA CUDA driver on this machine"
_init_notes: list[str] = []


def init_warp() -> None:
    """Initialise Warp once, quietly. Warp's native library prints "Could not find or load the
    NVIDIA CUDA driver" on every CPU-only machine; that line is caught here and said once,
    where it matters (`resolve_device` names it when a GPU is asked for); anything else the
    library prints passes through."""
    wp.config.quiet = True
    if getattr(init_warp, "done", False):
        return
    text = _capture_fd2(wp.init)
    init_warp.done = True
    kept = []
    for line in text.splitlines():
        if "Could not find or load the NVIDIA CUDA driver" in line:
            _init_notes.append(NO_CUDA_DRIVER)
        elif line.strip():
            kept.append(line)
    if kept:
        sys.stderr.write("\n".join(kept) + "\n")


def _capture_fd2(func) -> str:
    """Run ``func()`` with the process's file descriptor 2 sent to a temporary file (the
    native library writes there, below Python's sys.stderr); return what it wrote."""
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # no real stderr (e.g. captured by a tool)
        func()
        return ""
    sys.stderr.flush()
    saved = os.dup(fd)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), fd)
        try:
            func()
        finally:
            os.dup2(saved, fd)
            os.close(saved)
        tmp.seek(0)
        return tmp.read().decode(errors="replace")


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
        why = f" ({NO_CUDA_DRIVER})" if NO_CUDA_DRIVER in _init_notes else ""
        raise ValueError(f"device: got {name!r}, but Warp sees {n_gpu} CUDA device"
                         f"{'s' if n_gpu != 1 else ''} here{why}; allowed: {here} or 'auto'")
    return f"cuda:{index}"


def usable_cores() -> int:
    """CPU cores this process may run on (its affinity mask, e.g. a batch job's allocation)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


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
