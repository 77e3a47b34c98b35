"""Progress bars that suit where they are shown: live on a terminal; in a file (a batch
system's log, a redirected run) one update every `LOG_INTERVAL_S` seconds, so an hour's run
writes a few kB instead of megabytes of carriage-return updates."""

from __future__ import annotations

import sys

from tqdm.auto import tqdm

#: Seconds between progress updates when stderr is not a terminal.
LOG_INTERVAL_S = 60.0


def progress_bar(total: int, desc: str, unit: str, *, enabled: bool = True,
                 leave: bool = True, file=None) -> tqdm:
    """A tqdm bar on ``file`` (default stderr), disabled when not ``enabled``."""
    file = sys.stderr if file is None else file
    terminal = hasattr(file, "isatty") and file.isatty()
    return tqdm(total=total, desc=desc, unit=unit, leave=leave, disable=not enabled, file=file,
                mininterval=0.1 if terminal else LOG_INTERVAL_S,
                maxinterval=10.0 if terminal else 10 * LOG_INTERVAL_S)
