"""The counter-based normals (kinrel._numba.rng): ziggurat tables, distribution, independence, determinism.

References are independent of the sampler: the tables against the closed form of the layer
area (scipy.special.erfc), the draws against scipy.stats.norm (Kolmogorov-Smirnov, Anderson-
Darling with its asymptotic law for a fully specified F (Marsaglia & Marsaglia 2004, checked
against Stephens' critical values), a chi-square over equiprobable bins, exact tail
probabilities with binomial tests, the sample moments' standard errors), correlations
against their N(0, 1/n) law with a Bonferroni bound, and the stream's definition
(mix64 of the counter, layer from the low bits, abscissa from the top 52) re-implemented in
NumPy. Negative controls show that each check detects the fault it is meant for.
"""
import math

import numba
import numpy as np
import pytest
from scipy import special, stats

from kinrel._numba import rng as RNG

N_ROWS = 1 << 17  # x 24 columns: 3.1 million draws
K = 24


def _normals(seed, n=N_ROWS, k=K, start=0):
    key, _ = RNG.seed_key(seed)
    Z = np.empty((n, k))
    RNG.normals_block(np.uint64(key), np.int64(start), Z, RNG.ZIG_X, RNG.ZIG_R)
    return Z


@pytest.fixture(scope="module")
def draws():
    return _normals(2024)


def _ad_inf(a2):
    """P(A^2 <= a2) for large n, F fully specified (Marsaglia & Marsaglia 2004, |error| < 2e-6)."""
    z = a2
    if z < 2.0:
        return math.exp(-1.2337141 / z) / math.sqrt(z) * (
            2.00012 + (0.247105 - (0.0649821 - (0.0347962 - (0.011672 - 0.00168691 * z) * z) * z) * z) * z)
    return math.exp(-math.exp(1.0776 - (2.30695 - (0.43424 - (0.082433 - (0.008056 - 0.0003146 * z) * z) * z) * z) * z))


def _anderson_darling(z):
    """A^2 of the sample z against the standard normal (known parameters)."""
    x = np.sort(z)
    n = x.size
    i = np.arange(1, n + 1)
    return -n - np.mean((2 * i - 1) * (special.log_ndtr(x) + special.log_ndtr(-x[::-1])))


def _bin_chi2_pvalue(z, nbins=2000):
    """Chi-square p-value of z's counts in nbins bins equiprobable under N(0, 1)."""
    edges = stats.norm.ppf(np.linspace(0, 1, nbins + 1)[1:-1])
    counts = np.bincount(np.searchsorted(edges, z), minlength=nbins)
    return stats.chisquare(counts).pvalue


# ----------------------------------------------------------------------------- tables
def test_ziggurat_layers_have_the_closed_form_area():
    X, C, R = RNG.ZIG_X, RNG.ZIG_LAYERS, RNG.ZIG_TAIL
    assert C & (C - 1) == 0 and X.shape == (C + 1,) and RNG.ZIG_R.shape == (C,)
    f = stats.norm.pdf(X) * math.sqrt(2 * math.pi)
    V = R * math.exp(-0.5 * R * R) + math.sqrt(math.pi / 2) * special.erfc(R / math.sqrt(2))
    assert X[1] == R and X[C] == 0.0 and np.all(np.diff(X) < 0)
    assert X[0] * math.exp(-0.5 * R * R) == pytest.approx(V, rel=1e-14)  # base strip + tail
    areas = X[1:C] * (f[2:] - f[1:C])  # layers 1..C-1, the top one closing at f = 1
    assert np.allclose(areas, V, rtol=1e-10, atol=0)
    assert np.allclose(RNG.ZIG_R, X[1:] / X[:-1], rtol=0, atol=0)
    assert np.allclose(RNG.ZIG_F, f, rtol=1e-15, atol=0)
    # the fast path accepts the mean of the ratios: 1 - 0.43 % with 1024 layers
    assert 1 - RNG.ZIG_R.mean() < 0.005


# ----------------------------------------------------------------------------- distribution
def test_anderson_darling_formula_matches_stephens_critical_values():
    for a2, p in ((1.933, 0.90), (2.492, 0.95), (3.070, 0.975), (3.857, 0.99)):
        assert abs(_ad_inf(a2) - p) < 1e-3


