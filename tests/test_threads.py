"""The serial-kernel thread runner (kinrel._numba.threads) and the Monte Carlo counts it runs.

References: a plain Python loop over the items (the runner must cover each item once, in
any split), and the counting kernel run as one range in the calling thread (the counts of
a split over threads must be those, bit for bit). The test processes run one Numba thread
(conftest), so the thread count is raised by patching ``numba.get_num_threads``.
"""
import numba
import numpy as np
import pytest

from kinrel._numba import threads as T
from kinrel._numba.rng import seed_key
from kinrel.domains.encoding import ANGLEBOX_DEV, CYLINDER
from kinrel.reliability import montecarlo as K
from kinrel.reliability.montecarlo.kernels import BLOCK, block_counts
from test_montecarlo import _fanuc_problem


@numba.njit(nogil=True)
def _squares(t0, t1, out, hits):
    for t in range(t0, t1):
        out[t] = t * t
        hits[t] += 1


@pytest.mark.parametrize("threads, n", [(1, 5), (2, 1), (2, 7), (3, 40), (8, 3), (4, 0)])
def test_run_ranges_covers_every_item_once(monkeypatch, threads, n):
    monkeypatch.setattr(numba, "get_num_threads", lambda: threads)
    out = np.full(n, -1, dtype=np.int64)
    hits = np.zeros(n, dtype=np.int64)
    T.run_ranges(_squares, n, out, hits)
    assert np.array_equal(out, np.arange(n) ** 2)
    assert np.array_equal(hits, np.ones(n, dtype=np.int64))


def test_run_ranges_raises_the_kernel_error(monkeypatch):
    monkeypatch.setattr(numba, "get_num_threads", lambda: 3)

    def bad(t0, t1):
        if t0 > 0:
            raise ValueError(f"range {t0}")

    with pytest.raises(ValueError, match="range"):
        T.run_ranges(bad, 12)


def test_counts_on_threads_equal_one_range(monkeypatch):
    p = _fanuc_problem("medium")
    cp = K.compile_errors(p)
    key, _ = seed_key(11)
    one = K.count_inside(cp, key, 0, 9 * BLOCK + 100, linear=True)  # one thread: one range, no pool
    monkeypatch.setattr(numba, "get_num_threads", lambda: 3)
    split = K.count_inside(cp, key, 0, 9 * BLOCK + 100, linear=True)
    assert np.array_equal(one, split)
    assert one[:, 3].sum() == 9 * BLOCK + 100


def test_normal_laws_kernel_equals_the_general_one():
    """count_cells passes no non-normal rows (None) when every law is normal, so the law
    quantiles are not compiled, and None for the primitive types the domain lacks, so their
    membership is not compiled; the general kernel (an empty list of rows, every type) counts
    the same."""
    p = _fanuc_problem("medium")
    cp = K.compile_errors(p)
    assert cp.fixed.nonnormal.size == 0
    key, _ = seed_key(3)
    ref = K.count_inside(cp, key, 0, 3 * BLOCK, linear=True)
    blocks = np.array([[0, s * BLOCK, BLOCK] for s in range(3)], dtype=np.int64)
    out = np.zeros((3, 8), dtype=np.int64)
    block_counts(0, 3, np.array([key], dtype=np.uint64), *(np.ascontiguousarray(blocks[:, j]) for j in range(3)),
                 True, *cp.batch.count_args(specialise=False), out)
    assert np.array_equal(out, ref)
    # the specialised signature was compiled: the insertion domain has a cylinder and a
    # deviation angle box only, so the seven other types are None
    from kinrel.domains.encoding import LANE_KINDS, present_kinds

    kinds = present_kinds(cp.fixed.dcodes)
    assert [k is None for k in kinds] == [t not in (CYLINDER, ANGLEBOX_DEV) for t in LANE_KINDS]
    sigs = [tuple(map(str, sig)) for sig in block_counts.signatures]
    assert any(sig.count("none") == 8 for sig in sigs), sigs  # nonnormal and seven types
