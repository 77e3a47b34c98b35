"""The rate passes of the smooth-particle van der Waals fluid, generated per effect set.

`docs/equations.md` is the specification; this module implements it in three neighbour
passes (plus two for the adaptive smoothing length):

1. ``density``: rho_i (kernel h) and rhobar_i (kernel H, only with cohesion). With an isotropic
   long-range stress (`Effects.cohesion_in_density_pass`: cohesion without capillary or
   viscosity) A^H = -a for every particle, so this pass also sums the cohesive pair force and
   work (the kernel-H terms of eq. 15 and 16) into dvdt and dudt, and pass 3 searches only
   within h: about half the candidate pairs of a pass that reaches H.
2. ``stress``: the per-particle equation of state and, when capillary or viscosity is on, the
   gradient pass (velocity gradient, grad and Brookshaw laplacian of rhobar). It stores the
   pressure tensors already divided by the squared densities:
       A^h_i = P^h_i / rho_i^2,   P^h = p_rep 1 - 2 eta S - eta_v tr(G) 1          (kernel h)
       A^H_i = P^H_i / rhobar_i^2, P^H = -a rhobar^2 1 + C (capillary tensor, eq. 3) (kernel H)
   With neither capillary nor viscosity both are scalars; otherwise d x d matrices.
3. ``forces``: dv_i/dt and du_i/dt from the symmetric pair forms (eq. 15 and 16), artificial
   viscosity, conduction and the anti-clumping core (added to the cohesive part of pass 1 when
   that pass summed it).

`make_rate_kernels` builds the kernels for one (effects, dim, precision, neighbour mode);
terms that are off are removed at code-generation time with ``wp.static``.
"""


import functools
from types import SimpleNamespace

import warp as wp

from .kernels import lucy
from .neighbours import periodic_functions
from .params import Effects

# Failure codes of a replica (status array); 0 means running.
STATUS_OK = 0
STATUS_SPEED = 1
STATUS_NEGATIVE_TEMPERATURE = 2
STATUS_CLOSE_PACKING = 3
STATUS_NOT_FINITE = 4
STATUS_REASONS = {
    STATUS_OK: "ok",
    STATUS_SPEED: "velocity blow-up (speed above speed_limit)",
    STATUS_NEGATIVE_TEMPERATURE: "negative temperature (u < -a rhobar)",
    STATUS_CLOSE_PACKING: "density at or beyond close packing (rho b >= 1)",
    STATUS_NOT_FINITE: "non-finite value (NaN or infinity)",
}


