"""The rate passes of the smooth-particle van der Waals fluid, composed per effect set from the
terms' Warp functions (`warpvdw.engine.terms`).

`docs/equations.md` is the specification; the passes visit the neighbours three times (plus
two for the adaptive smoothing length, `warpvdw.engine.terms.adaptive_h`):

1. ``density``: rho_i (kernel h) and rhobar_i (kernel H, cohesion). With an isotropic
   long-range stress (`Effects.cohesion_in_density_pass`) this pass also sums the cohesive
   pair force and work, so pass 3 searches only within h.
2. ``stress``: the per-particle equation of state (repulsion, cohesion) and, with a tensor
   stress or the energy-derived capillary force, the gradient pass (viscosity's velocity
   gradient, the capillary grad and laplacian of rhobar). It stores A^h = P^h / rho^2 and
   A^H = P^H / rhobar^2, scalars without a tensor stress, d x d matrices with one.
2b. ``capillary_adjoint`` (only with ``capillary_energy``): phi_i = dE_cap / drhobar_i, which
   the force needs of both particles of a pair (`warpvdw.engine.terms.capillary_energy`).
3. ``forces``: dv_i/dt and du_i/dt, each term adding its pair contribution in turn
   (repulsion, artificial viscosity, conduction, cohesion on the tensor path, the capillary
   energy's force, the core).

`make_rate_kernels` builds the kernels for one (effects, dim, precision, neighbour mode): a
term that is off is absent from the generated code (``wp.static``), and the terms add into
the accumulators in a fixed order, so an effect set always generates the same arithmetic.
"""


import functools
from types import SimpleNamespace

import warp as wp

from warpvdw.engine.kernels import lucy
from warpvdw.engine.neighbour_list import list_slot, listed_length, listed_neighbour
from warpvdw.engine.neighbours import periodic_functions, search_functions
from warpvdw.engine.physics import Effects
from warpvdw.engine.terms import (
    adaptive_h,
    anti_clumping,
    artificial_viscosity,
    capillary,
    capillary_energy,
    cohesion,
    conduction,
    repulsion,
    viscosity,
)

# Failure codes of a replica (status array); 0 means running.
STATUS_OK = 0
STATUS_SPEED = 1
STATUS_NEGATIVE_TEMPERATURE = 2
STATUS_CLOSE_PACKING = 3
STATUS_NOT_FINITE = 4
#: the per-particle fields (Batch attributes) the passes write at a rate evaluation that a step
#: (or `Batch.energies`) may read before it evaluates them again; a field of an effect that is
#: off has length 1
RATE_FIELDS = ("rho", "rhobar", "temperature", "sound_speed", "stress_h", "stress_H",
               "velocity_gradient", "grad_rhobar", "lap_rhobar", "capillary_energy",
               "capillary_potential", "core_energy", "hs", "dvdt", "dudt")

STATUS_REASONS = {
    STATUS_OK: "ok",
    STATUS_SPEED: "velocity blow-up (speed above speed_limit)",
    STATUS_NEGATIVE_TEMPERATURE: "negative temperature (u < -a rhobar)",
    STATUS_CLOSE_PACKING: "density at or beyond close packing (rho b >= 1)",
    STATUS_NOT_FINITE: "non-finite value (NaN or infinity)",
}


@functools.lru_cache(maxsize=None)
def make_rate_kernels(effects: Effects, dim: int, scalar, mode: str,
                      heat_in_forces: bool = True, listed: bool = False) -> SimpleNamespace:
    """Warp kernels for one effect set: ``pilot_density``, ``adaptive_length`` (ADKE),
    ``density``, ``stress``, ``capillary_adjoint`` (None unless ``effects.capillary_energy``),
    ``forces`` and the types ``vec``, ``mat``, ``stress_t``.

    Args:
        effects: the terms to compile in.
        dim: 2 or 3.
        scalar: ``wp.float32`` or ``wp.float64``.
        mode: neighbour mode, one of `warpvdw.engine.neighbours.NEIGHBOUR_MODES`.
        heat_in_forces: sum the conduction pair in the force pass (False under the split
            scheme, `warpvdw.engine.conduction_split`, which integrates it apart).
        listed: the density pass writes each particle's neighbours within the force pass's
            support (`Physics.force_pass_support`) into a
            `warpvdw.engine.neighbour_list.NeighbourList`, and the force pass and the gradient
            pass read it instead of filtering the grid's candidates again.
    """
    vec = wp.types.vector(dim, scalar)
    mat = wp.types.matrix((dim, dim), scalar)
    tensor = effects.tensor_stress
    stress_t = mat if tensor else scalar
    types = SimpleNamespace(vec=vec, mat=mat, stress_t=stress_t)
    density = _density_pass(effects, dim, scalar, mode, types, listed)
    stress = _stress_pass(effects, dim, scalar, mode, types, listed)
    adjoint = (_capillary_adjoint_pass(effects, dim, scalar, mode, types, listed)
               if effects.capillary_energy else None)
    forces = _force_pass(effects, dim, scalar, mode, types, heat_in_forces, listed)
    pilot, length = adaptive_h.kernels(dim, scalar, mode)
    return SimpleNamespace(pilot_density=pilot, adaptive_length=length, density=density,
                           stress=stress, capillary_adjoint=adjoint, forces=forces, vec=vec,
                           mat=mat, stress_t=stress_t)


