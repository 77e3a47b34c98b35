"""Pictures of a run: the smooth-particle density field, the particle-density distribution over
the van der Waals phase diagram, frames of a scene and their animation.

The density field is the smooth-particle sum of the paper (eq. 13/14) evaluated on a pixel grid,

    rho(r) = sum_j m_j W(|r - r_j|, h)                (minimum image in the periodic box),

and, more generally, the interpolant A(r) = sum_j (m_j / rho_j) A_j W(|r - r_j|, h) of a
per-particle field A (A_j = rho_j gives rho(r) back). Pixel (j, i) of an (ny, nx) picture has its
centre at ((i + 1/2) L_x / nx, (j + 1/2) L_y / ny), so row 0 is the bottom of the box (draw with
``origin="lower"``). One Warp thread computes one pixel, visiting the particles of its replica
through a `wp.HashGrid` (`warpvdw.engine.neighbours.NeighbourGrid` in ``"groups"`` mode, so replicas stay
apart and hash cells wrap periodically); everything runs on the device that holds the particles.
In 3D the picture is the slice z = ``slice_z`` (default L_z / 2).

Entry points:

- `render_density_field`: NumPy arrays in, NumPy picture out, on any Warp device (default CPU);
- `render_batch_density`: the field of replicas of a live `warpvdw.Batch`, on the batch's device;
- `density_image`, `histogram_on_phase_diagram`, `combined_frame`: PNG pictures (matplotlib on an
  Agg canvas, no pyplot, as in `warpvdw.analysis.figures`);
- `FrameRecorder`: an observer for `warpvdw.scenes.runner.run_scene` writing ``frame_0000.png``, ...;
- `make_animation`: an animated GIF of frames (Pillow);
- `render_scene_outputs`: the final pictures of ``warpvdw scene NAME --render``.
"""

import functools
import shutil
from pathlib import Path

import numpy as np
import warp as wp

from warpvdw.analysis import figures as F
from warpvdw.engine.device import resolve_device
from warpvdw.engine.kernels import lucy
from warpvdw.engine.neighbours import NeighbourGrid, periodic_functions
from warpvdw.eos import DEFAULT_FLUID, coexistence, critical_point
from warpvdw.scenes.histograms import device_density_histogram, histogram_edges

__all__ = ["pixel_grid", "pixel_centres", "DensityRenderer", "render_density_field",
           "render_batch_density", "density_image", "histogram_on_phase_diagram",
           "combined_frame", "FrameRecorder", "make_animation", "render_scene_outputs"]

_SCALARS = {"float32": wp.float32, "float64": wp.float64}
DEFAULT_RESOLUTION = 256


# ----------------------------------------------------------------------------------------
# pixel grid
# ----------------------------------------------------------------------------------------

def pixel_grid(box, resolution=DEFAULT_RESOLUTION) -> tuple[int, int]:
    """(nx, ny) pixels of a picture of the box's (x, y) face.

    ``resolution`` is an int (pixels along the longer of L_x, L_y; the other axis gets the count
    that keeps pixels as square as possible) or an explicit ``(nx, ny)``.
    """
    box = np.asarray(box, dtype=float).reshape(-1)
    if box.size < 2:
        raise ValueError(f"box: need at least 2 lengths, got {box.tolist()}")
    if np.ndim(resolution) == 0:
        n = int(resolution)
        if n < 1:
            raise ValueError(f"resolution: got {resolution!r}; allowed: >= 1")
        lx, ly = box[0], box[1]
        if lx >= ly:
            return n, max(1, int(round(n * ly / lx)))
        return max(1, int(round(n * lx / ly))), n
    nx, ny = (int(v) for v in resolution)
    if nx < 1 or ny < 1:
        raise ValueError(f"resolution: got {tuple(resolution)!r}; allowed: (nx, ny) >= 1")
    return nx, ny


