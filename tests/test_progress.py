"""Progress bars do not flood a log file (issue 14: a redirected 25 s run wrote 16.6 kB)."""

import io
import time

from warpvdw.progress import progress_bar


def test_a_bar_in_a_file_writes_a_few_lines_not_every_update():
    log = io.StringIO()                    # not a terminal
    bar = progress_bar(60, "steps", "step", file=log)
    for _ in range(60):                    # 1.2 s: a terminal bar would redraw ~12 times
        time.sleep(0.02)
        bar.update(1)
    bar.close()
    text = log.getvalue()
    assert len(text) < 400, text           # the first and the last state, no stream of updates
    assert "steps" in text


def test_a_disabled_bar_writes_nothing():
    log = io.StringIO()
    bar = progress_bar(10, "steps", "step", enabled=False, file=log)
    bar.update(10)
    bar.close()
    assert log.getvalue() == ""
