"""The example sweep files, shipped with the package (the repository's ``sweeps/`` is a link to
this folder): `warpvdw examples` lists them and copies them out.

- ``quick.yaml``: the README's first run, a small slab sweep on the CPU (~22 s on 2 cores).
- ``quench.yaml``: the paper's quench experiment on the CPU.
- ``phase_diagram.yaml``: the production coexistence curve, GPU-sized.
- ``gradient_M.yaml``: interface width against M (28 min on a 2-core CPU; a GPU is better).
- ``critical_point.yaml``: slabs at T = 0.9-1.1 with two replicas, for the critical fit (2.2 h
  on a 2-core CPU).

Each file's header says what it is for, the device it is sized for and its measured time.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from warpvdw.io import write_text_atomic

__all__ = ["example_names", "example_text", "copy_examples"]


def example_names() -> list[str]:
    """Names of the shipped sweep files (without .yaml), sorted."""
    return sorted(p.name[:-5] for p in resources.files(__name__).iterdir()
                  if p.name.endswith(".yaml"))


def example_text(name: str) -> str:
    """The text of example ``name`` (with or without .yaml). Raises KeyError naming the
    allowed names for an unknown one."""
    stem = name[:-5] if name.endswith(".yaml") else name
    if stem not in example_names():
        raise KeyError(f"examples: no example {name!r}; allowed: {', '.join(example_names())}")
    return resources.files(__name__).joinpath(stem + ".yaml").read_text(encoding="utf-8")


def copy_examples(names, to: Path) -> list[Path]:
    """Copy the examples ``names`` (all when empty) into folder ``to`` (created); a file that
    is already there is left alone. Returns the files written."""
    to = Path(to)
    to.mkdir(parents=True, exist_ok=True)
    written = []
    for name in names or example_names():
        stem = name[:-5] if name.endswith(".yaml") else name
        text = example_text(stem)
        target = to / f"{stem}.yaml"
        if target.exists():
            continue
        written.append(write_text_atomic(target, text))
    return written
