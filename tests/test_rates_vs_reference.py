"""One rate evaluation of the Warp kernels equals the independent NumPy float64 reference
(tests/reference_numpy.py), term by term and all together, with periodic wrap-around."""

import numpy as np
import pytest
from conftest import hashgrid_mode
from reference_numpy import reference_rates

from warpvdw import Batch, Effects, Physics

COEFFICIENTS = dict(eta=0.4, eta_v=0.15, conductivity=0.3, alpha=0.8, beta=0.6,
                    core_strength=0.4, core_radius=1.1)

# term -> (Physics overrides, effect overrides, which outputs to compare besides the basics)
CASES = {
    "repulsive": (dict(), dict(cohesion=False), ()),
    "cohesion": (dict(), dict(), ()),
    "capillary": (dict(), dict(capillary=True), ("grad_rhobar", "lap_rhobar")),
    "viscosity": (dict(eta=0.4, eta_v=0.15), dict(viscosity=True), ("velocity_gradient",)),
    "artificial_viscosity": (dict(alpha=0.8, beta=0.6), dict(artificial_viscosity=True), ()),
    "conduction": (dict(conductivity=0.3), dict(conduction=True), ()),
    "anti_clumping": (dict(core_strength=0.4, core_radius=1.1), dict(anti_clumping=True), ()),
    "adaptive_h": (dict(adaptive_h=True), dict(adaptive_h=True), ()),
    "all": (dict(COEFFICIENTS), dict(capillary=True, viscosity=True, artificial_viscosity=True,
                                     conduction=True, anti_clumping=True),
            ("grad_rhobar", "lap_rhobar", "velocity_gradient")),
    # the force of the capillary energy in place of the tensor (capillary_form: energy)
    "capillary_energy": (dict(), dict(capillary_energy=True),
                         ("grad_rhobar", "capillary_potential")),
    "all_energy": (dict(COEFFICIENTS), dict(capillary_energy=True, viscosity=True,
                                            artificial_viscosity=True, conduction=True,
                                            anti_clumping=True),
                   ("grad_rhobar", "capillary_potential", "velocity_gradient")),
    "energy_adaptive": (dict(adaptive_h=True), dict(capillary_energy=True, adaptive_h=True),
                        ("grad_rhobar", "capillary_potential")),
    "all_adaptive": (dict(COEFFICIENTS, adaptive_h=True),
                     dict(capillary=True, viscosity=True, artificial_viscosity=True,
                          conduction=True, anti_clumping=True, adaptive_h=True),
                     ("grad_rhobar", "lap_rhobar", "velocity_gradient")),
    # every term that keeps the long-range stress isotropic: the cohesive force is summed in
    # the density pass and the force pass searches only within h (Effects.cohesion_in_density_pass)
    "isotropic": (dict(COEFFICIENTS), dict(artificial_viscosity=True, conduction=True,
                                            anti_clumping=True), ()),
    "isotropic_adaptive": (dict(COEFFICIENTS, adaptive_h=True),
                           dict(artificial_viscosity=True, conduction=True, anti_clumping=True,
                                adaptive_h=True), ()),
}


def configuration(dim, seed=11):
    rng = np.random.default_rng(seed)
    if dim == 2:
        box = np.array([21.0, 20.5])
        n = 250
    else:
        box = np.array([9.0, 8.5, 8.2])
        n = 330
    x = rng.random((2, n, dim)) * box
    # particles on faces, edges and corners, where only the periodic images are neighbours
    corners = np.array([[0.0] * dim, box - 1e-7, np.r_[box[0] - 1e-3, np.zeros(dim - 1)],
                        np.r_[np.zeros(dim - 1), box[-1] - 0.01]])
    x[:, : len(corners)] = corners
    v = rng.normal(0.0, 0.3, x.shape)
    u = rng.uniform(0.2, 1.0, x.shape[:2])
    m = rng.uniform(0.8, 1.2, x.shape[:2])
    return x, v, u, m, box


def compare(got, want, what, tol):
    got, want = np.asarray(got, float), np.asarray(want, float)
    scale = np.abs(want).max()
    assert scale > 0, what
    err = np.abs(got - want).max()
    assert err <= tol * scale, f"{what}: max error {err:.3e} vs scale {scale:.3e}"


