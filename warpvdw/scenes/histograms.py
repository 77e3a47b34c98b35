"""Per-replica measurements: density histograms (on the device) and coexistence estimates.

The coexistence estimate reads the two peaks of a replica's normalised particle-density
histogram: the gas density is the lowest-density prominent peak, the liquid density the
highest-density one (parabolic refinement of the mode). With fewer than two prominent peaks,
or peaks closer than ``min_separation``, the replica is ``not_separated`` and both values are
NaN: a single peak is never reported as coexistence.
"""

import functools

import numpy as np
import warp as wp
from scipy.ndimage import gaussian_filter1d
from scipy.signal import find_peaks


@functools.lru_cache(maxsize=None)
def _histogram_kernel(scalar):
    @wp.kernel(enable_backward=False, module="unique")
    def histogram(values: wp.array(dtype=scalar), replica: wp.array(dtype=wp.int32),
                  lo: scalar, width: scalar, n_bins: int, counts: wp.array2d(dtype=wp.int32)):
        i = wp.tid()
        k = int(wp.floor((values[i] - lo) / width))
        if k >= 0 and k < n_bins:
            wp.atomic_add(counts, replica[i], k, 1)

    return histogram


def histogram_edges(n_bins: int, upper: float) -> np.ndarray:
    """(n_bins + 1,) equal-width density bin edges over [0, upper)."""
    return np.linspace(0.0, upper, n_bins + 1)


def device_density_histogram(values: wp.array, replica: wp.array, n_replicas: int,
                             edges: np.ndarray) -> np.ndarray:
    """Normalised histogram of per-particle values for each replica, counted on the device.

    Args:
        values: (R N,) per-particle densities on the device.
        replica: (R N,) replica index of each particle.
        edges: (B + 1,) equal-width bin edges.
    Returns:
        (R, B) float64 probability density: sum(hist * bin_width) = 1 over the particles that fall
        inside the edges.
    """
    n_bins = len(edges) - 1
    width = float(edges[1] - edges[0])
    scalar = values.dtype
    counts = wp.zeros((n_replicas, n_bins), dtype=wp.int32, device=values.device)
    wp.launch(_histogram_kernel(scalar), dim=values.shape[0],
              inputs=[values, replica, scalar(edges[0]), scalar(width), n_bins, counts],
              device=values.device)
    c = counts.numpy().astype(float)
    total = c.sum(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, c / (total * width), np.nan)


def coexistence_from_histogram(hist: np.ndarray, centres: np.ndarray, *, smoothing_bins: float = 1.0,
                               min_prominence: float = 0.03, min_separation: float = 0.2):
    """Gas and liquid densities from normalised histograms.

    Args:
        hist: (..., B) normalised histograms.
        centres: (B,) bin centres (density).
        smoothing_bins: Gaussian smoothing width in bins before peak finding.
        min_prominence: peak prominence relative to the histogram's maximum.
        min_separation: smallest density gap between the gas and liquid peaks.
    Returns:
        rho_gas, rho_liquid (...,) float64 (NaN where not separated) and separated (...,) bool.
    """
    hist = np.asarray(hist, dtype=float)
    flat = hist.reshape(-1, hist.shape[-1])
    gas = np.full(len(flat), np.nan)
    liquid = np.full(len(flat), np.nan)
    width = centres[1] - centres[0]
    for k, row in enumerate(flat):
        if not np.all(np.isfinite(row)) or row.max() <= 0:
            continue
        smooth = gaussian_filter1d(row, smoothing_bins, mode="constant") if smoothing_bins > 0 else row
        padded = np.concatenate([[0.0], smooth, [0.0]])
        peaks, _ = find_peaks(padded, prominence=min_prominence * smooth.max())
        peaks = peaks - 1
        if len(peaks) < 2:
            continue
        lo, hi = peaks[0], peaks[-1]
        if (hi - lo) * width < min_separation:
            continue
        gas[k] = _refine(smooth, lo, centres)
        liquid[k] = _refine(smooth, hi, centres)
    shape = hist.shape[:-1]
    separated = np.isfinite(gas) & np.isfinite(liquid)
    return gas.reshape(shape), liquid.reshape(shape), separated.reshape(shape)


def _refine(y: np.ndarray, k: int, centres: np.ndarray) -> float:
    """Parabolic interpolation of a peak at bin k."""
    if 0 < k < len(y) - 1:
        a, b, c = y[k - 1], y[k], y[k + 1]
        denom = a - 2 * b + c
        if denom < 0:
            shift = 0.5 * (a - c) / denom
            return float(centres[k] + np.clip(shift, -0.5, 0.5) * (centres[1] - centres[0]))
    return float(centres[k])