def _density_pass(effects: Effects, dim: int, scalar, mode: str, t, listed: bool):
    """Pass 1: rho (and rhobar; with the fused cohesion, its pair force and work). When
    ``listed`` it also writes the neighbour list: every candidate j closer than
    ``list_radius`` (the force pass's support), in the grid's visiting order, in the entries
    c < capacity of `neighbour_list.list_slot` (the count may exceed the capacity; the later
    passes then search the grid for that particle)."""
    vec = t.vec
    kernel_w, _ = lucy(dim, scalar)
    min_image, _ = periodic_functions(dim, scalar)
    search = search_functions(mode)
    pair_lengths = adaptive_h.funcs(dim, scalar, effects.adaptive_h)
    coh = cohesion.funcs(dim, scalar, t.stress_t, effects.tensor_stress)
    cohesive_density, fused_pair, fused_rates = coh["density"], coh["fused_pair"], coh["fused_rates"]
    with_cohesion = effects.cohesion
    fused = effects.cohesion_in_density_pass
    zero = scalar(0.0)

    @wp.kernel(enable_backward=False, module="unique")
    def density(grid: search.grid_t, points: wp.array(dtype=wp.vec3), qr: float,
                x: wp.array(dtype=vec), v: wp.array(dtype=vec), replica: wp.array(dtype=wp.int32),
                status: wp.array(dtype=wp.int32), mass: wp.array(dtype=scalar), box: vec,
                h0: scalar, H0: scalar, hs: wp.array(dtype=scalar), a: scalar,
                rho: wp.array(dtype=scalar), rhobar: wp.array(dtype=scalar),
                dvdt: wp.array(dtype=vec), dudt: wp.array(dtype=scalar),
                nbr: wp.array(dtype=wp.int32), nbr_count: wp.array(dtype=wp.int32),
                capacity: int, list_radius: scalar):
        tid = wp.tid()
        i = search.point_id(grid, tid)
        r = replica[i]
        if status[r] != 0:
            return
        xi = x[i]
        s_h = zero
        s_H = zero
        listed_count = int(0)
        if wp.static(fused):
            vi = v[i]
            grad_sum = vec()
            work = zero
        query = search.begin(grid, points[i], qr, r)
        j = int(0)
        while search.advance(grid, query, j):
            d = min_image(xi - x[j], box)
            rr = wp.dot(d, d)
            if wp.static(listed):
                if rr < list_radius * list_radius:
                    if listed_count < capacity:
                        nbr[list_slot(nbr_count, listed_count, tid)] = j
                    listed_count += 1
            h_ij, H_ij = pair_lengths(hs, i, j, h0, H0)
            dist = wp.sqrt(rr)
            if rr < h_ij * h_ij:
                s_h += mass[j] * kernel_w(dist, h_ij)
            if wp.static(with_cohesion):
                if rr < H_ij * H_ij:
                    s_H += cohesive_density(mass[j], dist, H_ij)
                    if wp.static(fused):
                        grad_sum, work = fused_pair(grad_sum, work, mass[j], dist, H_ij, d,
                                                    vi - v[j])
        if wp.static(listed):
            nbr_count[tid] = listed_count
        rho[i] = s_h
        if wp.static(with_cohesion):
            rhobar[i] = s_H
        else:
            rhobar[i] = s_h
        if wp.static(fused):
            acc, du = fused_rates(a, grad_sum, work)
            dvdt[i] = acc
            dudt[i] = du

    return density


