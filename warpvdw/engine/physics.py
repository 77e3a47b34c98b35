"""Physical coefficients of a batch (`Physics`) and the effect set compiled into its kernels.

All quantities are in the reduced units of the paper (a = 2, b = 0.5, k_b = 1, m = 1 unless
set): lengths in the units of b^(1/d), time in the matching unit, densities are mass densities.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, fields

import numpy as np

from warpvdw.engine.kernels import lucy_normalisation
from warpvdw.engine.terms import SWITCHES, TERMS
from warpvdw.engine.terms.base import Coefficient


@dataclass(frozen=True)
class Physics:
    """Coefficients shared by every replica of a batch.

    Attributes:
        dim: spatial dimension, 2 (default) or 3.
        a, b, kb: van der Waals attraction, excluded volume (per unit mass) and Boltzmann constant.
        h: support radius of the repulsive kernel (Lucy, W = 0 for r >= h).
        H: support radius of the cohesive kernel (typically 2h).
        eta, eta_v: shear and bulk viscosity.
        conductivity: Fourier heat conductivity lambda.
        alpha, beta: Monaghan artificial viscosity coefficients.
        core_strength, core_radius: anti-clumping pair potential c (1 - r^2/sigma^2)^4, r < sigma.
        adaptive_h: ADKE adaptive smoothing length (Sigalotti et al. 2006).
        adke_k, adke_eps: ADKE scale factor k and sensitivity eps.
        h_min_factor, h_max_factor: ADKE bounds on h_i / h.
        thermostat_tau: relaxation time of the scaling thermostat; 0 rescales fully every step.
        speed_limit: a particle faster than this marks its replica unstable.
        conduction_scheme: ``"explicit"`` (default; conduction summed with the other rates,
            its diffusive limit caps dt) or ``"sts"`` (split off and super-time-stepped with
            RKL2 around each step; see `warpvdw.engine.terms.conduction`).
        capillary_form: with M > 0, ``"tensor"`` (default; the paper's capillary tensor of
            eq. 3, `warpvdw.engine.terms.capillary`) or ``"energy"`` (the force of the
            capillary energy sum_i m_i M |grad rhobar_i|^2 / (2 rhobar_i), which in the
            continuum limit leaves the coexisting bulk densities where M = 0 puts them;
            `warpvdw.engine.terms.capillary_energy`). It picks the default switch
            (`Effects.from_physics`); an explicit `Effects` wins.
    """

    dim: int = 2
    a: float = 2.0
    b: float = 0.5
    kb: float = 1.0
    h: float = 2.5
    H: float = 5.0
    eta: float = 0.0
    eta_v: float = 0.0
    conductivity: float = 0.0
    alpha: float = 0.0
    beta: float = 0.0
    core_strength: float = 0.0
    core_radius: float = 0.0
    adaptive_h: bool = False
    adke_k: float = 1.0
    adke_eps: float = 0.5
    h_min_factor: float = 0.5
    h_max_factor: float = 2.0
    thermostat_tau: float = 0.0
    speed_limit: float = 1.0e3
    conduction_scheme: str = "explicit"
    capillary_form: str = "tensor"

    def __post_init__(self) -> None:
        errors = physics_problems(self)
        if errors:
            raise ValueError("invalid physics parameters:\n  " + "\n  ".join(errors))

    def replace(self, **changes) -> "Physics":
        return dataclasses.replace(self, **changes)

    @property
    def kernel_normalisation(self) -> float:
        """C_d of the Lucy kernel, W(0, h) = C_d / h^d."""
        return lucy_normalisation(self.dim)

    def density_floor(self, mass: float = 1.0) -> float:
        """Lowest density a particle can have with fixed h: its own weight m W(0, h)."""
        h = self.h * (self.h_max_factor if self.adaptive_h else 1.0)
        return mass * self.kernel_normalisation / h**self.dim

    def max_support(self, effects: "Effects", leave_out: tuple[str, ...] = ()) -> float:
        """Largest pair distance any active term looks at (sets the hash-grid cell width): the
        largest of the active terms' declared supports, those that scale with h stretched by
        h_max_factor under ADKE. ``leave_out``: switches not counted."""
        scale = self.h_max_factor if effects.adaptive_h else 1.0
        reach = 0.0
        for term in TERMS:
            if term.support is None or term.name in leave_out \
                    or not (term.name is None or getattr(effects, term.name)):
                continue
            radius, scales = term.support(self)
            reach = max(reach, radius * (scale if scales else 1.0))
        return reach

    def force_pass_support(self, effects: "Effects") -> float:
        """Largest pair distance the force pass looks at. With the cohesive force fused into the
        density pass (`Effects.cohesion_in_density_pass`) the force pass only needs the kernel h
        and the core; otherwise it is `max_support`."""
        if not effects.cohesion_in_density_pass:
            return self.max_support(effects)
        return self.max_support(effects, leave_out=("cohesion",))


@dataclass(frozen=True)
class Effects:
    """Which physical terms are compiled into the kernels. A term that is off is absent from
    the generated code, not multiplied by zero."""

    cohesion: bool = True
    capillary: bool = False
    capillary_energy: bool = False
    viscosity: bool = False
    artificial_viscosity: bool = False
    conduction: bool = False
    thermostat: bool = True
    anti_clumping: bool = False
    adaptive_h: bool = False

    def __post_init__(self) -> None:
        problems = effect_problems(self.as_dict())
        if problems:
            raise ValueError("effects: " + "; ".join(problems))

    @classmethod
    def from_physics(cls, physics: Physics, gradient_coefficient=(0.0,), thermostat: bool = True,
                     **overrides: bool) -> "Effects":
        """Default effect set: each term's declared default-on rule (`warpvdw.engine.terms`: on when
        its coefficient is nonzero, capillary when some M is). ``thermostat`` and
        ``overrides`` (e.g. ``viscosity=False``) switch terms explicitly; unknown names raise
        TypeError."""
        M = np.asarray(gradient_coefficient, dtype=float)
        on = {name: bool(term.default_on(physics, M)) for name, term in SWITCHES.items()}
        on["thermostat"] = thermostat
        unknown = set(overrides) - set(on)
        if unknown:
            raise TypeError(f"unknown effect(s) {sorted(unknown)}; known: {sorted(on)}")
        on.update({k: bool(v) for k, v in overrides.items()})
        return cls(**on)

    def as_dict(self) -> dict[str, bool]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @property
    def tensor_stress(self) -> bool:
        """Whether the pressure tensors are anisotropic (tensor stresses; the gradient pass)."""
        return self.capillary or self.viscosity

    @property
    def gradient_pass(self) -> bool:
        """Whether the stress pass visits the neighbours (velocity gradient, grad rhobar)."""
        return self.tensor_stress or self.capillary_energy

    @property
    def cohesion_in_density_pass(self) -> bool:
        """Whether the cohesive pair force is summed in the density pass. With an isotropic
        long-range stress (cohesion without capillary or viscosity) P^H / rhobar^2 = -a for every
        particle, so the cohesive force and work need only positions, velocities and masses,
        which the density pass already visits: the force pass then searches only within h."""
        return self.cohesion and not self.tensor_stress

    def label(self) -> str:
        """Short name, e.g. ``cohesion+capillary+thermostat``."""
        on = [k for k, v in self.as_dict().items() if v]
        return "+".join(on) if on else "none"


#: `Physics` fields that belong to no term: the fluid and the health check.
BASE_COEFFICIENTS = (Coefficient("a", strict=True), Coefficient("speed_limit", strict=True))


def physics_problems(physics: Physics) -> list[str]:
    """Every range problem of ``physics``, 'field: got value; allowed: range', from the terms'
    declared coefficients (`warpvdw.engine.terms`) and their consistency checks."""
    errors = []
    if physics.dim not in (2, 3):
        errors.append(f"dim: got {physics.dim!r}; allowed: 2 or 3")
    seen = set()
    for term in TERMS:
        for c in term.coefficients:
            if c.name in seen or (c.only_when_on and not getattr(physics, term.name)):
                continue
            seen.add(c.name)
            if not c.accepts(getattr(physics, c.name)):
                errors.append(f"{c.name}: got {getattr(physics, c.name)!r}; allowed: {c.allowed()}")
    for c in BASE_COEFFICIENTS:
        if c.name not in seen and not c.accepts(getattr(physics, c.name)):
            errors.append(f"{c.name}: got {getattr(physics, c.name)!r}; allowed: {c.allowed()}")
    if not errors:
        for term in TERMS:
            if term.check is not None:
                errors += term.check(physics)
    return errors


def effect_problems(switches: dict) -> list[str]:
    """Switches that are on without a term they require (`Term.requires`), or with one they
    exclude (`Term.excludes`)."""
    on = [(name, term) for name, term in SWITCHES.items() if switches.get(name)]
    return ([f"{name} requires {need} ({term.summary})"
             for name, term in on for need in term.requires if not switches.get(need)]
            + [f"{name} excludes {other} ({term.summary})"
               for name, term in on for other in term.excludes if switches.get(other)])
