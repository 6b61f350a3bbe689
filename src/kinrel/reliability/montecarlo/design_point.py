"""FORM and SORM approximations in the whitened parameter space (labelled approximations).

The limit state is the domain margin ``g(z)`` of the exact pose at parameters
``e = T(z)`` (``z`` independent standard normals; Cholesky + copula as in the kernels),
``g > 0`` inside. Because the pose must stay *inside* Omega, failure surrounds the origin
and there are usually several design points (e.g. both ends of the major axis of the
position scatter, or a ring of them around a prism-shaped tolerance). The search starts
from both signs of every principal direction of the first-order map and from random
directions; each start is projected radially onto ``g = 0`` and refined by HL-RF steps,
each again projected onto the surface. Then, for up to :data:`MIRROR_ROUNDS` rounds, it
starts again from the *mirror images* of each new design point u*: ``-u*``, u* with one
of its largest coordinates reflected, and the bisectors between u* and its neighbouring
design points (a symmetric failure region has its design points in mirror pairs; random
starts alone found 7 of 10 on a symmetric case), at most
``max(MIRROR_MIN_BUDGET, 2 x the other starts)`` of them. Distinct design points (angle > 5 deg)
are reported with beta, the point in parameter units and the importance factors alpha^2;
``details["starts"]`` counts the principal, random and mirrored starts.

``form``: ``p_f = Phi(-beta_min)`` (single point) and the series-system sum over the
distinct points; ``sorm`` corrects each point's term for the curvatures kappa_i of the
limit state (finite-difference Hessian): Tvedt's three-term formula where it is defined,
else Breitung's ``Phi(-beta) prod (1 + beta kappa_i)^-1/2`` (the notes say at which
points), else — no correction defined, ``1 + beta kappa_i <= 0``, as for a tolerance that
wraps around the nominal pose — that point's FORM term with a :class:`~kinrel.KinrelWarning`
(``details["design_points"][i]["sorm_formula"]`` says which; Hohenbichler's variant is
reported beside them). Both are flagged ``exact=False`` with a warning; when several
design points of comparable beta lie on opposite sides the result says that a single
design point does not apply.

The random starts come from ``seed`` (the convention of :mod:`kinrel.reliability.options`:
None draws fresh entropy, recorded in ``details["seed_entropy"]``); with a given seed the
search, the design points, ``samples`` (the model evaluations) and p_f are reproducible.
Without one the random starts differ from run to run, and with them the number of
evaluations and, in the last digits, the refined design points (and SORM's p_f).
"""
from __future__ import annotations

import math
import time
import warnings
from typing import Any

import numpy as np
from scipy import stats

from kinrel._core.validation import KinrelError, KinrelWarning
from kinrel._numba.rng import seed_key
from kinrel.reliability.montecarlo.compile import Compiled
from kinrel.reliability.montecarlo.results import compiled, first_order_details
from kinrel.reliability.montecarlo.sampling import margins
from kinrel.reliability.options import estimator
from kinrel.reliability.problem import Problem, ReliabilityResult
from kinrel.uncertainty.errormodel import Normal

__all__ = ["form", "sorm"]


def _g(cp: Compiled, Z: np.ndarray) -> np.ndarray:
    return margins(cp, np.atleast_2d(Z))


def _ray_root(cp: Compiled, u: np.ndarray, rmax: float, nstep: int = 200) -> float | None:
    """First radial root of g along unit u (None if g stays >= 0 up to rmax)."""
    r = np.linspace(0.0, rmax, nstep + 1)
    g = _g(cp, r[:, None] * u[None, :])
    neg = np.flatnonzero(g < 0)
    if neg.size == 0:
        return None
    i = neg[0]
    if i == 0:
        return 0.0
    a, b = r[i - 1], r[i]  # bisection on the bracketing sign change g(a) >= 0 > g(b)
    for _ in range(80):
        c = 0.5 * (a + b)
        if _g(cp, c * u)[0] < 0:
            b = c
        else:
            a = c
        if b - a < 1e-12 * (1 + b):
            break
    return 0.5 * (a + b)


def _grad(cp: Compiled, z: np.ndarray, h: float) -> np.ndarray:
    k = z.size
    P = np.vstack([z + h * np.eye(k), z - h * np.eye(k)])
    g = _g(cp, P)
    return (g[:k] - g[k:]) / (2 * h)