@functools.lru_cache(maxsize=None)
def make_rate_kernels(effects: Effects, dim: int, scalar, mode: str) -> SimpleNamespace:
    """Warp kernels for one effect set.

    Args:
        effects: the terms to compile in.
        dim: 2 or 3.
        scalar: ``wp.float32`` or ``wp.float64``.
        mode: neighbour mode, ``"groups"`` or ``"zplanes"`` (see `warpvdw.neighbours`).
    """
    vec = wp.types.vector(dim, scalar)
    mat = wp.types.matrix((dim, dim), scalar)
    kernel_w, kernel_f = lucy(dim, scalar)
    grouped = mode == "groups"
    cohesion = effects.cohesion
    capillary = effects.capillary
    viscosity = effects.viscosity
    art_visc = effects.artificial_viscosity
    conduction = effects.conduction
    core = effects.anti_clumping
    adaptive = effects.adaptive_h
    tensor = effects.tensor_stress
    fused_cohesion = effects.cohesion_in_density_pass
    stress_t = mat if tensor else scalar

    zero = scalar(0.0)
    half = scalar(0.5)
    one = scalar(1.0)
    two = scalar(2.0)
    inv_dim = scalar(1.0 / dim)

    min_image, _ = periodic_functions(dim, scalar)

    @wp.func
    def pair_lengths(hs: wp.array(dtype=scalar), i: int, j: int, h0: scalar, H0: scalar):
        # symmetrised ADKE lengths h_ij = (h_i + h_j)/2, H_ij = (H0/h0) h_ij; else fixed
        if wp.static(adaptive):
            h_ij = half * (hs[i] + hs[j])
            return h_ij, h_ij * (H0 / h0)
        return h0, H0

    # ------------------------------------------------------------------ ADKE pilot density
    @wp.kernel(enable_backward=False, module="unique")
    def pilot_density(grid: wp.uint64, points: wp.array(dtype=wp.vec3), qr: float,
                      x: wp.array(dtype=vec), replica: wp.array(dtype=wp.int32),
                      status: wp.array(dtype=wp.int32), mass: wp.array(dtype=scalar), box: vec,
                      h0: scalar, log_pilot: wp.array(dtype=scalar)):
        tid = wp.tid()
        i = wp.hash_grid_point_id(grid, tid)
        r = replica[i]
        if status[r] != 0:
            return
        xi = x[i]
        s = zero
        if wp.static(grouped):
            query = wp.hash_grid_query(grid, points[i], qr, r)
        else:
            query = wp.hash_grid_query(grid, points[i], qr)
        for j in query:
            d = min_image(xi - x[j], box)
            rr = wp.dot(d, d)
            if rr < h0 * h0:
                s += mass[j] * kernel_w(wp.sqrt(rr), h0)
        log_pilot[i] = wp.log(s)

    @wp.kernel(enable_backward=False, module="unique")
    def adaptive_length(log_pilot: wp.array(dtype=scalar), replica: wp.array(dtype=wp.int32),
                        status: wp.array(dtype=wp.int32), log_mean: wp.array(dtype=wp.float64),
                        h0: scalar, k: scalar, eps: scalar, h_min: scalar, h_max: scalar,
                        hs: wp.array(dtype=scalar)):
        i = wp.tid()
        r = replica[i]
        if status[r] != 0:
            return
        hi = h0 * k * wp.exp(-eps * (log_pilot[i] - scalar(log_mean[r])))
        hs[i] = wp.clamp(hi, h_min, h_max)

    # ------------------------------------------------------------------ pass 1: densities
    @wp.kernel(enable_backward=False, module="unique")
    def density(grid: wp.uint64, points: wp.array(dtype=wp.vec3), qr: float,
                x: wp.array(dtype=vec), v: wp.array(dtype=vec), replica: wp.array(dtype=wp.int32),
                status: wp.array(dtype=wp.int32), mass: wp.array(dtype=scalar), box: vec,
                h0: scalar, H0: scalar, hs: wp.array(dtype=scalar), a: scalar,
                rho: wp.array(dtype=scalar), rhobar: wp.array(dtype=scalar),
                dvdt: wp.array(dtype=vec), dudt: wp.array(dtype=scalar)):
        tid = wp.tid()
        i = wp.hash_grid_point_id(grid, tid)
        r = replica[i]
        if status[r] != 0:
            return
        xi = x[i]
        s_h = zero
        s_H = zero
        if wp.static(fused_cohesion):
            vi = v[i]
            grad_sum = vec()
            work = zero
        if wp.static(grouped):
            query = wp.hash_grid_query(grid, points[i], qr, r)
        else:
            query = wp.hash_grid_query(grid, points[i], qr)
        for j in query:
            d = min_image(xi - x[j], box)
            rr = wp.dot(d, d)
            h_ij, H_ij = pair_lengths(hs, i, j, h0, H0)
            dist = wp.sqrt(rr)
            if rr < h_ij * h_ij:
                s_h += mass[j] * kernel_w(dist, h_ij)
            if wp.static(cohesion):
                if rr < H_ij * H_ij:
                    s_H += mass[j] * kernel_w(dist, H_ij)
                    if wp.static(fused_cohesion):
                        # j == i adds nothing: d = 0 and v_ii = 0
                        m_grad_W = (-mass[j] * kernel_f(dist, H_ij)) * d
                        grad_sum += m_grad_W
                        work += wp.dot(vi - v[j], m_grad_W)
        rho[i] = s_h
        if wp.static(cohesion):
            rhobar[i] = s_H
        else:
            rhobar[i] = s_h
        if wp.static(fused_cohesion):
            # B = A^H_i + A^H_j = -2a: acc -= m_j B grad W, du += m_j B (v_ij . grad W) / 2
            dvdt[i] = (two * a) * grad_sum
            dudt[i] = -a * work

    # ------------------------------------------------------------------ pass 2: stress
    @wp.kernel(enable_backward=False, module="unique")
    def stress(grid: wp.uint64, points: wp.array(dtype=wp.vec3), qr: float,
               x: wp.array(dtype=vec), v: wp.array(dtype=vec), u: wp.array(dtype=scalar),
               replica: wp.array(dtype=wp.int32), status: wp.array(dtype=wp.int32),
               mass: wp.array(dtype=scalar), box: vec, h0: scalar, H0: scalar,
               hs: wp.array(dtype=scalar), rho: wp.array(dtype=scalar),
               rhobar: wp.array(dtype=scalar), gradient_coefficient: wp.array(dtype=scalar),
               a: scalar, b: scalar, kb: scalar, eta: scalar, eta_v: scalar,
               temperature: wp.array(dtype=scalar), sound_speed: wp.array(dtype=scalar),
               stress_h: wp.array(dtype=stress_t), stress_H: wp.array(dtype=stress_t),
               velocity_gradient: wp.array(dtype=mat), grad_rhobar: wp.array(dtype=vec),
               lap_rhobar: wp.array(dtype=scalar)):
        tid = wp.tid()
        i = wp.hash_grid_point_id(grid, tid)
        r = replica[i]
        if status[r] != 0:
            return
        rho_i = rho[i]
        rb_i = rhobar[i]
        if wp.static(cohesion):
            T_i = (u[i] + a * rb_i) / kb
        else:
            T_i = u[i] / kb
        temperature[i] = T_i
        p_rep = rho_i * kb * T_i / (one - rho_i * b)
        sound_speed[i] = wp.sqrt(two * kb * wp.max(T_i, zero)) / (one - rho_i * b)
        if wp.static(tensor):
            xi = x[i]
            vi = v[i]
            G = mat()
            g = vec()
            lap = zero
            if wp.static(grouped):
                query = wp.hash_grid_query(grid, points[i], qr, r)
            else:
                query = wp.hash_grid_query(grid, points[i], qr)
            for j in query:
                d = min_image(xi - x[j], box)
                rr = wp.dot(d, d)
                h_ij, H_ij = pair_lengths(hs, i, j, h0, H0)
                dist = wp.sqrt(rr)
                if wp.static(viscosity):
                    if rr < h_ij * h_ij:
                        grad_w = -kernel_f(dist, h_ij) * d
                        G += (mass[j] / rho[j]) * wp.outer(v[j] - vi, grad_w)
                if wp.static(capillary):
                    if rr < H_ij * H_ij:
                        f_H = kernel_f(dist, H_ij)
                        w_j = mass[j] / rhobar[j] * (rhobar[j] - rb_i)
                        g += w_j * (-f_H * d)
                        lap += two * w_j * f_H
            ident = wp.identity(n=wp.static(dim), dtype=scalar)
            P_h = p_rep * ident
            if wp.static(viscosity):
                div_v = wp.trace(G)
                S = half * (G + wp.transpose(G)) - (div_v * inv_dim) * ident
                P_h = P_h - (two * eta) * S - (eta_v * div_v) * ident
                velocity_gradient[i] = G
            P_H = (-a * rb_i * rb_i) * ident
            if wp.static(capillary):
                M = gradient_coefficient[r]
                P_H = P_H - (M * (rb_i * lap + half * wp.dot(g, g))) * ident + M * wp.outer(g, g)
                grad_rhobar[i] = g
                lap_rhobar[i] = lap
            stress_h[i] = P_h / (rho_i * rho_i)
            if wp.static(cohesion):
                stress_H[i] = P_H / (rb_i * rb_i)
        else:
            stress_h[i] = p_rep / (rho_i * rho_i)
            if wp.static(cohesion):
                stress_H[i] = -a

    # ------------------------------------------------------------------ pass 3: forces
    @wp.func
    def pair_work(A: stress_t, vij: vec, grad_w: vec) -> scalar:
        if wp.static(tensor):
            return wp.dot(vij, A * grad_w)
        else:
            return A * wp.dot(vij, grad_w)

    @wp.kernel(enable_backward=False, module="unique")
    def forces(grid: wp.uint64, points: wp.array(dtype=wp.vec3), qr: float,
               x: wp.array(dtype=vec), v: wp.array(dtype=vec),
               replica: wp.array(dtype=wp.int32), status: wp.array(dtype=wp.int32),
               mass: wp.array(dtype=scalar), box: vec, h0: scalar, H0: scalar,
               hs: wp.array(dtype=scalar), rho: wp.array(dtype=scalar),
               temperature: wp.array(dtype=scalar), sound_speed: wp.array(dtype=scalar),
               stress_h: wp.array(dtype=stress_t), stress_H: wp.array(dtype=stress_t),
               alpha: scalar, beta: scalar, conductivity: scalar,
               core_strength: scalar, core_radius: scalar,
               dvdt: wp.array(dtype=vec), dudt: wp.array(dtype=scalar),
               core_energy: wp.array(dtype=scalar)):
        tid = wp.tid()
        i = wp.hash_grid_point_id(grid, tid)
        r = replica[i]
        if status[r] != 0:
            return
        xi = x[i]
        vi = v[i]
        A_hi = stress_h[i]
        if wp.static(fused_cohesion):
            acc = dvdt[i]
            du = dudt[i]
        else:
            acc = vec()
            du = zero
        phi = zero
        if wp.static(cohesion and tensor):
            A_Hi = stress_H[i]
        if wp.static(grouped):
            query = wp.hash_grid_query(grid, points[i], qr, r)
        else:
            query = wp.hash_grid_query(grid, points[i], qr)
        for j in query:
            if j == i:
                continue
            d = min_image(xi - x[j], box)
            rr = wp.dot(d, d)
            h_ij, H_ij = pair_lengths(hs, i, j, h0, H0)
            dist = wp.sqrt(rr)
            m_j = mass[j]
            vij = vi - v[j]
            if rr < h_ij * h_ij:
                f_h = kernel_f(dist, h_ij)
                grad_w = -f_h * d
                A = A_hi + stress_h[j]
                acc -= m_j * (A * grad_w)
                du += half * m_j * pair_work(A, vij, grad_w)
                if wp.static(art_visc):
                    vr = wp.dot(vij, d)
                    if vr < zero:
                        mu = h_ij * vr / (rr + scalar(0.01) * h_ij * h_ij)
                        c_ij = half * (sound_speed[i] + sound_speed[j])
                        rho_ij = half * (rho[i] + rho[j])
                        Pi = (-alpha * c_ij * mu + beta * mu * mu) / rho_ij
                        acc -= (m_j * Pi) * grad_w
                        du += half * m_j * Pi * wp.dot(vij, grad_w)
                if wp.static(conduction):
                    du -= m_j / (rho[i] * rho[j]) * two * conductivity * \
                        (temperature[i] - temperature[j]) * f_h
            if wp.static(cohesion and tensor):
                if rr < H_ij * H_ij:
                    grad_W = -kernel_f(dist, H_ij) * d
                    B = A_Hi + stress_H[j]
                    acc -= m_j * (B * grad_W)
                    du += half * m_j * pair_work(B, vij, grad_W)
            if wp.static(core):
                if rr < core_radius * core_radius:
                    s = one - rr / (core_radius * core_radius)
                    acc += (scalar(8.0) * core_strength / (core_radius * core_radius) * s * s * s
                            / mass[i]) * d
                    phi += half * core_strength * s * s * s * s
        dvdt[i] = acc
        dudt[i] = du
        if wp.static(core):
            core_energy[i] = phi

    return SimpleNamespace(
        pilot_density=pilot_density, adaptive_length=adaptive_length, density=density,
        stress=stress, forces=forces, vec=vec, mat=mat, stress_t=stress_t,
    )