def test_normals_follow_the_standard_normal(draws):
    z = draws.ravel()
    n = z.size
    assert stats.kstest(z, "norm").pvalue > 1e-3
    assert 1 - _ad_inf(_anderson_darling(z)) > 1e-3
    assert _bin_chi2_pvalue(z) > 1e-3
    # moments against their standard errors (normal: var(mean) = 1/n, var(s^2) = 2/n, skew 6/n, kurtosis 24/n)
    assert abs(z.mean()) < 4.5 / math.sqrt(n)
    assert abs(z.var() - 1) < 4.5 * math.sqrt(2 / n)
    assert abs(stats.skew(z)) < 4.5 * math.sqrt(6 / n)
    assert abs(stats.kurtosis(z)) < 4.5 * math.sqrt(24 / n)


@pytest.mark.parametrize("t", [1.0, 2.5, 3.442619855899, RNG.ZIG_TAIL, 4.5])
def test_tail_frequencies_match_the_exact_normal_tail(draws, t):
    """Beyond the old (128-layer) and the present base edge R, and further out."""
    z = draws.ravel()
    for tail in (z > t, z < -t):
        k = int(np.count_nonzero(tail))
        assert stats.binomtest(k, z.size, stats.norm.sf(t)).pvalue > 1e-3


@pytest.mark.slow
def test_far_tails_on_24_million_draws():
    z = _normals(7, n=1_000_000).ravel()
    for t in (4.0, 4.5, 5.0):
        k = int(np.count_nonzero(np.abs(z) > t))
        assert stats.binomtest(k, z.size, 2 * stats.norm.sf(t)).pvalue > 1e-3
    assert _bin_chi2_pvalue(z, nbins=20_000) > 1e-3
    assert stats.kstest(z[:5_000_000], "norm").pvalue > 1e-3


def test_checks_detect_a_wrong_sampler(draws):
    """Negative controls: the checks above reject what a broken ziggurat would give."""
    z = draws.ravel()
    # no tail: values beyond R clipped to R
    R = RNG.ZIG_TAIL
    clipped = np.clip(z, -R, R)
    k = int(np.count_nonzero(np.abs(clipped) > 4.1))
    assert stats.binomtest(k, z.size, 2 * stats.norm.sf(4.1)).pvalue < 1e-6
    # no wedge or tail test: every draw's candidate u X[i] accepted (its base layer ends at X[0] = 4.27)
    u, layer = _candidates(RNG.seed_key(2024)[0], np.arange(N_ROWS), K)
    k = int(np.count_nonzero(np.abs(u * RNG.ZIG_X[layer]) > 4.5))
    assert stats.binomtest(k, z.size, 2 * stats.norm.sf(4.5)).pvalue < 1e-6
    # a 0.5 % scale error
    assert abs((1.005 * z).var() - 1) > 4.5 * math.sqrt(2 / z.size)


# ----------------------------------------------------------------------------- independence
def test_components_and_samples_are_uncorrelated(draws):
    n, k = draws.shape
    # 24 x 24 correlation ~ identity: off-diagonals ~ N(0, 1/n), Bonferroni over the pairs at 1e-3
    pairs = k * (k - 1) // 2
    bound = stats.norm.isf(1e-3 / (2 * pairs)) / math.sqrt(n)
    off = np.corrcoef(draws, rowvar=False)[np.triu_indices(k, 1)]
    assert np.max(np.abs(off)) < bound
    # nor in magnitude (a rejection consumes extra draws of the stream: it must not couple neighbours)
    sq = np.corrcoef(draws**2, rowvar=False)[np.triu_indices(k, 1)]
    assert np.max(np.abs(sq)) < bound
    # neighbouring samples (lanes of one group, and across groups)
    lag = np.array([np.corrcoef(draws[:-1, j], draws[1:, j])[0, 1] for j in range(k)])
    assert np.max(np.abs(lag)) < stats.norm.isf(1e-3 / (2 * k)) / math.sqrt(n)
    # negative control: a 2 % correlation between two columns is caught
    mixed = draws.copy()
    mixed[:, 1] = 0.98 * draws[:, 1] + math.sqrt(1 - 0.98**2) * draws[:, 0]
    assert abs(np.corrcoef(mixed[:, 0], mixed[:, 1])[0, 1]) > bound


# ----------------------------------------------------------------------------- the stream's definition
_U64 = np.uint64