def _hessian(cp: Compiled, z: np.ndarray, h: float) -> np.ndarray:
    k = z.size
    E = np.eye(k) * h
    pts = [z]
    for i in range(k):
        pts += [z + E[i], z - E[i]]
    pairs = [(i, j) for i in range(k) for j in range(i + 1, k)]
    for i, j in pairs:
        pts += [z + E[i] + E[j], z + E[i] - E[j], z - E[i] + E[j], z - E[i] - E[j]]
    g = _g(cp, np.array(pts))
    H = np.zeros((k, k))
    g0 = g[0]
    for i in range(k):
        H[i, i] = (g[1 + 2 * i] - 2 * g0 + g[2 + 2 * i]) / (h * h)
    o = 1 + 2 * k
    for t, (i, j) in enumerate(pairs):
        a, b, c, d = g[o + 4 * t: o + 4 * t + 4]
        H[i, j] = H[j, i] = (a - b - c + d) / (4 * h * h)
    return H


#: Rounds of the mirrored search (each starts from the mirror images of the points the last one found).
MIRROR_ROUNDS = 3
#: Coordinates reflected one at a time to make the mirrored starts of a design point (its largest ones).
MIRROR_COORDINATES = 3
#: Mirrored starts at most: this, or twice the principal and random starts if more.
MIRROR_MIN_BUDGET = 32
_SAME = math.cos(math.radians(5))  # two directions within 5 deg are the same start / design point


def _search(cp: Compiled, u: np.ndarray, rmax: float, h: float, max_iter: int) -> tuple[np.ndarray | None, int]:
    """HL-RF from the radial root along unit ``u``, each step projected back onto g = 0: (point or None, evaluations)."""
    k = cp.k
    r = _ray_root(cp, u, rmax)
    nev = 201
    if r is None:
        return None, nev
    z = r * u
    for _ in range(max_iter):
        gr = _grad(cp, z, h)
        nev += 2 * k
        gz = _g(cp, z)[0]
        ng = np.linalg.norm(gr)
        if ng == 0:
            break
        zn = ((gr @ z - gz) / ng**2) * gr
        nz = np.linalg.norm(zn)
        if nz == 0:
            break
        rr = _ray_root(cp, zn / nz, rmax)
        nev += 201
        if rr is None:
            break
        zn = rr * zn / nz
        done = np.linalg.norm(zn - z) < 1e-7 * (1 + np.linalg.norm(z))
        z = zn
        if done:
            break
    return z, nev


def _same_direction(a: np.ndarray, b: np.ndarray) -> bool:
    na, nb_ = np.linalg.norm(a), np.linalg.norm(b)
    if na == 0 or nb_ == 0:
        return bool(na == nb_)
    return bool(np.dot(a, b) / (na * nb_) >= _SAME)


def _distinct(found: list[np.ndarray]) -> list[np.ndarray]:
    """The points of ``found`` more than 5 deg apart, nearest first."""
    pts: list[np.ndarray] = []
    for z in sorted(found, key=np.linalg.norm):
        b = np.linalg.norm(z)
        if b == 0:
            pts.append(z)
            continue
        if all(np.dot(z, p) / (b * np.linalg.norm(p) + 1e-300) < _SAME for p in pts):
            pts.append(z)
    return pts


def _mirrors(new: list[np.ndarray], pts: list[np.ndarray]) -> list[np.ndarray]:
    """Start directions from design points, most telling first: the mirror image -u of each new
    one; its reflections in its largest coordinates (one sign flipped at a time); the bisectors
    between it and the other points not opposite to it (the gaps between neighbouring points)."""
    mirror, reflect, bisect = [], [], []
    for z in new:
        b = np.linalg.norm(z)
        if b == 0:
            continue
        u = z / b
        mirror.append(-u)
        big = np.argsort(-np.abs(u), kind="stable")[:MIRROR_COORDINATES]
        for i in big:
            if abs(u[i]) > 0.2 * abs(u[big[0]]):
                v = u.copy()
                v[i] = -v[i]
                reflect.append(v)
        for p in pts:
            nb_ = np.linalg.norm(p)
            if nb_ == 0 or _same_direction(p, z):
                continue
            c = np.dot(u, p / nb_)
            if c > -0.5:
                w = u + p / nb_
                bisect.append(w / np.linalg.norm(w))
    return mirror + reflect + bisect


