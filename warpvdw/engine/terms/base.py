"""What a physics term declares: its switch, its coefficients and their ranges, when it is on
by default, what it needs, how far its pairs reach, and the time step it allows.

`Effects`, the parameter checks, `Physics.max_support` and the time-step rule are derived
from these declarations (`warpvdw.engine.terms.TERMS`); each fact is written once, in its term's
module, beside the Warp functions of the term's pair and particle contributions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable


@dataclass(frozen=True)
class Coefficient:
    """A `Physics` field a term reads, and its allowed range.

    Attributes:
        name: the field.
        lower: smallest allowed value (``strict``: values must exceed it).
        upper: largest allowed value, if any (inclusive).
        strict: the lower bound is exclusive.
        only_when_on: checked only while the term is on (its switch is the field itself or
            the term is enabled in the Physics, e.g. the ADKE parameters).
    """

    name: str
    lower: float = 0.0
    upper: float | None = None
    strict: bool = False
    only_when_on: bool = False

    def allowed(self) -> str:
        """The range in words, e.g. 'a finite number >= 0'."""
        low = f"{'>' if self.strict else '>='} {self.lower:g}"
        return f"a finite number {low}" + (f" and <= {self.upper:g}" if self.upper is not None else "")

    def accepts(self, value) -> bool:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return False
        if value < self.lower or (self.strict and value == self.lower):
            return False
        return self.upper is None or value <= self.upper


@dataclass(frozen=True)
class StepState:
    """What a term's time-step limit may read: the state's worst case and the integrator.

    Attributes:
        physics, effects: the batch's `Physics` and `Effects`.
        h, H: the smallest support radii (h_min_factor x with ADKE).
        c: sound speed at (rho_max, T_max); v_max: largest speed.
        rho_min, rho_max: smallest and largest densities; M_max: largest M; mass: particle mass.
        mu_max: largest Monaghan mu_ij; conduction_rate: measured Gershgorin bound (or None).
        osc, diff: the integrator's stability edges for oscillatory and dissipative terms.
    """

    physics: object
    effects: object
    h: float
    H: float
    c: float
    v_max: float
    rho_min: float
    rho_max: float
    M_max: float
    mass: float
    mu_max: float | None
    conduction_rate: float | None
    osc: float
    diff: float


@dataclass(frozen=True)
class Term:
    """One physics term.

    Attributes:
        name: its `Effects` switch (None for the repulsive pressure, which is always on).
        summary: one line: what it adds to the equations (docs/equations.md has the forms).
        coefficients: the `Physics` fields it reads, with their ranges.
        default_on: ``(physics, M) -> bool``: on by default when its coefficients say so.
        requires: switches that must be on with it.
        excludes: switches that must be off with it.
        support: ``physics -> (radius, scales_with_h)``: the longest pair distance it reads
            (scaled by ``h_max_factor`` under ADKE when ``scales_with_h``).
        step_limit: ``StepState -> {limit name: theory step}`` (before calibration).
        calibration: limit name -> {integrator: measured edge / theory} (docs/stability.md).
        check: ``physics -> [problem]``: consistency rules beyond ranges.
    """

    name: str | None
    summary: str
    coefficients: tuple[Coefficient, ...] = ()
    default_on: Callable | None = None
    requires: tuple[str, ...] = ()
    excludes: tuple[str, ...] = ()
    support: Callable | None = None
    step_limit: Callable | None = None
    calibration: dict = field(default_factory=dict)
    check: Callable | None = None
