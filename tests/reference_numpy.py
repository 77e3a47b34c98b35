"""Independent plain-NumPy float64 reference for the warpvdw smooth-particle van der Waals fluid.

This module is the test oracle for the Warp kernels. It implements, term by term, the discrete
equations of ``docs/equations.md`` (the section names below follow that document) for ONE
replica, by brute force over all N^2 pairs with the minimum image convention in a periodic box.
It deliberately imports nothing from ``warpvdw``.

Conventions (as in equations.md):
    r_ij = minimum image of x_i - x_j (per axis s - L round(s / L)),  r = |r_ij|,
    v_ij = v_i - v_j,  grad_i W_ij = -F(r_ij, h_ij) r_ij,
    tensors are indexed [..., a, b] with G^{ab} = dv^a / dx^b,
    "A . g" is the matrix-vector product A^{ab} g^b and "A : v g" = sum_ab A^{ab} v^a g^b.
Pair arrays have shape (N, N, ...) with the first index i and the second index j.
"""

from __future__ import annotations

import numpy as np

# ----------------------------------------------------------------------------------------------
# Kernel (Lucy)
# ----------------------------------------------------------------------------------------------

#: normalisation constants C_d of the Lucy kernel
KERNEL_C = {2: 5.0 / np.pi, 3: 105.0 / (16.0 * np.pi)}


def _kernel_constant(d):
    if d not in KERNEL_C:
        raise ValueError(f"dimension must be 2 or 3, got {d}")
    return KERNEL_C[d]


def lucy_W(r, h, d):
    """W(r, h) = C_d / h^d (1 + 3q)(1 - q)^3 for q = r/h < 1, else 0."""
    r = np.asarray(r, dtype=np.float64)
    h = np.asarray(h, dtype=np.float64)
    q = r / h
    w = _kernel_constant(d) / h**d * (1.0 + 3.0 * q) * (1.0 - q) ** 3
    return np.where(q < 1.0, w, 0.0)


def lucy_dWdr(r, h, d):
    """dW/dr = -12 C_d q (1 - q)^2 / h^(d+1) for q < 1, else 0."""
    r = np.asarray(r, dtype=np.float64)
    h = np.asarray(h, dtype=np.float64)
    q = r / h
    dw = -12.0 * _kernel_constant(d) * q * (1.0 - q) ** 2 / h ** (d + 1)
    return np.where(q < 1.0, dw, 0.0)


def lucy_F(r, h, d):
    """F(r, h) = -(1/r) dW/dr = 12 C_d (1 - q)^2 / h^(d+2) for q < 1, else 0 (finite at r = 0)."""
    r = np.asarray(r, dtype=np.float64)
    h = np.asarray(h, dtype=np.float64)
    q = r / h
    f = 12.0 * _kernel_constant(d) * (1.0 - q) ** 2 / h ** (d + 2)
    return np.where(q < 1.0, f, 0.0)


# ----------------------------------------------------------------------------------------------
# Geometry
# ----------------------------------------------------------------------------------------------


def minimum_image(s, box):
    """Per axis s - L round(s / L)."""
    box = np.asarray(box, dtype=np.float64)
    return s - box * np.round(s / box)


def pair_separations(x, box):
    """r_ij = minimum image of (x_i - x_j), shape (N, N, d), and r = |r_ij|, shape (N, N)."""
    x = np.asarray(x, dtype=np.float64)
    rij = minimum_image(x[:, None, :] - x[None, :, :], box)
    r = np.sqrt(np.sum(rij * rij, axis=-1))
    return rij, r


def wrap_positions(x, box):
    """Wrap positions into [0, L) per axis."""
    box = np.asarray(box, dtype=np.float64)
    xw = np.mod(x, box)
    # np.mod can return exactly L for tiny negative inputs (rounding); map those to 0.
    return np.where(xw >= box, xw - box, xw)


def grad_W(rij, r, hpair, d):
    """grad_i W(r_ij, h_ij) = -F(r_ij, h_ij) r_ij, shape (N, N, d)."""
    return -lucy_F(r, hpair, d)[:, :, None] * rij