def run_case(dim, case, precision, mode=None, neighbour_list=True):
    """``mode``: the neighbour mode; by default Warp's HashGrid ("auto" is the cell list,
    tested on its own below)."""
    mode = mode or hashgrid_mode(dim)
    phys_over, eff_over, extra = CASES[case]
    h, H = (2.5, 5.0) if dim == 2 else (2.0, 4.0)
    if case.endswith("adaptive") or case == "adaptive_h":
        h, H = (2.5, 5.0) if dim == 2 else (1.0, 2.0)
    physics = Physics(dim=dim, h=h, H=H, **phys_over)
    effects = Effects(**{**Effects(cohesion=True).as_dict(), **eff_over})
    x, v, u, m, box = configuration(dim)
    M = np.array([1.5, 0.7])
    batch = Batch(x, v, u, masses=m, box=box, target_temperature=1.0, gradient_coefficient=M,
                  physics=physics, effects=effects, device="cpu", precision=precision,
                  neighbour_mode=mode, neighbour_list=neighbour_list)
    got = batch.evaluate_rates()
    # float32: the sums over ~50 neighbours cancel to a few 1e-5 of the largest term
    tol = 1e-10 if precision == "float64" else 1e-4
    capillary = effects.capillary or effects.capillary_energy
    for r in range(2):
        want = reference_rates(
            x[r], v[r], u[r], m[r], box, h=h, H=H, M=M[r] if capillary else 0.0,
            capillary_form="energy" if effects.capillary_energy else "tensor",
            cohesion=effects.cohesion, capillary=capillary, viscosity=effects.viscosity,
            artificial_viscosity=effects.artificial_viscosity, conduction=effects.conduction,
            anti_clumping=effects.anti_clumping, adaptive_h=effects.adaptive_h,
            **{k: getattr(physics, k) for k in ("eta", "eta_v", "conductivity", "alpha", "beta",
                                                 "core_strength", "core_radius", "adke_k",
                                                 "adke_eps", "h_min_factor", "h_max_factor")})
        pairs = [("rho", "rho"), ("rhobar", "rhobar"), ("temperature", "T"),
                 ("sound_speed", "sound_speed"), ("h", "h"), ("dvdt", "dvdt"), ("dudt", "dudt")]
        pairs += [(k, k) for k in extra]
        for mine, theirs in pairs:
            compare(got[mine][r], want[theirs], f"{case} {dim}D replica {r} {mine}", tol)
        if effects.anti_clumping:
            compare(got["core_energy"][r], want["core_energy"], f"{case} core_energy", tol)
        if effects.capillary_energy:
            compare(got["capillary_energy"][r], want["capillary_energy"],
                    f"{case} capillary_energy", tol)


@pytest.mark.parametrize("case", list(CASES))
def test_rates_match_reference_2d_float64(case):
    run_case(2, case, "float64")


@pytest.mark.parametrize("case", ["cohesion", "all", "all_adaptive", "isotropic_adaptive",
                                  "all_energy"])
def test_rates_match_reference_2d_float32(case):
    run_case(2, case, "float32")


@pytest.mark.parametrize("case", ["repulsive", "cohesion", "capillary", "viscosity", "all",
                                  "isotropic", "capillary_energy"])
def test_rates_match_reference_3d_float64(case):
    run_case(3, case, "float64")


@pytest.mark.parametrize("case", list(CASES))
def test_cells_mode_rates_match_reference_2d_float64(case):
    """The cell list of cells H/2 (`neighbour_mode="cells"`) through every pass."""
    run_case(2, case, "float64", mode="cells")


@pytest.mark.parametrize("case", ["cohesion", "all", "isotropic", "adaptive_h", "all_energy"])
def test_cells_mode_rates_match_reference_3d_float64(case):
    run_case(3, case, "float64", mode="cells")


@pytest.mark.parametrize("dim, case", [(2, "all"), (2, "isotropic_adaptive"), (3, "all"),
                                       (2, "all_energy")])
def test_cells_mode_without_the_neighbour_list(dim, case):
    """Every later pass then searches the cells itself."""
    run_case(dim, case, "float64", mode="cells", neighbour_list=False)


def test_cells_mode_float32():
    run_case(2, "all", "float32", mode="cells")


@pytest.mark.parametrize("effects, fused", [
    (Effects(), True),
    (Effects(artificial_viscosity=True, conduction=True, anti_clumping=True), True),
    (Effects(cohesion=False), False),
    (Effects(capillary=True), False),
    (Effects(viscosity=True), False),
    (Effects(capillary_energy=True), True),
])
def test_force_pass_searches_only_within_h_when_the_cohesive_stress_is_isotropic(effects, fused):
    """With an isotropic cohesive stress the force pass's search radius is h (and the core),
    not H, unless another term's pairs reach H (the capillary energy's, whose stress stays
    isotropic); the reference comparisons above check that the rates are unchanged by it."""
    physics = Physics(h=2.5, H=5.0, core_radius=1.1)
    assert effects.cohesion_in_density_pass is fused
    expected = 2.5 if (fused and not effects.capillary_energy) or not effects.cohesion else 5.0
    assert physics.force_pass_support(effects) == expected
    adaptive = Effects(adaptive_h=True, anti_clumping=effects.anti_clumping)
    assert physics.force_pass_support(adaptive) == pytest.approx(2.5 * physics.h_max_factor)


def test_reference_comparison_detects_a_wrong_coefficient():
    """Guard: the comparison is sharp enough to see a 1% change in one coefficient."""
    x, v, u, m, box = configuration(2)
    physics = Physics(h=2.5, H=5.0, conductivity=0.3)
    batch = Batch(x, v, u, masses=m, box=box, target_temperature=1.0, physics=physics,
                  device="cpu", precision="float64")
    got = batch.evaluate_rates()
    want = reference_rates(x[0], v[0], u[0], m[0], box, conductivity=0.303)
    with pytest.raises(AssertionError):
        compare(got["dudt"][0], want["dudt"], "dudt", 1e-4)
