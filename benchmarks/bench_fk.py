"""Batched FK throughput: kinrel's Numba chain kernel vs a vectorised NumPy DH product;
and the latency of one-pose calls (serial kernels: no thread pool is started below
``kinematics.SERIAL_BELOW`` poses).

Also where the kernel's time goes, on one thread (CPU time): the cosine and sine of the
six joint angles per pose (kinrel._numba.trig.sincos_lanes, vectorised; the C library's
np.cos/np.sin, which the kernel used before, for comparison) against the whole kernel.

Run: .venv/bin/python benchmarks/bench_fk.py
"""
import re
import time

import numba
import numpy as np

from kinrel._numba.trig import sincos_lanes
from kinrel.geometry import kinematics
from kinrel.geometry.kinematics import SERIAL_BELOW, fk, fk_checked, jacobian
from kinrel.geometry.robots import get_robot


@numba.njit(cache=True)
def libm_sincos(values, joints, qm):
    """cos and sin of every joint-driven elementary of every pose by the C library (the old kernel's trig)."""
    acc = 0.0
    for k in range(qm.shape[0]):
        for e in range(values.shape[0]):
            j = joints[e]
            if j >= 0:
                v = values[e] + qm[k, j]
                acc += np.cos(v) + np.sin(v)
    return acc


def vectorised():
    """Evidence that sincos_lanes's loop is vectorised: packed double arithmetic in an uncached copy's machine code."""
    f = numba.njit(sincos_lanes.py_func)  # Numba shows no machine code of a function loaded from its cache
    x = np.zeros(8)
    f(x, x.copy(), x.copy())
    asm = f.inspect_asm(f.signatures[0])
    packed = re.findall(r"\bv(?:mul|add|sub)pd\s[^\n]*%([yz])mm", asm)
    fused = len(re.findall(r"\bvf(?:n?m)(?:add|sub)", asm))
    return f"{packed.count('y')} ymm / {packed.count('z')} zmm packed mul/add/sub, {fused} fused multiply-adds"


def cpu_best(f, repeat=5):
    """Least CPU time of the process over ``repeat`` calls of f (one thread: its own time)."""
    ts = []
    for _ in range(repeat):
        t = time.process_time()
        f()
        ts.append(time.process_time() - t)
    return min(ts)


def numpy_dh_fk(model, q_mech):
    """Straightforward vectorised NumPy: one batched 4x4 DH matrix per joint, multiplied in turn."""
    N = q_mech.shape[0]
    T = np.broadcast_to(model.base, (N, 4, 4)).copy()
    for i in range(model.n):
        th = q_mech[:, i] + model.offset[i]
        ct, st = np.cos(th), np.sin(th)
        ca, sa = np.cos(model.alpha[i]), np.sin(model.alpha[i])
        A = np.zeros((N, 4, 4))
        A[:, 0, 0], A[:, 0, 1], A[:, 0, 2], A[:, 0, 3] = ct, -st * ca, st * sa, model.a[i] * ct
        A[:, 1, 0], A[:, 1, 1], A[:, 1, 2], A[:, 1, 3] = st, ct * ca, -ct * sa, model.a[i] * st
        A[:, 2, 1], A[:, 2, 2], A[:, 2, 3] = sa, ca, model.d[i]
        A[:, 3, 3] = 1.0
        T = T @ A
    return T @ model.tool


def best_of(f, repeat=5):
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = f()
        ts.append(time.perf_counter() - t)
    return min(ts), out


def main():
    m = get_robot("fanuc_lrmate200id7l")
    rng = np.random.default_rng(0)
    N = 1_000_000
    qm = rng.uniform(m.limits[:, 0], m.limits[:, 1], size=(N, 6))
    q = m.from_mechanical(qm)
    fk(m, q[:10])  # compile
    fk(m, q[:SERIAL_BELOW])
    t_k, Tk = best_of(lambda: fk(m, q, limits="ignore"))
    t_r, _ = best_of(lambda: fk(m, q))
    t_c, _ = best_of(lambda: fk_checked(m, qm))
    t_n, Tn = best_of(lambda: numpy_dh_fk(m, qm), repeat=3)
    assert np.abs(Tk - Tn).max() < 1e-12
    print(f"batched FK, FANUC LR Mate 200iD/7L, N = {N:,} ({numba.get_num_threads()} threads)")
    print(f"  kinrel fk(q, limits='ignore'): {t_k:.3f} s  ({t_k / N * 1e9:.1f} ns/pose)")
    print(f"  kinrel fk(q) (limits checked): {t_r:.3f} s  ({t_r / N * 1e9:.1f} ns/pose)")
    print(f"  kinrel fk_checked(qm)        : {t_c:.3f} s  ({t_c / N * 1e9:.1f} ns/pose)")
    print(f"  plain NumPy DH product       : {t_n:.3f} s  ({t_n / N * 1e9:.1f} ns/pose)")
    print(f"  ratio NumPy / kinrel fk      : {t_n / t_k:.1f}x (limits checked {t_n / t_r:.1f}x, fk_checked {t_n / t_c:.1f}x)")
    ch = m.chain()
    sub = np.ascontiguousarray(qm[: N // 5])
    out = np.empty((sub.shape[0], 4, 4))
    ci, cv = kinematics._identity_rows(6)
    angles = np.ascontiguousarray((ch.values[ch.joints >= 0] + sub[:, ch.joints[ch.joints >= 0]]).ravel())
    C, S = np.empty_like(angles), np.empty_like(angles)
    libm_sincos(ch.values, ch.joints, sub[:2])  # compile
    sincos_lanes(angles[:8], C, S)
    fa = kinematics._fk_args(ch)
    t_ser = cpu_best(lambda: kinematics._fk_block(0, sub.shape[0], *fa, sub, ci, cv, m.limits, 0, out))
    t_sc = cpu_best(lambda: sincos_lanes(angles, C, S))
    t_lm = cpu_best(lambda: libm_sincos(ch.values, ch.joints, sub))
    n_sc = int(np.sum(ch.joints >= 0))
    per = 1e9 / sub.shape[0]
    print(f"  one thread (CPU time)        : kernel {t_ser * per:.1f} ns/pose, of which the {n_sc} joint sin/cos pairs"
          f" {t_sc * per:.1f} ns/pose (the C library's np.cos/np.sin: {t_lm * per:.1f} ns/pose)")
    print(f"  sincos_lanes machine code     : {vectorised()}")
    jacobian(m, q[0])  # compile
    t_1 = best_per_call(lambda: fk(m, q[0]))
    t_j = best_per_call(lambda: jacobian(m, q[0]))
    print(f"one pose (serial kernels below {SERIAL_BELOW} poses): fk {t_1 * 1e6:.2f} us, jacobian {t_j * 1e6:.2f} us per call")


def best_per_call(f, calls=2000, repeat=7):
    """Least mean wall time per call over ``repeat`` runs of ``calls`` calls."""
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(calls):
            f()
        ts.append((time.perf_counter() - t) / calls)
    return min(ts)


if __name__ == "__main__":
    main()