def _design_points(cp: Compiled, problem: Problem, *, starts: int, rng: np.random.Generator, max_iter: int = 50):
    k = cp.k
    rmax = float(stats.chi.isf(1e-300, k)) if k < 200 else 60.0
    rmax = min(rmax, 40.0)
    fo = problem.first_order
    L = problem.errors.cholesky() * problem.errors.std[:, None]
    A = fo.jacobian @ L  # first-order map z -> x
    # scale rows so position (m) and orientation (rad) directions both count
    sc = np.maximum(np.abs(A).max(axis=1, keepdims=True), 1e-300)
    _, s, Vt = np.linalg.svd(A / sc, full_matrices=False)
    dirs = [v for v, sv in zip(Vt, s) if sv > 1e-12 * s[0]]
    dirs = dirs + [-v for v in dirs]
    n_principal = len(dirs)
    for _ in range(starts):
        v = rng.standard_normal(k)
        dirs.append(v / np.linalg.norm(v))
    h = 1e-4
    found: list[np.ndarray] = []
    tried: list[np.ndarray] = []
    seen: list[np.ndarray] = []
    nev = 0
    n_mirrored = 0
    queue = dirs
    # a symmetric failure region has its design points in mirror pairs (and often in rings
    # around the nominal pose): after the first round, search again from the mirror images,
    # reflections and bisectors of the points found, until a round finds nothing new or the
    # mirrored starts reach their budget (a continuum of design points, e.g. a sphere about
    # the nominal pose with isotropic errors, would otherwise never end)
    budget = max(MIRROR_MIN_BUDGET, 2 * len(dirs))
    for rnd in range(MIRROR_ROUNDS + 1):
        for u in queue:
            if rnd > 0 and n_mirrored >= budget:
                break
            if any(_same_direction(u, t) for t in tried):
                continue
            tried.append(u)
            n_mirrored += rnd > 0
            z, ne = _search(cp, u, rmax, h, max_iter)
            nev += ne
            if z is not None:
                found.append(z)
        pts = _distinct(found)
        new = [p for p in pts if not any(_same_direction(p, q) for q in seen)]
        if not new or rnd == MIRROR_ROUNDS or n_mirrored >= budget:
            break
        seen.extend(new)
        queue = _mirrors(new, pts)
    starts_used = {"principal": n_principal, "random": int(starts), "mirrored": n_mirrored}
    return _distinct(found), nev, h, starts_used


def _params_at(problem: Problem, z: np.ndarray) -> np.ndarray:
    """Parameter values (SI) at whitened point z (through the Cholesky factor and copula)."""
    em = problem.errors
    y = em.cholesky() @ z
    out = np.empty_like(y)
    for j, lw in enumerate(em.laws):
        out[j] = lw.sigma * y[j] if isinstance(lw, Normal) else float(lw.ppf(stats.norm.cdf(y[j])))
    return out + em.means


#: 1 + beta * kappa (or 1 + (beta + 1) kappa for Tvedt's second term) at or below this counts as zero:
#: the formula is undefined there. It is far above the error of the finite-difference curvatures
#: (~1e-6 relative) and keeps each factor (1 + beta kappa)^-1/2 below ~32.
SORM_TOL = 1e-3


def _sorm_formulas(beta: float, kap: np.ndarray) -> dict[str, float | None]:
    """Breitung's, Hohenbichler's and Tvedt's second-order p_f at one design point (None: undefined).

    Breitung ``Phi(-b) prod (1 + b k_i)^-1/2`` needs every ``1 + b k_i > 0``; Hohenbichler
    (Breitung with ``b`` replaced by ``phi(b) / Phi(-b)`` in the product) every
    ``1 + psi k_i > 0``; Tvedt's three terms also ``1 + (b + 1) k_i > 0``. A value outside
    [0, 1] or not finite counts as undefined.
    """
    phi = float(stats.norm.pdf(beta))
    Phi_ = float(stats.norm.cdf(-beta))
    psi = phi / Phi_ if Phi_ > 0 else beta

    def ok(v: float | None) -> float | None:
        return v if v is not None and math.isfinite(v) and 0.0 <= v <= 1.0 else None

    def prod(t: float) -> float | None:
        f = 1 + t * kap
        return float(np.prod(f ** -0.5)) if np.all(f > SORM_TOL) else None

    pb, ph, p1 = prod(beta), prod(psi), prod(beta + 1)
    out: dict[str, float | None] = {"breitung": ok(None if pb is None else Phi_ * pb),
                                    "hohenbichler": ok(None if ph is None else Phi_ * ph), "tvedt": None}
    if pb is not None and p1 is not None:
        pc = np.real(np.prod((1 + (beta + 1j) * kap) ** -0.5))
        c = beta * Phi_ - phi
        out["tvedt"] = ok(Phi_ * pb + c * (pb - p1) + (beta + 1) * c * (pb - pc))
    return out