def _check_cutoff(cutoff, box, what):
    """The minimum image sum is only exact if each support radius is <= L/2 on every axis."""
    cutoff = float(np.max(cutoff))
    if 2.0 * cutoff > float(np.min(box)) * (1.0 + 1e-12):
        raise ValueError(
            f"{what} = {cutoff} exceeds half the smallest box length {float(np.min(box)) / 2}; "
            "the minimum image convention would miss periodic images"
        )


# ----------------------------------------------------------------------------------------------
# SPH operators used in pass 2 (written generically so they can be tested on prescribed fields)
# ----------------------------------------------------------------------------------------------


def sph_gradient(f, rij, r, hpair, m, dens, d):
    """sum_j (m_j / dens_j) (f_j - f_i) (x) grad_i W(r_ij, h_ij).

    f: (N,) -> returns (N, d);  f: (N, k) -> returns (N, k, d) with [i, a, b] = d f^a / d x^b.
    """
    f = np.asarray(f, dtype=np.float64)
    vol = m / dens  # m_j / dens_j
    gw = grad_W(rij, r, hpair, d)  # (N, N, d)
    df = f[None, :, ...] - f[:, None, ...]  # [i, j, ...] = f_j - f_i
    if f.ndim == 1:
        return np.einsum("j,ij,ijb->ib", vol, df, gw)
    return np.einsum("j,ija,ijb->iab", vol, df, gw)


def brookshaw_laplacian(f, r, hpair, m, dens, d):
    """2 sum_j (m_j / dens_j) (f_j - f_i) F(r_ij, h_ij), shape (N,)."""
    f = np.asarray(f, dtype=np.float64)
    vol = m / dens
    df = f[None, :] - f[:, None]  # f_j - f_i
    return 2.0 * np.einsum("j,ij,ij->i", vol, df, lucy_F(r, hpair, d))


# ----------------------------------------------------------------------------------------------
# Adaptive smoothing length (ADKE)
# ----------------------------------------------------------------------------------------------


def adke_smoothing_lengths(r, m, h0, H0, d, k=1.0, eps=0.5, h_min_factor=0.5, h_max_factor=2.0):
    """Returns (h_i, H_i, pilot_i) of ADKE (Sigalotti et al. 2006) for one replica.

    pilot_i = sum_j m_j W(r_ij, h0);  g = exp(mean log pilot);
    h_i = clip(h0 k (pilot_i / g)^(-eps), h0 h_min_factor, h0 h_max_factor);  H_i = (H0/h0) h_i.
    """
    pilot = np.sum(m[None, :] * lucy_W(r, h0, d), axis=1)
    g = np.exp(np.mean(np.log(pilot)))
    h_i = np.clip(h0 * k * (pilot / g) ** (-eps), h0 * h_min_factor, h0 * h_max_factor)
    H_i = (H0 / h0) * h_i
    return h_i, H_i, pilot


# ----------------------------------------------------------------------------------------------
# Rates
# ----------------------------------------------------------------------------------------------


def _on(flag, coefficient_nonzero):
    """An effect left as None is on when its coefficient is nonzero."""
    return bool(coefficient_nonzero) if flag is None else bool(flag)


