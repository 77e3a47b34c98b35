"""warpvdw.timeseries: autocorrelation time, error of a time mean, the drift test."""

import math

import numpy as np
import pytest

from warpvdw.timeseries import (MIN_WINDOW_SAMPLES, averaging_window_start, integrated_time,
                                standard_error, stationarity)


def ar1(rng, n, phi, burn=200):
    """AR(1) series x_t = phi x_{t-1} + e_t: integrated time (1 + phi) / (1 - phi)."""
    e = rng.standard_normal(n + burn)
    x = np.zeros(n + burn)
    for t in range(1, n + burn):
        x[t] = phi * x[t - 1] + e[t]
    return x[burn:]


def test_integrated_time_of_white_noise_and_ar1():
    rng = np.random.default_rng(0)
    assert integrated_time(rng.standard_normal(20000)) == pytest.approx(1.0, abs=0.1)
    for phi in (0.5, 0.8):
        exact = (1 + phi) / (1 - phi)
        taus = [integrated_time(ar1(rng, 20000, phi)) for _ in range(4)]
        assert np.mean(taus) == pytest.approx(exact, rel=0.1)


def test_standard_error_matches_the_spread_of_means():
    """The autocorrelation-corrected error of a mean equals the actual scatter of means of
    independent correlated series (AR(1), phi = 0.7: tau = 5.7), where the naive
    sqrt(var / n) is 2.4x too small."""
    rng = np.random.default_rng(1)
    series = [ar1(rng, 400, 0.7) for _ in range(300)]
    scatter = np.std([s.mean() for s in series], ddof=1)
    est = np.median([standard_error(s) for s in series])
    naive = np.median([s.std(ddof=1) / math.sqrt(len(s)) for s in series])
    assert est == pytest.approx(scatter, rel=0.2)
    assert naive < 0.6 * scatter


def test_stationary_noise_is_rarely_flagged_and_a_drift_is_caught():
    rng = np.random.default_rng(2)
    flagged = sum(not stationarity(rng.standard_normal(21)).stationary for _ in range(1000))
    assert flagged < 15                     # nominal 0.27 %
    # a drift of 10 noise standard deviations over the window: always caught, with its size
    caught = [stationarity(np.linspace(0, 10.0, 21) + rng.standard_normal(21)) for _ in range(50)]
    assert all(not s.stationary for s in caught)
    assert all(s.drift > 3.0 and "drifts by" in s.reason for s in caught)
    # the mean and its error are those of the window
    s = stationarity(np.full(30, 1.25))
    assert s.stationary and s.mean == 1.25 and s.error < 1e-12


def test_short_or_empty_window_is_not_stationary_and_says_why():
    s = stationarity([1.0, 1.1, np.nan, 0.9])
    assert not s.stationary and s.n == 3
    assert f"need >= {MIN_WINDOW_SAMPLES}" in s.reason
    assert not stationarity([]).stationary


def test_averaging_window_is_the_second_half():
    assert averaging_window_start(41) == 20 and averaging_window_start(2) == 1