def _list(ix: list[int]) -> str:
    return ", ".join(str(i) for i in ix)


#: The SORM value of a design point: the first defined formula in this order.
SORM_ORDER = ("tvedt", "breitung")


def _approx(problem: Problem, second_order: bool, starts: int, seed: int | None, max_iter: int) -> ReliabilityResult:
    t0 = time.perf_counter()
    if isinstance(starts, bool) or int(starts) != starts or starts < 0:
        raise KinrelError(f"starts: expected an integer >= 0, got {starts!r}")
    if isinstance(max_iter, bool) or int(max_iter) != max_iter or max_iter < 1:
        raise KinrelError(f"max_iter: expected an integer >= 1, got {max_iter!r}")
    _, entropy = seed_key(seed)
    cp = compiled(problem)  # set-up: the estimator wrapper takes it out of elapsed_s
    rng = np.random.default_rng(np.random.SeedSequence(entropy))
    pts, nev, h, starts_used = _design_points(cp, problem, starts=int(starts), rng=rng, max_iter=int(max_iter))
    method = "sorm" if second_order else "form"
    warns = [f"{method}: an APPROXIMATION (not the exact-kinematics probability); use 'is', 'subset' or 'mc' for an interval"]
    names = problem.errors.names
    g0 = float(_g(cp, np.zeros(cp.k))[0])
    if g0 < 0:
        warns.append(f"{method}: the mean parameters already put the pose outside the domain; FORM does not apply")
    if not pts:
        pf = 0.0
        warns.append(f"{method}: no failure point found within the search radius; p_f below ~1e-300")
    dps: list[dict[str, Any]] = []
    notes: list[str] = []
    for z in pts:
        beta = float(np.linalg.norm(z))
        gr = _grad(cp, z, h)
        nev += 2 * cp.k
        alpha = -gr / np.linalg.norm(gr) if np.linalg.norm(gr) > 0 else z / max(beta, 1e-300)
        dp = {
            "beta": beta,
            "pf_form": float(stats.norm.cdf(-beta)),
            "z": z.tolist(),
            "parameters": dict(zip(names, _params_at(problem, z).tolist())),
            "importance": dict(zip(names, (alpha**2).tolist())),
        }
        if second_order:
            H = _hessian(cp, z, 1e-3)
            nev += 2 * cp.k**2 + 1
            Q, _ = np.linalg.qr(np.column_stack([alpha, np.eye(cp.k)]))
            T = Q[:, 1:]
            kap = np.linalg.eigvalsh(T.T @ H @ T) / np.linalg.norm(gr)
            dp["curvatures"] = kap.tolist()
            formulas = _sorm_formulas(beta, kap)
            for name, v in formulas.items():
                dp[f"pf_{name}"] = math.nan if v is None else v
            used = next((f for f in SORM_ORDER if formulas[f] is not None), None)
            dp["sorm_formula"] = used or "form"
            dp["pf_sorm"] = dp["pf_form"] if used is None else formulas[used]
        dps.append(dp)
    betas = np.array([d["beta"] for d in dps])
    single_ok = True
    if len(dps) >= 2:
        close = [i for i, b in enumerate(betas) if b <= betas[0] + 0.5]
        Z = np.array([dps[i]["z"] for i in close])
        if len(close) >= 2 and np.any((Z @ Z.T) < 0):
            single_ok = False
            warns.append(
                f"{method}: a single design point does not apply: {len(close)} design points of comparable beta "
                f"({', '.join(f'{betas[i]:.3g}' for i in close[:8])}{', ...' if len(close) > 8 else ''}) lie on opposite "
                "sides of the nominal pose (the failure region surrounds it); the single-point value underestimates p_f"
            )
    if dps:
        pf_single = dps[0]["pf_form"]
        pf_sum = float(sum(d["pf_form"] for d in dps))
        if second_order:
            pf = float(sum(d["pf_sorm"] for d in dps))
            used_by = {f: [i + 1 for i, d in enumerate(dps) if d["sorm_formula"] == f] for f in (*SORM_ORDER, "form")}
            if used_by["breitung"]:
                notes.append(f"sorm: Tvedt's correction is undefined (a curvature makes 1 + (beta + 1) kappa <= 0) at "
                             f"design point(s) {_list(used_by['breitung'])}; Breitung's formula is used there")
            if used_by["form"]:
                bad = used_by["form"]
                warns.append(
                    f"sorm: no curvature correction is defined at design point(s) {_list(bad)} (a curvature makes "
                    "1 + beta kappa <= 0: the limit state bends around the nominal pose, as a tolerance centred on it "
                    f"does); their FORM value is used, so p_f is {'the FORM value' if len(bad) == len(dps) else 'partly FORM'}"
                    ", which underestimates a failure region that surrounds the nominal pose; use 'is' or 'subset'")
            formula = "Tvedt" if not used_by["breitung"] and not used_by["form"] else ", ".join(
                f"{name} at {_list(v)}" for name, v in (("Tvedt", used_by["tvedt"]), ("Breitung", used_by["breitung"]),
                                                        ("FORM", used_by["form"])) if v)
        else:
            pf = pf_sum
    for w in warns:
        warnings.warn(w, KinrelWarning, stacklevel=3)
    details = {
        "design_points": dps,
        "beta": float(betas[0]) if dps else math.inf,
        "single_design_point_applies": single_ok,
        "model_evaluations": nev,
        "approximation": (f"SORM ({formula}), sum over design points" if second_order and dps else
                          "SORM, sum over design points" if second_order else "FORM, sum over design points"),
        "starts": starts_used,
        "seed_entropy": entropy,
    }
    if dps:
        details["pf_single_point"] = pf_single
        details["pf_series_sum"] = pf_sum
        if second_order:
            for name in ("breitung", "hohenbichler", "tvedt"):  # each formula's sum where it is defined at every point
                vals = [d[f"pf_{name}"] for d in dps]
                details[f"pf_{name}_sum"] = None if any(math.isnan(v) for v in vals) else float(sum(vals))
    details.update(first_order_details(problem, 1 - pf, None))
    return ReliabilityResult(
        method=method,
        reliability=float(1 - pf),
        ci=None,
        failure_probability=float(pf),
        samples=int(nev),
        elapsed_s=time.perf_counter() - t0,
        exact=False,
        model="exact kinematics (FORM/SORM approximation)",
        target=problem.name,
        notes=(f"{method.upper()} approximation in the whitened parameter space; {len(dps)} design point(s)", *notes),
        warnings=tuple(warns),
        details=details,
    )


