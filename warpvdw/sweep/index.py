"""``DIR/index.csv``: one row per point (temperature, M, replica) of a sweep, kept up to date by
`warpvdw.sweep.run_sweep` as batches finish or fail (a rerun rebuilds it from the directory).

Columns (`COLUMNS`): ``temperature``, ``M``, ``replica``; ``batch_id`` and ``batch_file``
(relative to DIR) of the batch that holds the point; ``batch_state`` (finished, failed,
pending); the verdicts ``status`` and ``vapour_status`` (`warpvdw.scenes.coexistence`;
"pending" until the batch has finished); ``reason``: the point's ``status_reason`` (for an
unstable replica, why it was frozen), "batch failed: ..." for a failed batch. Rows in grid
order. Read it with::

    pandas.read_csv("DIR/index.csv", dtype={"batch_id": str}, keep_default_na=False)

(``dtype`` keeps an all-digit id a string, ``keep_default_na`` an empty reason "").
"""

from __future__ import annotations

import csv
import io
import warnings
from pathlib import Path

import numpy as np

from warpvdw.io import write_text_atomic
from warpvdw.schema import open_dataset
from warpvdw.sweep.directory import BATCHES_DIR, BatchState, batch_path
from warpvdw.sweep.plan import BatchSpec

INDEX = "index.csv"

COLUMNS = ("temperature", "M", "replica", "batch_id", "batch_file", "batch_state", "status",
           "vapour_status", "reason")


class PointIndex:
    """The rows of ``DIR/index.csv`` by batch; every change rewrites the file atomically.

    Attributes:
        out: the sweep directory.
        rows: batch id -> that batch's rows (dicts over `COLUMNS`).
    """

    def __init__(self, out_dir):
        self.out = Path(out_dir)
        self.rows: dict[str, list[dict]] = {}

    @classmethod
    def scan(cls, out_dir, states: list[BatchState]) -> PointIndex:
        """The index of every batch in ``states`` (`warpvdw.sweep.directory._scan`), written."""
        index = cls(out_dir)
        for st in states:
            index.rows[st.spec.batch_id] = batch_rows(index.out, st.spec, st.state, st.reason)
        index.write()
        return index

    def update(self, spec: BatchSpec, result: dict) -> None:
        """The rows of ``spec`` from the summary of its run (``{"state": "finished" | "failed",
        "reason"?}``), and the file rewritten; a file that cannot be written warns (the next
        run writes it again) instead of stopping the sweep."""
        self.rows[spec.batch_id] = batch_rows(self.out, spec, result["state"],
                                              result.get("reason", ""))
        try:
            self.write()
        except OSError as exc:
            warnings.warn(f"{self.out / INDEX} not updated ({exc.strerror or exc}); the next "
                          "`warpvdw run` writes it again", RuntimeWarning, stacklevel=2)

    def write(self) -> Path:
        """``DIR/index.csv`` from the rows, in grid order (temperature, M, replica)."""
        rows = sorted((r for rs in self.rows.values() for r in rs),
                      key=lambda r: (r["temperature"], r["M"], r["replica"]))
        text = io.StringIO()
        writer = csv.DictWriter(text, fieldnames=COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        return write_text_atomic(self.out / INDEX, text.getvalue())


def batch_rows(out_dir, spec: BatchSpec, state: str, reason: str = "") -> list[dict]:
    """The rows of one batch's points: the verdicts from its file when it has finished,
    "pending" with ``reason`` (the first line, after "batch failed: " for a failed batch)
    otherwise."""
    first = reason.splitlines()[0] if reason else ""
    verdicts = None
    if state == "finished":
        try:
            verdicts = _file_verdicts(batch_path(out_dir, spec.batch_id))
        except (OSError, RuntimeError, ValueError, KeyError) as exc:   # unreadable now: say so
            first = f"batch file unreadable: {type(exc).__name__}: {exc}"
    elif state == "failed":
        first = f"batch failed: {first}"
    rows = []
    for i, T in enumerate(spec.temperatures):
        for j, M in enumerate(spec.Ms):
            for k, r in enumerate(range(spec.replica_start, spec.replica_stop)):
                v = (verdicts["status"][i, j, k], verdicts["vapour_status"][i, j, k],
                     verdicts["status_reason"][i, j, k]) if verdicts else ("pending", "pending",
                                                                           first)
                rows.append({"temperature": float(T), "M": float(M), "replica": int(r),
                             "batch_id": spec.batch_id,
                             "batch_file": f"{BATCHES_DIR}/{spec.batch_id}.nc",
                             "batch_state": state, "status": str(v[0]),
                             "vapour_status": str(v[1]), "reason": str(v[2])})
    return rows


def _file_verdicts(path: Path) -> dict[str, np.ndarray]:
    """status, vapour_status and status_reason (temperature, M, replica) of a batch file."""
    with open_dataset(path) as ds:
        ds = ds.transpose("temperature", "M", "replica", ...)
        return {name: np.asarray(ds[name].values).astype(str) if name in ds else
                np.full(tuple(ds.sizes[d] for d in ("temperature", "M", "replica")), "")
                for name in ("status", "vapour_status", "status_reason")}
