"""Counter-based random numbers for Numba kernels (thread- and chunk-invariant streams).

* The uniforms of sample ``i`` are ``mix64(state_i + n*GOLDEN)`` with
  ``state_i = mix64(key + i*GOLDEN)`` (SplitMix64 finaliser), so a sample's random numbers
  depend only on (seed, i), never on chunking or thread count.
* :func:`std_normal` — Marsaglia-Tsang/Doornik ZIGNOR ziggurat (1024 layers) on that stream:
  the rectangle index uses the low 10 bits and the abscissa the top 52 bits of one draw
  (as the mantissa of a double in [2, 4), minus 3: integer operations and a bit cast, which
  vectorise on any x86-64, where an int64-to-double conversion has no vector instruction
  before AVX-512);
  :func:`normals_lanes` draws the same sequence for many samples at once (vectorised).
* :func:`seed_key` — the 64-bit stream key of a user's seed.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np
from llvmlite import ir
from numba.core import types
from numba.cpython.unsafe.numbers import trailing_zeros
from numba.extending import intrinsic

from kinrel._core.validation import KinrelError
from kinrel._numba.threads import run_ranges

GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_S12 = np.uint64(12)
_TWO53 = 1.0 / 9007199254740992.0
_EXP2 = np.uint64(0x4000000000000000)  # the sign and exponent bits of a double in [2, 4)


# ----------------------------------------------------------------------------- RNG
@nb.njit(cache=True, inline="always")
def mix64(z):
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@nb.njit(cache=True, inline="always")
def stream_state(key, i):
    """Initial state of sample (or direction) ``i``'s stream."""
    return mix64(key + np.uint64(i) * GOLDEN)


@nb.njit(cache=True, inline="always")
def next_u64(state):
    """(new state, 64 random bits)."""
    state = state + GOLDEN
    return state, mix64(state)


@nb.njit(cache=True, inline="always")
def u64_to_unit(x):
    """Uniform in (0, 1]: (top 53 bits + 1) * 2^-53."""
    return ((x >> _S11) + np.uint64(1)) * _TWO53