def reference_rates(x, v, u, m, box, *, a=2.0, b=0.5, kb=1.0, h=2.5, H=5.0, M=0.0,
                    eta=0.0, eta_v=0.0, conductivity=0.0, alpha=0.0, beta=0.0,
                    core_strength=0.0, core_radius=0.0,
                    cohesion=True, capillary=None, viscosity=None, artificial_viscosity=None,
                    conduction=None, anti_clumping=None,
                    adaptive_h=False, adke_k=1.0, adke_eps=0.5, h_min_factor=0.5, h_max_factor=2.0,
                    gradients=None, capillary_form="tensor"):
    """All rates of equations.md for one replica.

    x, v: (N, d) float64; u, m: (N,); box: (d,). Effects left as None are on when their
    coefficient is nonzero (capillary: M != 0; viscosity: eta or eta_v != 0; artificial_viscosity:
    alpha or beta != 0; conduction: conductivity != 0; anti_clumping: core_strength != 0).
    cohesion=False means no H kernel at all: rhobar := rho, no p_att, T = u/kb, and the capillary
    term is not allowed (ValueError). ``gradients=True`` forces pass 2 even when neither capillary
    nor viscosity is on (for comparing G, g, L alone); None means "as equations.md" (only when
    capillary or viscosity is on). ``capillary_form="energy"``: the capillary term is the force
    of E_cap = sum_i m_i M |g_i|^2 / (2 rhobar_i) instead of the tensor C (equations.md,
    "Energy-derived capillary force"); `capillary_energy` gives E_cap itself.

    Returns dict with float64 arrays: rho (N,), rhobar (N,), T (N,), p_rep (N,), p_att (N,),
    sound_speed (N,), h (N,), H (N,), velocity_gradient (N,d,d) (zeros if not computed),
    grad_rhobar (N,d), lap_rhobar (N,) (zeros if not computed), P_h (N,d,d), P_H (N,d,d),
    dvdt (N,d), dudt (N,), core_energy (float, Phi), capillary_energy (float, E_cap; 0 with
    the tensor form), capillary_potential (N,) (phi_i = dE_cap/drhobar_i; zeros unless the
    energy form).
    """
    x = np.asarray(x, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    m = np.asarray(m, dtype=np.float64)
    box = np.asarray(box, dtype=np.float64)
    n, d = x.shape
    if box.shape != (d,):
        raise ValueError(f"box must have shape ({d},), got {box.shape}")
    eye = np.eye(d)

    capillary_on = _on(capillary, M != 0.0)
    viscosity_on = _on(viscosity, eta != 0.0 or eta_v != 0.0)
    av_on = _on(artificial_viscosity, alpha != 0.0 or beta != 0.0)
    conduction_on = _on(conduction, conductivity != 0.0)
    core_on = _on(anti_clumping, core_strength != 0.0)
    if capillary_on and not cohesion:
        raise ValueError("the capillary term needs the cohesive H kernel (cohesion=True)")
    if capillary_form not in ("tensor", "energy"):
        raise ValueError(f"capillary_form must be 'tensor' or 'energy', got {capillary_form!r}")
    energy_form = capillary_on and capillary_form == "energy"
    tensor_capillary = capillary_on and not energy_form
    pass2_on = (capillary_on or viscosity_on) if gradients is None else bool(gradients)

    # --- geometry: r_ij (minimum image), r, v_ij ------------------------------------------
    rij, r = pair_separations(x, box)
    vij = v[:, None, :] - v[None, :, :]

    # --- smoothing lengths: h_ij = (h_i + h_j)/2 with ADKE, else constant ------------------
    if adaptive_h:
        _check_cutoff(h, box, "h0 (ADKE pilot)")
        h_i, H_i, _ = adke_smoothing_lengths(r, m, h, H, d, adke_k, adke_eps,
                                             h_min_factor, h_max_factor)
    else:
        h_i = np.full(n, float(h))
        H_i = np.full(n, float(H))
    h_ij = 0.5 * (h_i[:, None] + h_i[None, :])
    H_ij = 0.5 * (H_i[:, None] + H_i[None, :])
    _check_cutoff(h_ij, box, "h_ij")
    if cohesion:
        _check_cutoff(H_ij, box, "H_ij")
    if core_on:
        _check_cutoff(core_radius, box, "core_radius")

    # kernel gradients grad_i W(r_ij, h_ij) and grad_i W(r_ij, H_ij)
    gWh = grad_W(rij, r, h_ij, d)
    gWH = grad_W(rij, r, H_ij, d) if cohesion else None

    # --- pass 1: densities (j = i included) --------------------------------------------------
    rho = np.sum(m[None, :] * lucy_W(r, h_ij, d), axis=1)
    if cohesion:
        rhobar = np.sum(m[None, :] * lucy_W(r, H_ij, d), axis=1)
    else:
        rhobar = rho.copy()

    # --- per-particle equation of state ------------------------------------------------------
    if cohesion:
        T = (u + a * rhobar) / kb
        p_att = -a * rhobar**2
    else:
        T = u / kb
        p_att = np.zeros(n)
    p_rep = rho * kb * T / (1.0 - rho * b)
    c = np.sqrt(2.0 * kb * np.maximum(T, 0.0)) / (1.0 - rho * b)

    # --- pass 2: gradients -------------------------------------------------------------------
    G = np.zeros((n, d, d))
    g = np.zeros((n, d))
    L = np.zeros(n)
    if pass2_on:
        # G^{ab}_i = sum_j (m_j/rho_j) (v_j - v_i)^a grad_i^b W(r_ij, h_ij)
        G = sph_gradient(v, rij, r, h_ij, m, rho, d)
        if cohesion:
            # g_i = sum_j (m_j/rhobar_j) (rhobar_j - rhobar_i) grad_i W(r_ij, H_ij)
            g = sph_gradient(rhobar, rij, r, H_ij, m, rhobar, d)
            # L_i = 2 sum_j (m_j/rhobar_j) (rhobar_j - rhobar_i) F(r_ij, H_ij)
            L = brookshaw_laplacian(rhobar, r, H_ij, m, rhobar, d)

    trG = np.trace(G, axis1=1, axis2=2)
    S = 0.5 * (G + np.transpose(G, (0, 2, 1))) - (trG / d)[:, None, None] * eye

    # --- pressure tensors --------------------------------------------------------------------
    P_h = p_rep[:, None, None] * eye
    if viscosity_on:
        P_h = P_h - 2.0 * eta * S - eta_v * trG[:, None, None] * eye
    P_H = np.zeros((n, d, d))
    if cohesion:
        P_H = p_att[:, None, None] * eye
        if tensor_capillary:
            gg = np.sum(g * g, axis=1)
            C = (-M * (rhobar * L + 0.5 * gg))[:, None, None] * eye + M * np.einsum("ia,ib->iab", g, g)
            P_H = P_H + C

    # --- pass 3: rates -----------------------------------------------------------------------
    # A^h_ij = P^h_i/rho_i^2 + P^h_j/rho_j^2,  A^H_ij = P^H_i/rhobar_i^2 + P^H_j/rhobar_j^2
    Qh = P_h / (rho**2)[:, None, None]
    Ah = Qh[:, None, :, :] + Qh[None, :, :, :]  # (N, N, d, d)

    # dv_i/dt = - sum_j m_j A^h_ij . grad_i W(r_ij, h_ij)  ( . = A^{ab} g^b )
    dvdt = -np.einsum("j,ijab,ijb->ia", m, Ah, gWh)
    # du_i/dt = 1/2 sum_j m_j A^h_ij : v_ij grad_i W(r_ij, h_ij)  ( : = A^{ab} v^a g^b )
    dudt = 0.5 * np.einsum("j,ijab,ija,ijb->i", m, Ah, vij, gWh)

    if cohesion:
        QH = P_H / (rhobar**2)[:, None, None]
        AH = QH[:, None, :, :] + QH[None, :, :, :]
        dvdt = dvdt - np.einsum("j,ijab,ijb->ia", m, AH, gWH)
        dudt = dudt + 0.5 * np.einsum("j,ijab,ija,ijb->i", m, AH, vij, gWH)

    if av_on:
        # Monaghan artificial viscosity, only for approaching pairs (v_ij . r_ij < 0)
        vr = np.sum(vij * rij, axis=-1)
        mu = h_ij * vr / (r**2 + 0.01 * h_ij**2)
        cbar = 0.5 * (c[:, None] + c[None, :])
        rho_mean = 0.5 * (rho[:, None] + rho[None, :])  # "rhobar_ij" = (rho_i + rho_j)/2
        Pi = (-alpha * cbar * mu + beta * mu**2) / rho_mean
        Pi = np.where(vr < 0.0, Pi, 0.0)
        dvdt = dvdt - np.einsum("j,ij,ijb->ib", m, Pi, gWh)
        dudt = dudt + 0.5 * np.einsum("j,ij,ija,ija->i", m, Pi, vij, gWh)

    if conduction_on:
        # - sum_j (m_j/(rho_i rho_j)) 2 lambda (T_i - T_j) F(r_ij, h_ij)
        Fh = lucy_F(r, h_ij, d)
        dT = T[:, None] - T[None, :]
        dudt = dudt - np.sum(m[None, :] / (rho[:, None] * rho[None, :])
                             * 2.0 * conductivity * dT * Fh, axis=1)

    cap_energy, phi = 0.0, np.zeros(n)
    if energy_form:
        cap_energy, phi, cap_acc = capillary_energy_force(rhobar, g, m, gWH, rij, r, H_ij, M, d)
        dvdt = dvdt + cap_acc

    core_energy = 0.0
    if core_on:
        sigma2 = core_radius**2
        inside = (r < core_radius) & ~np.eye(n, dtype=bool)  # j != i
        w = np.where(inside, 1.0 - r**2 / sigma2, 0.0)
        # f_core(r_ij) = (8 c_core / sigma^2) (1 - r^2/sigma^2)^3 r_ij  (force on i)
        f_core = np.sum((8.0 * core_strength / sigma2 * w**3)[:, :, None] * rij, axis=1)
        dvdt = dvdt + f_core / m[:, None]
        # Phi = sum_{pairs i<j} c_core (1 - r^2/sigma^2)^4
        core_energy = float(np.sum(np.triu(core_strength * w**4, k=1)))

    return {
        "rho": rho,
        "rhobar": rhobar,
        "T": T,
        "p_rep": p_rep,
        "p_att": p_att,
        "sound_speed": c,
        "h": h_i,
        "H": H_i,
        "velocity_gradient": G,
        "grad_rhobar": g,
        "lap_rhobar": L,
        "P_h": P_h,
        "P_H": P_H,
        "dvdt": dvdt,
        "dudt": dudt,
        "core_energy": core_energy,
        "capillary_energy": cap_energy,
        "capillary_potential": phi,
    }


def lucy_hessian(rij, r, hpair, d):
    """Hessian of W(|r_ij|, h_ij) with respect to r_ij, (N, N, d, d): -F 1 - (dF/dr / r) r r^T,
    with dF/dr = -24 C_d (1 - q) / h^(d+3); the r r^T / r part is 0 at r = 0."""
    q = r / hpair
    dFdr = np.where(q < 1.0, -24.0 * _kernel_constant(d) * (1.0 - q) / hpair ** (d + 3), 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        radial = np.where(r > 0, -dFdr / r, 0.0)
    return (-lucy_F(r, hpair, d)[:, :, None, None] * np.eye(d)
            + radial[:, :, None, None] * rij[:, :, :, None] * rij[:, :, None, :])


def capillary_energy_force(rhobar, g, m, gWH, rij, r, H_ij, M, d):
    """E_cap = sum_i m_i M |g_i|^2 / (2 rhobar_i) and minus its gradient over m (equations.md,
    "Energy-derived capillary force"), by the chain rule written out over all pairs.

    Returns (E_cap, phi (N,) = dE_cap/drhobar at fixed positions, dv/dt (N, d))."""
    e = 0.5 * m * M * np.sum(g * g, axis=1) / rhobar
    A = (m * M / rhobar)[:, None] * g                              # dE/dg_i
    # dg_i/drhobar_k: -sum_j (m_j/rhobar_j) gradW_ij for k = i, m_k rhobar_i/rhobar_k^2 gradW_ik
    dg_self = -np.einsum("j,ijb->ib", m / rhobar, gWH)
    cross = (m[None, :] * rhobar[:, None] / rhobar[None, :] ** 2)[:, :, None] * gWH   # [i, k]
    phi = -e / rhobar + np.sum(A * dg_self, axis=1) + np.einsum("ib,ikb->k", A, cross)
    # drhobar_j/dx_k: sum_l m_l gradW_kl for j = k, m_k gradW_kj otherwise
    f_rho = np.einsum("k,j,kjb->kb", phi, m, gWH) + np.einsum("j,k,kjb->kb", phi, m, gWH)
    # g_i = sum_j c_ij gradW(r_ij), c_ij = m_j (1 - rhobar_i/rhobar_j), at fixed rhobar
    c = m[None, :] * (1.0 - rhobar[:, None] / rhobar[None, :])
    hess = lucy_hessian(rij, r, H_ij, d)
    f_g = (np.einsum("kj,kjab,kb->ka", c, hess, A)
           - np.einsum("jk,kjab,jb->ka", c, hess, A))
    return float(np.sum(e)), phi, -(f_rho + f_g) / m[:, None]


# ----------------------------------------------------------------------------------------------
# Energy, thermostat, integrators
# ----------------------------------------------------------------------------------------------


def total_energy(v, u, m, core_energy):
    """E = sum_i m_i (|v_i|^2/2 + u_i) + Phi."""
    v = np.asarray(v, dtype=np.float64)
    return float(np.sum(m * (0.5 * np.sum(v * v, axis=1) + u)) + core_energy)


def reference_thermostat(u, m, T, T_target, dt, tau=0.0, kb=1.0):
    """Scaling thermostat of equations.md for one replica; returns (u_new, work).

    Tbar = sum m T / sum m;  s = 1 + (dt/tau)(T_target/Tbar - 1)  (tau <= dt: s = T_target/Tbar);
    u <- u + (s - 1) kb T;   work = sum m (s - 1) kb T.
    """
    u = np.asarray(u, dtype=np.float64)
    m = np.asarray(m, dtype=np.float64)
    T = np.asarray(T, dtype=np.float64)
    Tbar = np.sum(m * T) / np.sum(m)
    if tau <= dt:
        s = T_target / Tbar
    else:
        s = 1.0 + (dt / tau) * (T_target / Tbar - 1.0)
    du = (s - 1.0) * kb * T
    return u + du, float(np.sum(m * du))


def make_rates_fn(m, box, **params):
    """rates_fn(x, v, u) -> reference_rates(x, v, u, m, box, **params), for the integrators."""
    def rates_fn(x, v, u):
        return reference_rates(x, v, u, m, box, **params)
    return rates_fn


def rk4_step(state, dt, rates_fn):
    """Classical RK4 on (x, v, u). state: dict with x, v, u, box; rates_fn(x, v, u) -> dict with
    dvdt, dudt. Returns the new state (positions wrapped into [0, L))."""
    x, v, u, box = state["x"], state["v"], state["u"], state["box"]

    def f(xs, vs, us):
        rt = rates_fn(wrap_positions(xs, box), vs, us)
        return vs, rt["dvdt"], rt["dudt"]

    k1x, k1v, k1u = f(x, v, u)
    k2x, k2v, k2u = f(x + 0.5 * dt * k1x, v + 0.5 * dt * k1v, u + 0.5 * dt * k1u)
    k3x, k3v, k3u = f(x + 0.5 * dt * k2x, v + 0.5 * dt * k2v, u + 0.5 * dt * k2u)
    k4x, k4v, k4u = f(x + dt * k3x, v + dt * k3v, u + dt * k3u)
    return {
        "x": wrap_positions(x + dt / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x), box),
        "v": v + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v),
        "u": u + dt / 6.0 * (k1u + 2.0 * k2u + 2.0 * k3u + k4u),
        "box": box,
    }


def verlet_step(state, dt, rates_fn, rates=None):
    """Velocity Verlet (kick-drift-kick with predictor) of equations.md, one rate evaluation.

    state: dict with x, v, u, box; rates: the cached rates dict of the current state (evaluated
    here if None). Returns (new_state, new_rates); pass new_rates back in on the next step.
    """
    x, v, u, box = state["x"], state["v"], state["u"], state["box"]
    if rates is None:
        rates = rates_fn(x, v, u)
    a_n, du_n = rates["dvdt"], rates["dudt"]
    v_half = v + 0.5 * dt * a_n
    u_half = u + 0.5 * dt * du_n
    x_new = wrap_positions(x + dt * v_half, box)
    new_rates = rates_fn(x_new, v_half + 0.5 * dt * a_n, u_half + 0.5 * dt * du_n)
    v_new = v_half + 0.5 * dt * new_rates["dvdt"]
    u_new = u_half + 0.5 * dt * new_rates["dudt"]
    return {"x": x_new, "v": v_new, "u": u_new, "box": box}, new_rates