def _stress_pass(effects: Effects, dim: int, scalar, mode: str, t, listed: bool):
    """Pass 2: the equation of state and, with a tensor stress or the capillary energy, the
    gradient pass (over the density pass's neighbour list when ``listed``)."""
    vec, mat, stress_t = t.vec, t.mat, t.stress_t
    _, kernel_f = lucy(dim, scalar)
    min_image, _ = periodic_functions(dim, scalar)
    search = search_functions(mode)
    pair_lengths = adaptive_h.funcs(dim, scalar, effects.adaptive_h)
    pressure, sound, _, _ = repulsion.funcs(dim, scalar, stress_t, effects.tensor_stress)
    cohesive_temperature = cohesion.funcs(dim, scalar, stress_t, effects.tensor_stress)["temperature"]
    visc_gradient, visc_stress = viscosity.funcs(dim, scalar)
    cap_gradient, cap_stress = capillary.funcs(dim, scalar)
    cap_energy = capillary_energy.funcs(dim, scalar)[0]
    with_cohesion, with_viscosity, with_capillary = (effects.cohesion, effects.viscosity,
                                                     effects.capillary)
    with_cap_energy = effects.capillary_energy
    with_grad_rhobar = with_capillary or with_cap_energy
    tensor = effects.tensor_stress
    gradients = effects.gradient_pass
    zero = scalar(0.0)

    @wp.func
    def gradient_pair(G: mat, g: vec, lap: scalar, i: int, j: int, xi: vec, vi: vec,
                      rb_i: scalar, x: wp.array(dtype=vec), v: wp.array(dtype=vec),
                      mass: wp.array(dtype=scalar), rho: wp.array(dtype=scalar),
                      rhobar: wp.array(dtype=scalar), hs: wp.array(dtype=scalar), box: vec,
                      h0: scalar, H0: scalar):
        """One neighbour's part of the velocity gradient and of grad / laplacian rhobar."""
        d = min_image(xi - x[j], box)
        rr = wp.dot(d, d)
        h_ij, H_ij = pair_lengths(hs, i, j, h0, H0)
        dist = wp.sqrt(rr)
        if wp.static(with_viscosity):
            if rr < h_ij * h_ij:
                G = visc_gradient(G, mass[j], rho[j], v[j] - vi, -kernel_f(dist, h_ij) * d)
        if wp.static(with_grad_rhobar):
            if rr < H_ij * H_ij:
                g, lap = cap_gradient(g, lap, mass[j], rhobar[j], rb_i, kernel_f(dist, H_ij), d)
        return G, g, lap

    @wp.kernel(enable_backward=False, module="unique")
    def stress(grid: search.grid_t, points: wp.array(dtype=wp.vec3), qr: float,
               x: wp.array(dtype=vec), v: wp.array(dtype=vec), u: wp.array(dtype=scalar),
               replica: wp.array(dtype=wp.int32), status: wp.array(dtype=wp.int32),
               mass: wp.array(dtype=scalar), box: vec, h0: scalar, H0: scalar,
               hs: wp.array(dtype=scalar), rho: wp.array(dtype=scalar),
               rhobar: wp.array(dtype=scalar), gradient_coefficient: wp.array(dtype=scalar),
               a: scalar, b: scalar, kb: scalar, eta: scalar, eta_v: scalar,
               temperature: wp.array(dtype=scalar), sound_speed: wp.array(dtype=scalar),
               stress_h: wp.array(dtype=stress_t), stress_H: wp.array(dtype=stress_t),
               velocity_gradient: wp.array(dtype=mat), grad_rhobar: wp.array(dtype=vec),
               lap_rhobar: wp.array(dtype=scalar), capillary_energy: wp.array(dtype=scalar),
               nbr: wp.array(dtype=wp.int32), nbr_count: wp.array(dtype=wp.int32),
               capacity: int):
        tid = wp.tid()
        i = search.point_id(grid, tid)
        r = replica[i]
        if status[r] != 0:
            return
        rho_i = rho[i]
        rb_i = rhobar[i]
        if wp.static(with_cohesion):
            T_i = cohesive_temperature(u[i], rb_i, a, kb)
        else:
            T_i = u[i] / kb
        temperature[i] = T_i
        p_rep = pressure(rho_i, T_i, kb, b)
        sound_speed[i] = sound(rho_i, T_i, kb, b)
        if wp.static(gradients):
            xi = x[i]
            vi = v[i]
            G = mat()
            g = vec()
            lap = zero
            count = int(-1)
            if wp.static(listed):
                count = listed_length(nbr_count, tid, capacity)
            for c in range(count):
                G, g, lap = gradient_pair(G, g, lap, i, listed_neighbour(nbr, nbr_count, c, tid),
                                          xi, vi, rb_i, x, v, mass, rho, rhobar, hs, box, h0, H0)
            if count < 0:
                query = search.begin(grid, points[i], qr, r)
                j = int(0)
                while search.advance(grid, query, j):
                    G, g, lap = gradient_pair(G, g, lap, i, j, xi, vi, rb_i, x, v, mass, rho,
                                              rhobar, hs, box, h0, H0)
            if wp.static(with_grad_rhobar):
                grad_rhobar[i] = g
            if wp.static(with_cap_energy):
                capillary_energy[i] = cap_energy(mass[i], gradient_coefficient[r], rb_i, g)
        if wp.static(tensor):
            ident = wp.identity(n=wp.static(dim), dtype=scalar)
            P_h = p_rep * ident
            if wp.static(with_viscosity):
                P_h = visc_stress(P_h, G, eta, eta_v)
                velocity_gradient[i] = G
            P_H = (-a * rb_i * rb_i) * ident
            if wp.static(with_capillary):
                P_H = cap_stress(P_H, gradient_coefficient[r], rb_i, lap, g)
                lap_rhobar[i] = lap
            stress_h[i] = P_h / (rho_i * rho_i)
            if wp.static(with_cohesion):
                stress_H[i] = P_H / (rb_i * rb_i)
        else:
            stress_h[i] = p_rep / (rho_i * rho_i)
            if wp.static(with_cohesion):
                stress_H[i] = -a

    return stress