_PARAMETERS = """

    Parameters
    ----------
    problem : Problem
    starts : int
        Random start directions of the design-point search, besides both signs of every
        principal direction of the first-order map and the mirrored starts (>= 0; 8).
    seed : int or None
        Seed of the random starts (None: fresh entropy, recorded in
        ``details["seed_entropy"]``).
    max_iter : int
        HL-RF iterations per start (>= 1; 50).

    ``progress`` and ``confidence`` (passed to every method by the report) are accepted
    and ignored (no interval, no progress).

    Returns
    -------
    ReliabilityResult
        ``exact=False``, ``ci=None``, ``samples`` = model evaluations.
    """


@estimator("form", ignores=("progress", "confidence"))
def form(problem: Problem, *, starts: int = 8, seed: int | None = 0, max_iter: int = 50) -> ReliabilityResult:
    return _approx(problem, False, starts, seed, max_iter)


@estimator("sorm", ignores=("progress", "confidence"))
def sorm(problem: Problem, *, starts: int = 8, seed: int | None = 0, max_iter: int = 50) -> ReliabilityResult:
    return _approx(problem, True, starts, seed, max_iter)


form.__doc__ = "FORM: beta, design point(s), importance factors; p_f summed over design points." + _PARAMETERS
sorm.__doc__ = ("SORM: FORM plus the curvature correction per design point (Tvedt; Breitung where Tvedt is "
                "undefined; FORM with a warning where neither is)." + _PARAMETERS)
