"""Problems with what a user gave: collected with their key paths and allowed ranges,
reported all at once (`ConfigError`), one line each: ``"<key>: got <value>; allowed: <what>"``."""

from __future__ import annotations

import math
from typing import Any


class ConfigError(ValueError):
    """A sweep file or scene parameters that cannot run; ``str()`` lists every problem.

    Attributes:
        problems: one line per problem, ``"<key path>: got <value>; allowed: <what>"``.
        source: the file (or "scene parameters") the problems are in.
    """

    def __init__(self, problems, source: str | None = None):
        self.problems = list(problems) if not isinstance(problems, str) else [problems]
        self.source = source
        super().__init__(str(self))

    def __str__(self) -> str:
        head = f"{self.source}: " if self.source else ""
        n = len(self.problems)
        if n == 1:
            return f"{head}invalid: {self.problems[0]}"
        return f"{head}{n} problems:\n" + "\n".join(f"  - {p}" for p in self.problems)


def format_path(loc) -> str:
    """``("temperatures", 2)`` -> ``temperatures[2]``; ``("scene", "H")`` -> ``scene.H``.
    Union tags (``<list>``) are dropped."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif isinstance(part, str) and part.startswith("<"):
            continue
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


class _Checker:
    """Collects range problems; skips values whose type already failed (``bad`` locations)."""

    def __init__(self, bad: set[tuple] | None = None):
        self.problems: list[str] = []
        self.warnings: list[str] = []
        self.bad = bad or set()

    def valid(self, loc: tuple) -> bool:
        """True when no failed location is ``loc``, inside it, or contains it."""
        for b in self.bad:
            n = min(len(b), len(loc))
            if b[:n] == loc[:n]:
                return False
        return True

    def add(self, loc: tuple, value, allowed: str, note: str = "") -> None:
        self.problems.append(f"{format_path(loc)}: got {_short(value)}{note}; allowed: {allowed}")

    def number(self, loc, value, *, gt=None, ge=None, lt=None, le=None, integer=False,
               allowed: str | None = None) -> bool:
        """Check a finite number against bounds; returns whether it passed."""
        if value is None or not self.valid(loc):
            return False
        if not _is_num(value) or (integer and not isinstance(value, int)):
            self.add(loc, value, allowed or ("an integer" if integer else "a number"))
            return False
        ok = math.isfinite(value)
        ok = ok and (gt is None or value > gt) and (ge is None or value >= ge)
        ok = ok and (lt is None or value < lt) and (le is None or value <= le)
        if not ok:
            if allowed is None:
                parts = [f"> {gt:g}" if gt is not None else None, f">= {ge:g}" if ge is not None else None,
                         f"< {lt:g}" if lt is not None else None, f"<= {le:g}" if le is not None else None]
                allowed = (("an integer " if integer else "a finite number ")
                           + " and ".join(p for p in parts if p)).strip()
            self.add(loc, value, allowed)
        return ok