def _capillary_adjoint_pass(effects: Effects, dim: int, scalar, mode: str, t, listed: bool):
    """Pass 2b: phi_i = dE_cap / drhobar_i of the capillary energy
    (`warpvdw.engine.terms.capillary_energy`), from the neighbours' grad rhobar (over the
    density pass's neighbour list when ``listed``)."""
    vec = t.vec
    _, kernel_f = lucy(dim, scalar)
    min_image, _ = periodic_functions(dim, scalar)
    search = search_functions(mode)
    pair_lengths = adaptive_h.funcs(dim, scalar, effects.adaptive_h)
    _, weight, adjoint_pair, _ = capillary_energy.funcs(dim, scalar)

    @wp.func
    def neighbour(phi: scalar, i: int, j: int, xi: vec, m_i: scalar, rb_i: scalar, A_i: vec,
                  M: scalar, x: wp.array(dtype=vec), mass: wp.array(dtype=scalar),
                  rhobar: wp.array(dtype=scalar), grad_rhobar: wp.array(dtype=vec),
                  hs: wp.array(dtype=scalar), box: vec, h0: scalar, H0: scalar):
        d = min_image(xi - x[j], box)
        rr = wp.dot(d, d)
        _, H_ij = pair_lengths(hs, i, j, h0, H0)
        if rr < H_ij * H_ij:
            m_j = mass[j]
            rb_j = rhobar[j]
            A_j = weight(m_j, M, rb_j, grad_rhobar[j])
            phi = adjoint_pair(phi, m_i, m_j, rb_i, rb_j, A_i, A_j,
                               -kernel_f(wp.sqrt(rr), H_ij) * d)
        return phi

    @wp.kernel(enable_backward=False, module="unique")
    def capillary_adjoint(grid: search.grid_t, points: wp.array(dtype=wp.vec3), qr: float,
                          x: wp.array(dtype=vec), replica: wp.array(dtype=wp.int32),
                          status: wp.array(dtype=wp.int32), mass: wp.array(dtype=scalar),
                          box: vec, h0: scalar, H0: scalar, hs: wp.array(dtype=scalar),
                          rhobar: wp.array(dtype=scalar), grad_rhobar: wp.array(dtype=vec),
                          gradient_coefficient: wp.array(dtype=scalar),
                          capillary_energy: wp.array(dtype=scalar),
                          capillary_potential: wp.array(dtype=scalar),
                          nbr: wp.array(dtype=wp.int32), nbr_count: wp.array(dtype=wp.int32),
                          capacity: int):
        tid = wp.tid()
        i = search.point_id(grid, tid)
        r = replica[i]
        if status[r] != 0:
            return
        xi = x[i]
        m_i = mass[i]
        rb_i = rhobar[i]
        M = gradient_coefficient[r]
        A_i = weight(m_i, M, rb_i, grad_rhobar[i])
        phi = -capillary_energy[i] / rb_i
        count = int(-1)
        if wp.static(listed):
            count = listed_length(nbr_count, tid, capacity)
        for c in range(count):
            phi = neighbour(phi, i, listed_neighbour(nbr, nbr_count, c, tid), xi, m_i, rb_i, A_i,
                            M, x, mass, rhobar, grad_rhobar, hs, box, h0, H0)
        if count < 0:
            query = search.begin(grid, points[i], qr, r)
            j = int(0)
            while search.advance(grid, query, j):
                phi = neighbour(phi, i, j, xi, m_i, rb_i, A_i, M, x, mass, rhobar, grad_rhobar,
                                hs, box, h0, H0)
        capillary_potential[i] = phi

    return capillary_adjoint