def _mix64(z):
    z = (z ^ (z >> _U64(30))) * _U64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> _U64(27))) * _U64(0x94D049BB133111EB)
    return z ^ (z >> _U64(31))


def _candidates(key, rows, k):
    """(u, layer) of the first k draws of each row's stream: mix64(state + n GOLDEN), n = 1..k."""
    with np.errstate(over="ignore"):
        g = _U64(0x9E3779B97F4A7C15)
        state = _mix64(_U64(key) + rows.astype(np.uint64) * g)
        bits = _mix64(state[:, None] + np.arange(1, k + 1, dtype=np.uint64)[None, :] * g)
    # the top 52 bits as the mantissa of a double in [2, 4), minus 3: written here as an integer
    # times 2^-51 (exact), not as the kernel's bit cast
    u = (bits >> _U64(12)).astype(np.float64) * 2.0**-51 - 1.0
    return u, (bits & _U64(RNG.ZIG_LAYERS - 1)).astype(np.int64)


def test_fast_path_values_follow_the_stream_definition(draws):
    """Before a sample's first rejection its normals are u X[layer] of consecutive counters."""
    u, layer = _candidates(RNG.seed_key(2024)[0], np.arange(N_ROWS), K)
    accepted = np.abs(u) < RNG.ZIG_R[layer]
    clean = np.cumprod(accepted, axis=1).astype(bool)  # no rejection so far in the row
    assert clean.mean() > 0.85
    assert np.array_equal(draws[clean], (u * RNG.ZIG_X[layer])[clean])
    # a candidate the fast path rejects is returned as is when the wedge test accepts it: in
    # layer i >= 1 with probability (area under f in the wedge) / (the wedge's rectangle),
    # from Phi; never in the base layer (the tail is drawn instead)
    X = RNG.ZIG_X
    f = np.exp(-0.5 * X * X)
    width = X[1:-1] - X[2:]
    under = math.sqrt(2 * math.pi) * (special.ndtr(X[1:-1]) - special.ndtr(X[2:])) - width * f[1:-1]
    acc = np.concatenate([[0.0], under / (width * (f[2:] - f[1:-1]))])
    w = 1 - RNG.ZIG_R  # P(fast-path rejection | layer)
    expected = float(np.sum(w * acc) / np.sum(w))
    rows = np.flatnonzero(~accepted.all(axis=1))
    first = accepted.argmin(axis=1)[rows]
    same = draws[rows, first] == (u * RNG.ZIG_X[layer])[rows, first]
    assert rows.size > 10_000 and 0.3 < expected < 0.9
    assert stats.binomtest(int(np.count_nonzero(same)), rows.size, expected).pvalue > 1e-3
    assert not np.any(same[layer[rows, first] == 0])


@numba.njit
def _sequential(key, start, out):
    for r in range(out.shape[0]):
        s = RNG.stream_state(key, start + r)
        for j in range(out.shape[1]):
            s, out[r, j] = RNG.std_normal(s, RNG.ZIG_X, RNG.ZIG_R)


def test_lanes_equal_the_one_sample_sequence_for_any_chunking_and_threads():
    key = np.uint64(RNG.seed_key(99)[0])
    n, k = 5000, 7
    seq = np.empty((n, k))
    _sequential(key, np.int64(0), seq)
    whole = np.empty((n, k))
    RNG.normals_block(key, np.int64(0), whole, RNG.ZIG_X, RNG.ZIG_R)
    assert np.array_equal(whole, seq)
    parts = []
    for a, b in ((0, 37), (37, 1000), (1000, 1001), (1001, n)):  # splits off the 64-row groups
        Zp = np.empty((b - a, k))
        RNG.normals_block(key, np.int64(a), Zp, RNG.ZIG_X, RNG.ZIG_R)
        parts.append(Zp)
    assert np.array_equal(np.vstack(parts), seq)
    nt = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = np.empty((n, k))
        RNG.normals_block(key, np.int64(0), one, RNG.ZIG_X, RNG.ZIG_R)
    finally:
        numba.set_num_threads(nt)
    assert np.array_equal(one, seq)
    # lane groups of other widths (words of 64 lanes and a partial word)
    for L in (1, 64, 100, 128):
        S = np.empty(L, dtype=np.uint64)
        Z = np.empty((k, L))
        RNG.normals_lanes(key, np.int64(300), S, Z)
        assert np.array_equal(Z.T, seq[300:300 + L])