@intrinsic
def _bits_to_float(typingctx, x):
    """The double whose IEEE-754 bits are the uint64 ``x`` (a bit cast, no conversion)."""
    if x != types.uint64:
        return None

    def codegen(context, builder, sig, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(types.uint64), codegen


# ----------------------------------------------------------------------------- ziggurat
ZIG_LAYERS = 1024  # a power of two: the layer is the low log2(ZIG_LAYERS) bits of a draw
# the base layer's right edge r: the root, in double precision, of "the 1024 layers of area
# V(r) = r f(r) + int_r^inf f close at the top" (f(x) = exp(-x^2/2)); tests/test_rng.py
# checks the closure and the equal areas from math.erfc
ZIG_TAIL = 4.038849846109504
_MASK = np.uint64(ZIG_LAYERS - 1)


def _zig_tables(C=ZIG_LAYERS, R=ZIG_TAIL):
    """(X, ratio, f(X)) of the ZIGNOR ziggurat with C layers of area V and base edge R.

    Layer i (0 < i < C) is the rectangle [0, X[i]] x [f(X[i]), f(X[i+1])]; layer 0 is
    [0, X[0]] x [0, f(R)] with X[0] = V / f(R), whose part beyond R stands for the tail;
    X[1] = R and X[C] = 0. ``ratio[i] = X[i+1] / X[i]`` is the fast path's bound and
    ``f(X[i])`` the wedge test's (one exp per wedge instead of two)."""
    X = np.zeros(C + 1)
    f = math.exp(-0.5 * R * R)
    V = R * f + math.sqrt(0.5 * math.pi) * math.erfc(R / math.sqrt(2.0))
    X[0] = V / f
    X[1] = R
    X[C] = 0.0
    for i in range(2, C):
        X[i] = math.sqrt(-2.0 * math.log(V / X[i - 1] + f))
        f = math.exp(-0.5 * X[i] * X[i])
    return X, X[1:] / X[:-1], np.exp(-0.5 * X * X)


ZIG_X, ZIG_R, ZIG_F = _zig_tables()


@nb.njit(cache=True, inline="always")
def zig_candidate(bits):
    """(u, layer) of one 64-bit draw: u in [-1, 1) on the grid of 2^-51 from the top 52 bits (the
    mantissa of a double in [2, 4), exact minus 3), the layer from the low bits."""
    return _bits_to_float((bits >> _S12) | _EXP2) - 3.0, np.int64(bits & _MASK)


@nb.njit(cache=True, inline="always")
def zig_slow_inline(state, u, i):
    """The ziggurat's rare branches (wedges, tail), then the full loop, for draw ``(u, i)``
    rejected by the fast path: (new state, normal). Inlined into the lane kernels (a call
    there costs more than the branch itself); :func:`_zig_slow` is its out-of-line copy.

    The tables are the module's (frozen into the compiled code): passing arrays to a
    function that is not inlined makes Numba reference-count them on every call site
    execution of the hot loop, which cost ~20 ns per normal.
    """
    zx = ZIG_X
    zr = ZIG_R
    zf = ZIG_F
    while True:
        if abs(u) < zr[i]:
            return state, u * zx[i]
        if i == 0:
            # tail beyond R (Marsaglia)
            while True:
                state, b1 = next_u64(state)
                state, b2 = next_u64(state)
                x = math.log(u64_to_unit(b1)) / ZIG_TAIL
                y = math.log(u64_to_unit(b2))
                if -2.0 * y >= x * x:
                    break
            return state, (x - ZIG_TAIL) if u < 0.0 else (ZIG_TAIL - x)
        # wedge: y uniform on [f(X[i]), f(X[i+1])], accepted below f(x)
        x = u * zx[i]
        state, b3 = next_u64(state)
        if zf[i + 1] + ((b3 >> _S11) * _TWO53) * (zf[i] - zf[i + 1]) < math.exp(-0.5 * x * x):
            return state, x
        state, bits = next_u64(state)
        u, i = zig_candidate(bits)


@nb.njit(cache=True)
def _zig_slow(state, u, i):
    """:func:`zig_slow_inline` out of line (the one-sample :func:`std_normal`)."""
    return zig_slow_inline(state, u, i)


@nb.njit(cache=True, inline="always")
def std_normal(state, zx, zr):
    """(new state, one standard normal) by the ZIGNOR ziggurat on the counter stream.

    One 64-bit draw: the top 52 bits give the abscissa, the low 10 bits the layer; the
    fast path (about 99.6 % of draws) is inlined, wedges and tail are in :func:`_zig_slow` (which
    uses the module tables; ``zx``/``zr`` must be ``ZIG_X``/``ZIG_R``).
    """
    state, bits = next_u64(state)
    u, i = zig_candidate(bits)
    if abs(u) < zr[i]:
        return state, u * zx[i]
    return _zig_slow(state, u, i)


@nb.njit(cache=True)
def normals_lanes(key, i0, S, Z):
    """Z[j, l] = normal j of sample i0 + l on its counter stream: the std_normal sequence of
    stream_state(key, i0 + l), for the Z.shape[1] lanes at once (S: (lanes,) uint64 scratch).

    Per normal, two branch-free passes over the lanes: the 64-bit draws, their abscissae and
    layers (integer operations that LLVM vectorises on any x86-64), then the fast path's value
    and its acceptance test from the two tables (kept apart, so that the first pass stays
    vectorised where gathers are emulated by one load per lane, as on AMD Zen); the second
    sets one bit per lane whose draw the fast path rejects (about
    0.43 % with 1024 layers); only those lanes then take the slow path on their own stream,
    in lane order, exactly what std_normal does sample by sample. Lanes go by words of 64.
    """
    zx = ZIG_X
    zr = ZIG_R
    k, L = Z.shape
    for l in range(L):
        S[l] = stream_state(key, i0 + l)
    layer = np.empty(64, dtype=np.int64)
    for j in range(k):
        for w0 in range(0, L, 64):
            o = np.uint64(w0)  # unsigned lane indices: no negative-index wraparound, so the passes vectorise
            nw = min(64, L - w0)
            for l in range(nw):  # integer work only (no table): vectorises on any x86-64
                q = o + np.uint64(l)
                st = S[q] + GOLDEN
                S[q] = st
                u, ii = zig_candidate(mix64(st))
                Z[j, q] = u
                layer[l] = ii
            m = np.uint64(0)
            for l in range(nw):  # the table lookups (gathers, or one load per lane where gathers are slow)
                q = o + np.uint64(l)
                u = Z[j, q]
                ii = layer[l]
                Z[j, q] = u * zx[ii]
                m |= np.uint64(not abs(u) < zr[ii]) << np.uint64(l)
            while m != np.uint64(0):
                l = w0 + np.int64(trailing_zeros(m))
                m &= m - np.uint64(1)
                u, ii = zig_candidate(mix64(S[l]))
                st, z = zig_slow_inline(S[l], u, ii)
                S[l] = st
                Z[j, l] = z


def normals_block(key, start, out, zx, zr) -> None:
    """Fill ``out`` (n, k) with the standard normals of samples start..start+n-1: row r is
    std_normal's sequence on stream_state(key, start + r), drawn 64 rows at a time by
    :func:`normals_lanes` (``zx``/``zr`` must be ``ZIG_X``/``ZIG_R``); groups of 64 rows
    on threads (:func:`normals_groups`, :func:`kinrel._numba.threads.run_ranges`)."""
    run_ranges(normals_groups, (out.shape[0] + 63) // 64, key, start, out, zx, zr)


@nb.njit(cache=True, nogil=True, error_model="numpy")
def normals_groups(g0, g1, key, start, out, zx, zr):
    """Groups g0 .. g1 - 1 of 64 rows of :func:`normals_block`."""
    n, k = out.shape
    for g in range(g0, g1):
        S = np.empty(64, dtype=np.uint64)
        Z = np.empty((k, 64))
        r0 = g * 64
        normals_lanes(key, start + r0, S, Z)
        for r in range(min(64, n - r0)):
            for j in range(k):
                out[r0 + r, j] = Z[j, r]


def seed_key(seed) -> tuple[np.uint64, int | None]:
    """A 64-bit stream key from a seed (int, SeedSequence or None -> fresh entropy)."""
    if isinstance(seed, np.random.SeedSequence):
        ss = seed
    else:
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))):
            raise KinrelError(f"seed: expected an integer or None, got {seed!r}")
        if seed is not None and int(seed) < 0:
            raise KinrelError(f"seed: expected an integer >= 0, got {seed}")
        ss = np.random.SeedSequence(None if seed is None else int(seed))
    key = ss.generate_state(1, dtype=np.uint64)[0]
    return np.uint64(key), ss.entropy