@functools.lru_cache(maxsize=None)
def pair_forces(effects: Effects, dim: int, scalar, cohesion_pairs: bool, heat: bool):
    """``force_pair(acc, du, phi, i, j, xi, vi, A_hi, A_Hi, x, v, mass, box, h0, H0, hs, rho,
    temperature, sound_speed, stress_h, stress_H, alpha, beta, conductivity, core_strength,
    core_radius, M, rhobar, grad_rhobar, capillary_potential) -> (acc, du, phi)``: one
    neighbour j != i of i, every active term's pair contribution to dv_i/dt (acc), du_i/dt
    and the core energy, in the fixed order (repulsion, artificial viscosity, conduction,
    cohesion, capillary energy, core). ``cohesion_pairs``: add the cohesive pair force (off
    where the density pass sums it); ``heat``: add the conduction pair. M is replica i's
    gradient coefficient. The force pass and the virial (`warpvdw.engine.virial`) both call
    it."""
    vec = wp.types.vector(dim, scalar)
    stress_t = wp.types.matrix((dim, dim), scalar) if effects.tensor_stress else scalar
    _, kernel_f = lucy(dim, scalar)
    min_image, _ = periodic_functions(dim, scalar)
    pair_lengths = adaptive_h.funcs(dim, scalar, effects.adaptive_h)
    repulsion_pair = repulsion.funcs(dim, scalar, stress_t, effects.tensor_stress)[3]
    cohesion_pair = cohesion.funcs(dim, scalar, stress_t, effects.tensor_stress)["pair"]
    av_pair = artificial_viscosity.funcs(dim, scalar)
    heat_pair = conduction.funcs(dim, scalar)
    core_pair = anti_clumping.funcs(dim, scalar)
    _, cap_weight, _, cap_energy_pair = capillary_energy.funcs(dim, scalar)
    with_av, with_core = effects.artificial_viscosity, effects.anti_clumping
    with_cap_energy = effects.capillary_energy

    @wp.func
    def force_pair(acc: vec, du: scalar, phi: scalar, i: int, j: int, xi: vec, vi: vec,
                   A_hi: stress_t, A_Hi: stress_t, x: wp.array(dtype=vec),
                   v: wp.array(dtype=vec), mass: wp.array(dtype=scalar), box: vec, h0: scalar,
                   H0: scalar, hs: wp.array(dtype=scalar), rho: wp.array(dtype=scalar),
                   temperature: wp.array(dtype=scalar), sound_speed: wp.array(dtype=scalar),
                   stress_h: wp.array(dtype=stress_t), stress_H: wp.array(dtype=stress_t),
                   alpha: scalar, beta: scalar, conductivity: scalar, core_strength: scalar,
                   core_radius: scalar, M: scalar, rhobar: wp.array(dtype=scalar),
                   grad_rhobar: wp.array(dtype=vec), capillary_potential: wp.array(dtype=scalar)):
        d = min_image(xi - x[j], box)
        rr = wp.dot(d, d)
        h_ij, H_ij = pair_lengths(hs, i, j, h0, H0)
        dist = wp.sqrt(rr)
        m_j = mass[j]
        vij = vi - v[j]
        if rr < h_ij * h_ij:
            f_h = kernel_f(dist, h_ij)
            grad_w = -f_h * d
            acc, du = repulsion_pair(acc, du, m_j, A_hi + stress_h[j], vij, grad_w)
            if wp.static(with_av):
                acc, du = av_pair(acc, du, m_j, vij, d, rr, h_ij, sound_speed[i],
                                  sound_speed[j], rho[i], rho[j], alpha, beta, grad_w)
            if wp.static(heat):
                du = heat_pair(du, m_j, rho[i], rho[j], conductivity, temperature[i],
                               temperature[j], f_h)
        if wp.static(cohesion_pairs):
            if rr < H_ij * H_ij:
                acc, du = cohesion_pair(acc, du, m_j, A_Hi + stress_H[j], vij,
                                        -kernel_f(dist, H_ij) * d)
        if wp.static(with_cap_energy):
            if rr < H_ij * H_ij:
                m_i = mass[i]
                rb_i = rhobar[i]
                rb_j = rhobar[j]
                acc = cap_energy_pair(acc, m_i, m_j, rb_i, rb_j, capillary_potential[i],
                                      capillary_potential[j],
                                      cap_weight(m_i, M, rb_i, grad_rhobar[i]),
                                      cap_weight(m_j, M, rb_j, grad_rhobar[j]), d, dist, H_ij,
                                      -kernel_f(dist, H_ij) * d)
        if wp.static(with_core):
            acc, phi = core_pair(acc, phi, rr, d, mass[i], core_strength, core_radius)
        return acc, du, phi

    return force_pair


