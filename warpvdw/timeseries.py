"""Statistics of a correlated time series: autocorrelation time, the error of a time mean, drift.

The coexistence verdicts (`warpvdw.scenes.coexistence`) ask two questions of the estimator's time
series over the averaging window: is it stationary (no drift beyond its error), and what is
the error of its mean. Both need the integrated autocorrelation time

    tau = 1 + 2 sum_{t=1}^{W} rho(t),

with rho(t) the normalised autocorrelation function and W the first lag with W >= c tau(W)
(Sokal's automatic window, c = 5; Sokal 1997, "Monte Carlo methods in statistical mechanics",
section 3; the estimator of emcee's ``autocorr.integrated_time``). The standard error of the
mean of n samples is then sqrt(var tau / n): the same as the error of block averages over
blocks longer than the autocorrelation time (Flyvbjerg and Petersen 1989).

Why not pymbar's ``timeseries``: its estimator is the same sum (g = tau here), but it forces
at least three lags (``mintime=3``), so a white-noise series of 40 samples reads g = 2, and it
prints banners at import; the averaging windows here hold tens of samples, where the
automatic window is the better-behaved choice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.stats import t as student_t

#: Sokal's window constant: sum the autocorrelation up to the first lag W >= c tau(W).
SOKAL_WINDOW = 5.0

#: A drift counts when the two halves of the window differ by more than the two-sided
#: 3-sigma Gaussian tail (0.27 %) allows: Student's t for the window's independent samples.
DRIFT_SIGMA = 3.0

#: Fewest samples in a window for the tests to mean anything.
MIN_WINDOW_SAMPLES = 8


def averaging_window_start(n_samples: int) -> int:
    """Index of the first sample of the averaging window: every time average of a run (density
    histogram, profiles, coexistence densities) is over the second half of its samples."""
    return int(n_samples) // 2


def autocorrelation(x) -> np.ndarray:
    """Normalised autocorrelation rho(t), t = 0 .. n-1, of a 1D series (FFT, biased estimator:
    each lag divided by n, which keeps the estimate positive semi-definite). All ones for a
    constant series would be meaningless, so a series with zero variance gives rho = [1, 0, ...]."""
    x = np.asarray(x, float)
    n = len(x)
    d = x - x.mean()
    var = float(np.dot(d, d)) / n if n else 0.0
    out = np.zeros(n)
    if n == 0:
        return out
    if not var > 0:
        out[0] = 1.0
        return out
    size = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(d, size)
    acf = np.fft.irfft(f * np.conj(f), size)[:n] / n
    return acf / acf[0]


def integrated_time(x, c: float = SOKAL_WINDOW) -> float:
    """Integrated autocorrelation time tau (in samples, >= 1) with Sokal's automatic window."""
    rho = autocorrelation(x)
    n = len(rho)
    if n < 2:
        return 1.0
    taus = 2.0 * np.cumsum(rho) - 1.0          # tau(W) = 1 + 2 sum_{t=1}^{W} rho(t)
    lags = np.arange(n)
    window = np.nonzero(lags >= c * taus)[0]
    W = int(window[0]) if len(window) else n - 1
    return float(max(1.0, taus[W]))


def standard_error(x, tau: float | None = None) -> float:
    """Standard error of the mean of a correlated series, sqrt(var tau / n) (var with ddof = 1).
    NaN for fewer than two samples."""
    x = np.asarray(x, float)
    n = len(x)
    if n < 2:
        return math.nan
    tau = integrated_time(x) if tau is None else tau
    return float(math.sqrt(np.var(x, ddof=1) * tau / n))


@dataclass(frozen=True)
class Stationarity:
    """Verdict on a window of samples.

    Attributes:
        mean: mean over the window.
        error: standard error of the mean (autocorrelation-corrected).
        tau: integrated autocorrelation time in samples.
        drift: mean of the second half minus mean of the first half.
        drift_error: standard error of ``drift``.
        n: samples in the window.
        stationary: False when |drift| exceeds the t-quantile of DRIFT_SIGMA times
            drift_error, or the window is too short.
        reason: empty when stationary, else why not.
    """

    mean: float
    error: float
    tau: float
    drift: float
    drift_error: float
    n: int
    stationary: bool
    reason: str


def stationarity(x, min_samples: int = MIN_WINDOW_SAMPLES, sigma: float = DRIFT_SIGMA) -> Stationarity:
    """Mean, error and a drift test of one window of an estimator's samples (NaNs dropped).

    The drift test compares the means of the two halves of the window: their difference must
    be within ``sigma`` standard errors. The noise behind both errors (variance and
    autocorrelation time) is measured on the residuals about a least-squares line through the
    window. A series that is constant to round-off is stationary."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    n = len(x)
    if n < min_samples:
        mean = float(x.mean()) if n else math.nan
        return Stationarity(mean, math.nan, math.nan, math.nan, math.nan, n, False,
                            f"{n} usable samples in the averaging window; need >= {min_samples}")
    # the noise (variance and autocorrelation time) is measured about a straight line, so that
    # a drift does not pass for slow fluctuations and hide itself in its own error bar
    t = np.arange(n)
    resid = x - np.polyval(np.polyfit(t, x, 1), t)
    tau = integrated_time(resid)
    var = float(np.sum(resid * resid) / (n - 2))
    mean = float(x.mean())
    err = math.sqrt(var * tau / n)
    a, b = x[: n // 2], x[n // 2:]
    drift = float(b.mean() - a.mean())
    drift_err = math.sqrt(var * tau * (1.0 / len(a) + 1.0 / len(b)))
    # few independent samples: Student's t with n / tau - 2 degrees of freedom at the same
    # two-sided tail probability as ``sigma`` for a Gaussian
    dof = max(n / tau - 2.0, 1.0)
    limit = float(student_t.ppf(1.0 - student_t.sf(sigma, np.inf), dof))
    if drift_err == 0.0:
        ok = drift == 0.0
    else:
        ok = abs(drift) <= limit * drift_err
    reason = "" if ok else (f"drifts by {drift:+.4g} between the halves of the averaging window "
                            f"({abs(drift) / drift_err if drift_err else math.inf:.1f} standard "
                            f"errors; allowed {limit:.2g} for {n / tau:.0f} independent samples)")
    return Stationarity(mean, err, tau, drift, drift_err, n, bool(ok), reason)