def pixel_centres(box, resolution=DEFAULT_RESOLUTION) -> tuple[np.ndarray, np.ndarray]:
    """Pixel-centre coordinates (xs (nx,), ys (ny,)) of `pixel_grid`:
    xs[i] = (i + 1/2) L_x / nx, ys[j] = (j + 1/2) L_y / ny."""
    box = np.asarray(box, dtype=float).reshape(-1)
    nx, ny = pixel_grid(box, resolution)
    return (np.arange(nx) + 0.5) * box[0] / nx, (np.arange(ny) + 0.5) * box[1] / ny


# ----------------------------------------------------------------------------------------
# the Warp kernel
# ----------------------------------------------------------------------------------------

@functools.lru_cache(maxsize=None)
def _field_kernel(dim: int, scalar, variable_h: bool):
    vec = wp.types.vector(dim, scalar)
    kernel_w, _ = lucy(dim, scalar)
    half = scalar(0.5)
    min_image, _ = periodic_functions(dim, scalar)

    @wp.kernel(enable_backward=False, module="unique")
    def density_field(grid: wp.uint64, qr: float, x: wp.array(dtype=vec),
                      weight: wp.array(dtype=scalar), hs: wp.array(dtype=scalar), h: scalar,
                      box: vec, inv_cell: vec, z0: scalar, first_replica: int,
                      field: wp.array3d(dtype=scalar)):
        k, j, i = wp.tid()
        r = first_replica + k
        ny = field.shape[1]
        nx = field.shape[2]
        p = vec()
        p[0] = (scalar(i) + half) * box[0] / scalar(nx)
        p[1] = (scalar(j) + half) * box[1] / scalar(ny)
        gz = float(0.0)
        if wp.static(dim == 3):
            p[2] = z0
            gz = float(z0 * inv_cell[2])
        q = wp.vec3(float(p[0] * inv_cell[0]), float(p[1] * inv_cell[1]), gz)
        s = scalar(0.0)
        query = wp.hash_grid_query(grid, q, qr, r)
        for n in query:
            d = min_image(p - x[n], box)
            hn = h
            if wp.static(variable_h):
                hn = hs[n]
            s += weight[n] * kernel_w(wp.length(d), hn)
        field[k, j, i] = s

    return density_field