def _force_pass(effects: Effects, dim: int, scalar, mode: str, t, heat_in_forces: bool = True,
                listed: bool = False):
    """Pass 3: every term adds its pair contribution to dv/dt and du/dt, in a fixed order
    (over the density pass's neighbour list when ``listed``)."""
    vec, stress_t = t.vec, t.stress_t
    search = search_functions(mode)
    fused = effects.cohesion_in_density_pass
    cohesion_tensor = effects.cohesion and effects.tensor_stress
    with_core = effects.anti_clumping
    force_pair = pair_forces(effects, dim, scalar, cohesion_tensor,
                             effects.conduction and heat_in_forces)
    zero = scalar(0.0)

    @wp.kernel(enable_backward=False, module="unique")
    def forces(grid: search.grid_t, points: wp.array(dtype=wp.vec3), qr: float,
               x: wp.array(dtype=vec), v: wp.array(dtype=vec),
               replica: wp.array(dtype=wp.int32), status: wp.array(dtype=wp.int32),
               mass: wp.array(dtype=scalar), box: vec, h0: scalar, H0: scalar,
               hs: wp.array(dtype=scalar), rho: wp.array(dtype=scalar),
               temperature: wp.array(dtype=scalar), sound_speed: wp.array(dtype=scalar),
               stress_h: wp.array(dtype=stress_t), stress_H: wp.array(dtype=stress_t),
               alpha: scalar, beta: scalar, conductivity: scalar,
               core_strength: scalar, core_radius: scalar,
               gradient_coefficient: wp.array(dtype=scalar), rhobar: wp.array(dtype=scalar),
               grad_rhobar: wp.array(dtype=vec), capillary_potential: wp.array(dtype=scalar),
               dvdt: wp.array(dtype=vec), dudt: wp.array(dtype=scalar),
               core_energy: wp.array(dtype=scalar), nbr: wp.array(dtype=wp.int32),
               nbr_count: wp.array(dtype=wp.int32), capacity: int):
        tid = wp.tid()
        i = search.point_id(grid, tid)
        r = replica[i]
        if status[r] != 0:
            return
        M = gradient_coefficient[r]
        xi = x[i]
        vi = v[i]
        A_hi = stress_h[i]
        if wp.static(fused):
            acc = dvdt[i]
            du = dudt[i]
        else:
            acc = vec()
            du = zero
        phi = zero
        A_Hi = A_hi
        if wp.static(cohesion_tensor):
            A_Hi = stress_H[i]
        count = int(-1)
        if wp.static(listed):
            count = listed_length(nbr_count, tid, capacity)
        for c in range(count):
            j = listed_neighbour(nbr, nbr_count, c, tid)
            if j != i:
                acc, du, phi = force_pair(acc, du, phi, i, j, xi, vi, A_hi, A_Hi, x, v, mass, box,
                                          h0, H0, hs, rho, temperature, sound_speed, stress_h,
                                          stress_H, alpha, beta, conductivity, core_strength,
                                          core_radius, M, rhobar, grad_rhobar,
                                          capillary_potential)
        if count < 0:
            query = search.begin(grid, points[i], qr, r)
            j = int(0)
            while search.advance(grid, query, j):
                if j != i:
                    acc, du, phi = force_pair(acc, du, phi, i, j, xi, vi, A_hi, A_Hi, x, v, mass,
                                              box, h0, H0, hs, rho, temperature, sound_speed,
                                              stress_h, stress_H, alpha, beta, conductivity,
                                              core_strength, core_radius, M, rhobar, grad_rhobar,
                                              capillary_potential)
        dvdt[i] = acc
        dudt[i] = du
        if wp.static(with_core):
            core_energy[i] = phi

    return forces