class DensityRenderer:
    """Reusable state (hash grid, output buffer) for pictures of one particle layout.

    Args:
        n_replicas, n_per_replica: particle layout (replica r owns indices [r N, (r + 1) N)).
        box: (d,) periodic box.
        max_h: largest smoothing length any particle will use (hash-grid cell width).
        dim, scalar: dimension and Warp float type of the positions.
        device: Warp device of the particle arrays.
        resolution: see `pixel_grid`.
        slice_z: in 3D, the z of the pictured slice (default L_z / 2).
    """

    def __init__(self, n_replicas: int, n_per_replica: int, box, max_h: float, dim: int,
                 scalar=wp.float32, device: str = "cpu", resolution=DEFAULT_RESOLUTION,
                 slice_z: float | None = None):
        self.box = np.asarray(box, dtype=float).reshape(-1)
        if dim not in (2, 3) or self.box.shape != (dim,):
            raise ValueError(f"box: expected {dim} lengths for dim = {dim}, got {self.box.tolist()}")
        if not (np.isfinite(max_h) and max_h > 0):
            raise ValueError(f"h: got {max_h!r}; allowed: a finite number > 0")
        if np.any(self.box < 2.0 * max_h):
            raise ValueError(f"box: every length must be >= 2 h = {2 * max_h:g} for the minimum "
                             f"image; got {self.box.tolist()}")
        self.n_replicas, self.n_per_replica = int(n_replicas), int(n_per_replica)
        device = resolve_device(device)
        self.dim, self.scalar, self.device = dim, scalar, device
        self.max_h = float(max_h)
        self.nx, self.ny = pixel_grid(self.box, resolution)
        self.slice_z = float(self.box[2] / 2 if (dim == 3 and slice_z is None) else (slice_z or 0.0))
        self.grid = NeighbourGrid(self.n_replicas, self.box, self.max_h,
                                  self.n_replicas * self.n_per_replica, dim, scalar,
                                  mode="groups", device=device)
        self.vec = wp.types.vector(dim, scalar)
        self.box_vec = self.vec(*self.box)
        self._dummy = wp.zeros(1, dtype=scalar, device=device)
        self._out = {}

    @classmethod
    def for_batch(cls, batch, resolution=DEFAULT_RESOLUTION, slice_z=None) -> "DensityRenderer":
        """A renderer for the particles of a `warpvdw.Batch`, on its device and precision."""
        return cls(batch.n_replicas, batch.n_per_replica, batch.box, _batch_max_h(batch),
                   batch.dim, batch.scalar, batch.device, resolution, slice_z)

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx) of one picture."""
        return self.ny, self.nx

    def render(self, x: wp.array, weight: wp.array, replica: wp.array, h: float,
               hs: wp.array | None = None, replicas=None) -> np.ndarray:
        """Field of the replicas ``replicas`` (an int, a ``range``/slice of consecutive
        replicas, or None for all) as a NumPy array (n, ny, nx), or (ny, nx) for an int.

        ``x`` (R N,) positions, ``weight`` (R N,) particle weights (masses for the density),
        ``replica`` (R N,) replica indices, all on this renderer's device; ``h`` the smoothing
        length, or ``hs`` (R N,) per-particle lengths (each <= max_h).
        """
        single = isinstance(replicas, (int, np.integer))
        if replicas is None:
            first, count = 0, self.n_replicas
        elif single:
            first, count = int(replicas), 1
        else:
            rr = range(self.n_replicas)[replicas] if isinstance(replicas, slice) else replicas
            rr = list(rr)
            if not rr or rr != list(range(rr[0], rr[0] + len(rr))):
                raise ValueError(f"replicas: need consecutive indices, got {rr}")
            first, count = rr[0], len(rr)
        if first < 0 or first + count > self.n_replicas:
            raise ValueError(f"replica: got {replicas!r}; allowed: 0 .. {self.n_replicas - 1}")
        out = self._out.get(count)
        if out is None:
            out = self._out[count] = wp.zeros((count, self.ny, self.nx), dtype=self.scalar,
                                              device=self.device)
        self.grid.build(x, replica)
        kernel = _field_kernel(self.dim, self.scalar, hs is not None)
        wp.launch(kernel, dim=(count, self.ny, self.nx),
                  inputs=[self.grid.id, self.grid.query_radius(self.max_h), x, weight,
                          hs if hs is not None else self._dummy, self.scalar(h), self.box_vec,
                          self.grid.inv_cell, self.scalar(self.slice_z), first, out],
                  device=self.device)
        field = out.numpy().astype(float)
        return field[0] if single else field


def render_density_field(positions, masses=1.0, densities=None, box=None, h: float = 2.5,
                         resolution=DEFAULT_RESOLUTION, *, values=None, device: str = "cpu",
                         precision: str = "float32", slice_z: float | None = None) -> np.ndarray:
    """Smooth-particle density field on a pixel grid, from NumPy arrays.

    Args:
        positions: (N, d) or (R, N, d) particle positions (wrapped into the box here).
        masses: particle masses m_j, broadcast to (R, N).
        densities: particle densities rho_j ((R, N)); only needed with ``values``.
        box: (d,) periodic box lengths (each >= 2 h).
        h: smoothing length, a number or per-particle (R, N) lengths.
        resolution: pixels, see `pixel_grid`.
        values: optional per-particle field A_j ((R, N)): return the interpolant
            sum_j (m_j / rho_j) A_j W instead of the density sum_j m_j W.
        device: Warp device to compute on ("cpu", "cuda", "cuda:N").
        precision: "float32" or "float64" arithmetic in the kernel.
        slice_z: 3D only, z of the pictured slice (default L_z / 2).
    Returns:
        (ny, nx) for (N, d) input, (R, ny, nx) for (R, N, d) input; pixel (j, i) at
        ((i + 1/2) L_x / nx, (j + 1/2) L_y / ny).
    """
    if box is None:
        raise ValueError("box: required")
    if precision not in _SCALARS:
        raise ValueError(f"precision: got {precision!r}; allowed: {list(_SCALARS)}")
    scalar = _SCALARS[precision]
    x = np.asarray(positions, dtype=float)
    batched = x.ndim == 3
    if x.ndim == 2:
        x = x[None]
    if x.ndim != 3:
        raise ValueError(f"positions: expected (N, d) or (R, N, d), got shape {np.shape(positions)}")
    R, N, d = x.shape
    device = resolve_device(device)
    box = np.asarray(box, dtype=float).reshape(-1)
    if box.shape != (d,):
        raise ValueError(f"box: expected {d} lengths, got {box.tolist()}")
    x = x - box * np.floor(x / box)
    x = np.where(x >= box, 0.0, x)  # x = L (after rounding) is x = 0
    m = _per_particle("masses", masses, R, N)
    w = m
    if values is not None:
        if densities is None:
            raise ValueError("densities: required with values (the interpolant divides by rho_j)")
        w = m * _per_particle("values", values, R, N) / _per_particle("densities", densities, R, N)
    h_arr = np.asarray(h, dtype=float)
    variable = h_arr.size > 1
    max_h = float(h_arr.max())
    renderer = DensityRenderer(R, N, box, max_h, d, scalar, device, resolution, slice_z)
    vec = renderer.vec
    xs = wp.array(np.ascontiguousarray(x.reshape(R * N, d)), dtype=vec, device=device)
    ws = wp.array(np.ascontiguousarray(w, dtype=float).reshape(R * N), dtype=scalar, device=device)
    rep = wp.array(np.repeat(np.arange(R, dtype=np.int32), N), dtype=wp.int32, device=device)
    hs = None
    if variable:
        hs = wp.array(_per_particle("h", h_arr, R, N).reshape(-1), dtype=scalar, device=device)
    field = renderer.render(xs, ws, rep, max_h, hs)
    return field if batched else field[0]


def _per_particle(name, value, R, N) -> np.ndarray:
    """A number, (N,) or (R, N) per-particle values as a contiguous (R, N) float array."""
    try:
        return np.ascontiguousarray(np.broadcast_to(np.asarray(value, dtype=float), (R, N)))
    except ValueError:
        raise ValueError(f"{name}: expected a number, ({N},) or ({R}, {N}) values, got shape "
                         f"{np.shape(value)}") from None


def _batch_max_h(batch) -> float:
    p = batch.physics
    return p.h * (p.h_max_factor if batch.effects.adaptive_h else 1.0)


def render_batch_density(batch, replicas=0, resolution=DEFAULT_RESOLUTION, *,
                         renderer: DensityRenderer | None = None) -> np.ndarray:
    """Density field sum_j m_j W(|r - r_j|, h) of replicas of a `warpvdw.Batch`, on its device.

    Uses the current positions and masses (and, with ADKE, the per-particle h of the latest rate
    evaluation). ``replicas``: an int ((ny, nx) out), consecutive indices or None for all
    ((n, ny, nx) out). Pass a ``renderer`` (from `DensityRenderer.for_batch`) to reuse its grid.
    """
    if renderer is None:
        renderer = DensityRenderer.for_batch(batch, resolution)
    hs = batch.hs if batch.effects.adaptive_h else None
    return renderer.render(batch.x, batch.mass, batch.replica, batch.physics.h, hs, replicas)


# ----------------------------------------------------------------------------------------
# pictures
# ----------------------------------------------------------------------------------------

def _default_b() -> float:
    return float(DEFAULT_FLUID.b)


def _field_axes(ax, field, box, vmin, vmax, cmap, title):
    field = np.asarray(field, dtype=float)
    if field.ndim != 2:
        raise ValueError(f"field: expected (ny, nx), got shape {field.shape}")
    box = np.asarray(box, dtype=float).reshape(-1)
    im = ax.imshow(field, origin="lower", extent=(0.0, box[0], 0.0, box[1]), vmin=vmin,
                   vmax=vmax, cmap=cmap, interpolation="nearest", aspect="equal")
    ax.set_xlabel(F.LABELS["x"], fontsize=F.FONT_SIZE)
    ax.set_ylabel(F.LABELS["y"], fontsize=F.FONT_SIZE)
    if title:
        ax.set_title(title, fontsize=F.FONT_SIZE)
    cb = ax.figure.colorbar(im, ax=ax, fraction=0.046 * max(0.5, min(2.0, box[1] / box[0])),
                            pad=0.03)
    cb.set_label(F.LABELS["density"], fontsize=F.FONT_SIZE)
    return im


def _time_title(title, time, default="Smooth-particle mass density"):
    if title is None:
        title = default
    if time is not None and np.isfinite(time):
        title = f"{title}, t = {time:.4g}" if title else f"t = {time:.4g}"
    return title


def density_image(field, box, path=None, vmin: float = 0.0, vmax: float | None = None,
                  title: str | None = None, *, time: float | None = None, cmap: str = "viridis",
                  dpi: int = F.DPI):
    """PNG of a density field (as the paper's figure 4, right); returns the Figure.

    ``field`` (ny, nx) from `render_density_field` (row 0 at y = 0), ``box`` its (d,) box;
    colour scale [vmin, vmax], default [0, 1/b] (the whole range a van der Waals density can
    take); ``time`` is appended to the title.
    """
    box = np.asarray(box, dtype=float).reshape(-1)
    vmax = 1.0 / _default_b() if vmax is None else vmax
    aspect = box[1] / box[0]
    width = 6.5
    height = float(np.clip(4.8 * aspect + 1.1, 2.6, 8.0))
    fig = F.new_figure(figsize=(width, height), layout="constrained")
    ax = fig.add_subplot(111)
    _field_axes(ax, field, box, vmin, vmax, cmap, _time_title(title, time))
    return F.save(fig, path, dpi=dpi)


def histogram_on_phase_diagram(hist, centres, temperature, path=None, *, density_floor=None,
                               height: float | None = None, ax=None, title: str | None = None,
                               T_range: tuple[float, float] | None = None,
                               show_spinodal: bool = True, label: str | None = None,
                               dpi: int = F.DPI):
    """Particle-density distribution drawn over the phase diagram (the paper's figures 4 left
    and 1 right); returns the Figure.

    x: mass density over [0, 1/b]; y: temperature (`warpvdw.analysis.figures.LABELS`). The
    exact van der Waals binodal (black, through the critical point, star) and spinodal
    (dashed) from `warpvdw.eos`; each histogram is a filled curve standing on its thermostat
    temperature (horizontal grey line), its height scaled so that the tallest peak of all is
    ``height`` temperature units (default: 0.9 x the smallest spacing of the temperatures, or
    0.3 T_c for one); black dots mark the exact coexistence densities at each T < T_c, and a
    dotted line the density floor m W(0, h) if given.

    Args:
        hist: (B,) or (nT, B) normalised histograms (probability density in rho).
        centres: (B,) bin centres.
        temperature: a number or (nT,) thermostat temperatures, one per histogram.
        path: where to save (format from the suffix), or None.
        density_floor: a number, or None.
        ax: draw into this Axes instead of a new figure.
        T_range: (T_low, T_high) of the y axis; default from the temperatures and T_c.
    """
    hist = np.atleast_2d(np.asarray(hist, dtype=float))
    centres = np.asarray(centres, dtype=float).reshape(-1)
    Ts = np.atleast_1d(np.asarray(temperature, dtype=float)).reshape(-1)
    if hist.shape[-1] != centres.size:
        raise ValueError(f"hist: last axis {hist.shape[-1]} != {centres.size} bin centres")
    if Ts.size != hist.shape[0]:
        raise ValueError(f"temperature: {Ts.size} values for {hist.shape[0]} histograms")
    Tc, rhoc, _ = critical_point()
    b = _default_b()

    if height is None:
        uniq = np.unique(Ts[np.isfinite(Ts)])
        height = 0.9 * float(np.min(np.diff(uniq))) if uniq.size > 1 else 0.3 * Tc
    finite = hist[np.isfinite(hist)]
    peak = float(finite.max()) if finite.size else 0.0
    scale = height / peak if peak > 0 else 0.0

    own = ax is None
    fig = F.new_figure(figsize=(6.0, 4.5)) if own else ax.figure
    ax = fig.add_subplot(111) if own else ax
    if T_range is None:
        lo = max(0.0, float(np.nanmin(Ts)) - 0.12 * Tc) if np.isfinite(Ts).any() else 0.5 * Tc
        hi = max(1.08 * Tc, float(np.nanmax(Ts)) + height * 1.08) if np.isfinite(Ts).any() else 1.1 * Tc
        T_range = (lo, hi)
    F.exact_lines(ax, max(T_range[0], 1e-3), show_spinodal=show_spinodal)

    colours = [F.OKABE_ITO[0]] if Ts.size == 1 else F.ordered_colours(Ts.size)
    for k, T in enumerate(Ts):
        if not np.isfinite(T):
            continue
        y = hist[k]
        ax.axhline(T, color="0.5", lw=1.1, zorder=4,
                   label=(f"thermostat T = {T:.4g}" if Ts.size == 1 else
                          ("thermostat T" if k == 0 else None)))
        ok = np.isfinite(y)
        if ok.any() and scale > 0:
            top = T + scale * np.where(ok, y, 0.0)
            lab = label if label is not None else ("particle densities" if Ts.size == 1 else f"T = {T:.4g}")
            ax.fill_between(centres, T, top, where=ok, color=colours[k], alpha=0.55, lw=0)
            ax.plot(centres[ok], top[ok], "-", color=colours[k], lw=1.0, label=lab)
        if 0 < T < Tc:
            try:
                c = coexistence(float(T))
                ax.plot([c.rho_gas, c.rho_liquid], [T, T], "o", color="k", ms=4, zorder=5,
                        label="exact coexistence densities" if k == 0 else None)
            except (ValueError, RuntimeError):
                pass
    if density_floor is not None and np.isfinite(density_floor):
        ax.axvline(float(density_floor), color="k", ls=":", lw=1.0,
                   label=r"density floor $m W(0,h)$")
    ax.set_xlim(0.0, 1.0 / b)
    ax.set_ylim(*T_range)
    ax.set_xlabel(F.LABELS["density"], fontsize=F.FONT_SIZE)
    ax.set_ylabel(F.LABELS["temperature"], fontsize=F.FONT_SIZE)
    ax.set_title(title if title is not None else "Particle densities on the phase diagram",
                 fontsize=F.FONT_SIZE)
    F._legend(ax, loc="best", framealpha=0.85)
    if own:
        fig.tight_layout()
    return F.save(fig, path, dpi=dpi)


def combined_frame(field, box, hist, centres, temperature, path=None, *, time=None,
                   density_floor=None, vmax: float | None = None, mean_temperature=None,
                   T_range=None, height=None, cmap: str = "viridis", dpi: int = 100):
    """One frame as the paper's figure 4: the particle-density distribution over the phase
    diagram (left) and the density field (right); returns the Figure."""
    box = np.asarray(box, dtype=float).reshape(-1)
    aspect = box[1] / box[0]
    field_w = 6.0
    fig_h = float(np.clip(field_w * aspect + 1.3, 4.2, 8.0))
    fig = F.new_figure(figsize=(4.8 + field_w + 1.0, fig_h), layout="constrained")
    left, right = fig.subplots(1, 2, width_ratios=[4.8, field_w + 1.0])
    sub = f"thermostat T = {float(temperature):.4g}"
    if mean_temperature is not None and np.isfinite(mean_temperature):
        sub += f", mean $T_i$ = {float(mean_temperature):.4g}"
    histogram_on_phase_diagram(hist, centres, temperature, None, density_floor=density_floor,
                               ax=left, title=sub, T_range=T_range, height=height)
    vmax = 1.0 / _default_b() if vmax is None else vmax
    _field_axes(right, field, box, 0.0, vmax, cmap, _time_title(None, time))
    return F.save(fig, path, dpi=dpi)


# ----------------------------------------------------------------------------------------
# the frame recorder and the animation
# ----------------------------------------------------------------------------------------

class FrameRecorder:
    """Observer for `warpvdw.scenes.runner.run_scene` that pictures one replica as the run goes.

    At every ``every``-th sample it renders the replica's density field on the batch's device,
    counts the replica's per-particle density histogram (bins of ``params.histogram_bins`` over
    [0, 1/b)) and writes ``out_dir/frame_0000.png``, ``frame_0001.png``, ... (field and
    histogram-over-phase-diagram side by side, `combined_frame`; ``combined=False`` writes the
    field alone, `density_image`). ``finish`` adds no dataset variables (returns {}).

    Attributes after a run: ``paths`` (written frames), ``times``, ``histograms`` ((B,) each),
    ``temperatures`` (thermostat targets), ``mean_temperatures``, ``centres`` (bin centres),
    ``last_field`` ((ny, nx)), ``box``, ``density_floor``.
    """

    def __init__(self, out_dir, params, every: int = 1, replica: int = 0,
                 resolution=DEFAULT_RESOLUTION, *, combined: bool = True, dpi: int = 100,
                 cmap: str = "viridis"):
        if int(every) < 1:
            raise ValueError(f"every: got {every!r}; allowed: >= 1")
        if int(replica) < 0:
            raise ValueError(f"replica: got {replica!r}; allowed: >= 0")
        self.out_dir = Path(out_dir)
        self.params = params
        self.every = int(every)
        self.replica = int(replica)
        self.resolution = resolution
        self.combined = combined
        self.dpi = dpi
        self.cmap = cmap
        physics = params.physics()
        self.b = physics.b
        self.density_floor = physics.density_floor(params.mass)

        self.edges = histogram_edges(params.histogram_bins, 1.0 / physics.b)
        self.centres = 0.5 * (self.edges[1:] + self.edges[:-1])
        self.paths: list[Path] = []
        self.times: list[float] = []
        self.histograms: list[np.ndarray] = []
        self.temperatures: list[float] = []
        self.mean_temperatures: list[float] = []
        self.last_field: np.ndarray | None = None
        self.box: np.ndarray | None = None
        self._renderer: DensityRenderer | None = None
        self.finished = False

    def sample(self, batch, index: int, time: float) -> None:
        if index % self.every:
            return
        if self.replica >= batch.n_replicas:
            raise ValueError(f"FrameRecorder replica {self.replica}: the batch has "
                             f"{batch.n_replicas} replica(s)")

        if self._renderer is None:
            self._renderer = DensityRenderer.for_batch(batch, self.resolution)
            self.box = np.asarray(batch.box, dtype=float)
        r = self.replica
        field = render_batch_density(batch, r, renderer=self._renderer)
        hist = device_density_histogram(batch.rho, batch.replica, batch.n_replicas, self.edges)[r]
        T_i, m_i = batch.particle_array(batch.temperature)[r], batch.particle_array(batch.mass)[r]
        mean_T = float(np.sum(m_i * T_i) / np.sum(m_i))
        T = float(batch.target_temperature[r])
        self.out_dir.mkdir(parents=True, exist_ok=True)
        path = self.out_dir / f"frame_{len(self.paths):04d}.png"
        if self.combined:
            fig = combined_frame(field, self.box, hist, self.centres, T, path, time=time,
                                 density_floor=self.density_floor, vmax=1.0 / self.b,
                                 mean_temperature=mean_T, T_range=self._T_range(T),
                                 cmap=self.cmap, dpi=self.dpi)
        else:
            fig = density_image(field, self.box, path, vmax=1.0 / self.b, time=time,
                                cmap=self.cmap, dpi=self.dpi)
        fig.clear()
        self.paths.append(path)
        self.times.append(float(time))
        self.histograms.append(hist)
        self.temperatures.append(T)
        self.mean_temperatures.append(mean_T)
        self.last_field = field

    def _T_range(self, T: float):
        """A y range fixed for the whole run (frames of one animation share their axes)."""
        Tc = critical_point()[0]
        lo = max(0.0, min(T, self.params.temperature) - 0.12 * Tc)
        return lo, max(1.08 * Tc, T + 0.3 * Tc * 1.08)

    def finish(self, batch=None) -> dict:
        self.finished = True
        return {}


def make_animation(paths, out_path, duration_ms: int = 200, loop: int = 0) -> Path:
    """Animated GIF of the image files ``paths`` (in order) with Pillow; returns ``out_path``.

    Frames of another size are resized to the first one's. Pillow folds consecutive identical
    frames into one (frames of a run differ at least in their time stamp). MP4 (``.mp4``) needs
    ``imageio`` with ``imageio-ffmpeg``, which warpvdw does not depend on.
    """
    from PIL import Image

    paths = [Path(p) for p in paths]
    if not paths:
        raise ValueError("make_animation: no frames")
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    frames = []
    for p in paths:
        with Image.open(p) as im:
            frames.append(im.convert("RGB"))
    size = frames[0].size
    frames = [f if f.size == size else f.resize(size) for f in frames]
    if out_path.suffix.lower() == ".mp4":
        try:
            import imageio.v2 as imageio
        except ImportError as exc:
            raise RuntimeError("MP4 output needs imageio and imageio-ffmpeg; write a .gif") from exc
        with imageio.get_writer(out_path, fps=1000.0 / duration_ms) as w:
            for f in frames:
                w.append_data(np.asarray(f))
        return out_path
    palette = [f.quantize(colors=255, method=Image.Quantize.MEDIANCUT) for f in frames]
    palette[0].save(out_path, save_all=True, append_images=palette[1:], duration=int(duration_ms),
                    loop=int(loop), disposal=1)
    return out_path


# ----------------------------------------------------------------------------------------
# a scene's final pictures
# ----------------------------------------------------------------------------------------

def render_scene_outputs(ds, out_dir, recorder: FrameRecorder | None = None) -> list[Path]:
    """Final pictures of a scene run (``warpvdw scene NAME --render``); returns the paths.

    - ``NAME_density.png``: the recorder's last density field (`density_image`) and
      ``NAME_final_frame.png``: a copy of its last frame;
    - ``NAME_phase_histogram.png`` (``..._M<M>.png`` per M if there are several):
      ``ds["density_histogram"]`` averaged over replicas (unstable replicas, NaN, left out), one
      curve per temperature of ``ds``, over the phase diagram;
    - ``NAME.gif``: the animation of the recorder's frames.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    name = str(ds.attrs.get("scene", "scene"))
    written: list[Path] = []
    if recorder is not None and recorder.paths:
        if recorder.last_field is not None:
            p = out_dir / f"{name}_density.png"
            fig = density_image(recorder.last_field, recorder.box, p, vmax=1.0 / recorder.b,
                                time=recorder.times[-1],
                                title=f"{name}: smooth-particle mass density (replica "
                                      f"{recorder.replica})")
            fig.clear()
            written.append(p)
        p = out_dir / f"{name}_final_frame.png"
        shutil.copyfile(recorder.paths[-1], p)
        written.append(p)

    if "density_histogram" in ds:
        h = ds["density_histogram"]
        if "replica" in h.dims:
            h = h.mean("replica", skipna=True)
        if "M" not in h.dims:
            h = h.expand_dims(M=[np.nan])
        floor = float(ds["density_floor"]) if "density_floor" in ds else None
        Ts = np.asarray(h["temperature"].values, float)
        centres = np.asarray(h["density_bin"].values, float)
        Ms = h["M"].values
        for k, M in enumerate(Ms):
            suffix = "" if len(Ms) == 1 else f"_M{float(M):g}"
            p = out_dir / f"{name}_phase_histogram{suffix}.png"
            vals = np.asarray(h.isel(M=k).transpose("temperature", "density_bin").values, float)
            mlab = "" if not np.isfinite(float(M)) else f", M = {float(M):g}"
            fig = histogram_on_phase_diagram(
                vals, centres, Ts, p, density_floor=floor,
                title=f"{name}: replica-mean particle densities{mlab}")
            fig.clear()
            written.append(p)

    if recorder is not None and recorder.paths:
        p = make_animation(recorder.paths, out_dir / f"{name}.gif")
        written.append(p)
    return written
