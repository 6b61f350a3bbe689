"""What an estimator accepts: a typed keyword-only signature, its names checked in one place.

Every estimator of :data:`kinrel.reliability.ESTIMATORS` is a function
``estimator(problem, *, option=default, ...) -> ReliabilityResult`` wrapped by
:func:`estimator`, which refuses an unknown option name with a :class:`KinrelError` that
lists the valid ones (the CLI and study files pass options by name through
``estimate(problem, method, **options)``). The values of the options every sampling
estimator shares are validated once, by :meth:`Options.of` (into an :class:`Options`);
a method's own options are validated by the method.

Seeds (one convention in all of kinrel): ``seed=0`` by default, so the same call gives
the same number, whatever the thread count or chunking; any integer >= 0 picks another
reproducible stream. ``seed=None`` draws fresh entropy from the operating system (repeated
calls give independent results); the entropy used is recorded in
``details["seed_entropy"]``, and passing it back as ``seed`` repeats the run exactly.
Deterministic methods (``analytic``) accept and ignore it.

Shared sampling options (:data:`SAMPLING_OPTIONS`):

``samples``         exact number of samples (no stopping rule); > 0.
``ci_half_width``   target half-width of the interval on R (default 5e-4 when no other
                    target is given; the rare-event methods default to ``rel_ci = 0.1``).
``rel_ci``          target relative half-width on the failure probability 1 - R.
``stability``       also require the paper's |R_N - R_{N/2}| / R_N <= ``stability``
                    (``True`` means 1e-3).
``max_samples``     sample cap (default 2e8); ``time_budget`` wall-clock cap (s).
``seed``            int >= 0 or None (see above); ``confidence`` (default 0.95).
``progress``        callable receiving {"samples", "reliability", "half_width", "fraction"}
                    after each batch, or None.
``baselines``       also compute the paper's comparison models (worst-case stack-up,
                    joint-clearance model: an extra Monte Carlo run), reported in
                    ``details["baselines"]`` with their cost (``baselines_elapsed_s``,
                    ``baselines_samples``); off by default.
"""
from __future__ import annotations

import dataclasses
import functools
import inspect
import numbers
from dataclasses import dataclass
from typing import Any, Callable, Mapping, TypeVar

from kinrel._core.quantiles import normal_quantile
from kinrel._core.timing import Stopwatch, setup_total
from kinrel._core.validation import KinrelError, check_positive, check_probability
from kinrel.reliability.problem import ReliabilityResult

__all__ = ["Options", "Progress", "SAMPLING_OPTIONS", "SAMPLING_DOC", "DEFAULT_HALF_WIDTH", "DEFAULT_MAX", "estimator"]

DEFAULT_HALF_WIDTH = 5e-4
DEFAULT_MAX = 200_000_000

#: A progress callback: receives {"samples", "reliability", "half_width", "fraction"}.
Progress = Callable[[dict], Any]

#: The options every sampling estimator takes (see the module notes).
SAMPLING_OPTIONS: tuple[str, ...] = ("samples", "ci_half_width", "rel_ci", "stability", "max_samples", "time_budget",
                                     "seed", "confidence", "progress", "baselines")

#: numpydoc Parameters text of :data:`SAMPLING_OPTIONS`; an estimator's docstring names it
#: ``{sampling_options}`` and :func:`estimator` fills it in.
SAMPLING_DOC = """samples : int, optional
        Exact number of samples (no stopping rule), > 0.
    ci_half_width : float, optional
        Target half-width of the interval on R, in (0, 0.5); the default target when no
        other is given is 5e-4 (``rel_ci = 0.1`` for the rare-event methods).
    rel_ci : float, optional
        Target relative half-width on the failure probability 1 - R.
    stability : float or bool, optional
        Also require |R_N - R_{N/2}| / R_N <= ``stability`` (True: 1e-3).
    max_samples : int
        Sample cap (default 2e8); a target not reached within it gives a warning.
    time_budget : float, optional
        Wall-clock cap (s).
    seed : int or None
        An int >= 0 (default 0): a reproducible result; None: fresh entropy, recorded in
        ``details["seed_entropy"]`` (pass it back to repeat the run).
    confidence : float
        Level of the interval, in (0, 1) (default 0.95).
    progress : callable, optional
        Receives {"samples", "reliability", "half_width", "fraction"} after each batch.
    baselines : bool
        Also compute the paper's baselines (worst-case stack-up, joint-clearance Monte
        Carlo of 131,072 samples) into ``details["baselines"]``, their cost in
        ``details["baselines_elapsed_s"]`` / ``["baselines_samples"]`` (default False)."""


def _count(value: Any, name: str) -> int:
    """A positive integer (an integral float such as 1e6 is accepted)."""
    x = check_positive(value, name)
    if x != int(x):
        raise KinrelError(f"{name}: expected a positive integer, got {value!r}")
    return int(x)


def _seed(value: Any) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or int(value) < 0:
        raise KinrelError(f"seed: expected an integer >= 0 or None, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class Options:
    """The validated shared sampling options of one estimate (see the module notes).

    Made by :meth:`of`; the attributes are those of :data:`SAMPLING_OPTIONS`, with
    ``stability`` a number or None and a target always set (the method's default when none
    was given).
    """

    samples: int | None = None
    ci_half_width: float | None = None
    rel_ci: float | None = None
    stability: float | None = None
    max_samples: int = DEFAULT_MAX
    time_budget: float | None = None
    seed: int | None = 0
    confidence: float = 0.95
    progress: Progress | None = None
    baselines: bool = False

    @property
    def z(self) -> float:
        """Two-sided standard normal quantile of :attr:`confidence`."""
        return normal_quantile(self.confidence)

    @classmethod
    def of(cls, arguments: Mapping[str, Any], *, default_target: tuple[str, float] = ("ci_half_width", DEFAULT_HALF_WIDTH)
           ) -> "Options":
        """Validate the shared options among ``arguments`` (an estimator's keyword arguments).

        Parameters
        ----------
        arguments : mapping
            Option name -> value; names outside :data:`SAMPLING_OPTIONS` are not read,
            None means "not given".
        default_target : (name, value)
            The target set when none of ``samples``, ``ci_half_width``, ``rel_ci``,
            ``stability`` is given.

        Returns
        -------
        Options
        """
        a = {k: arguments.get(k) for k in SAMPLING_OPTIONS}
        out: dict[str, Any] = {}
        if a["samples"] is not None:
            out["samples"] = _count(a["samples"], "samples")
        if a["ci_half_width"] is not None:
            hw = check_positive(a["ci_half_width"], "ci_half_width")
            if hw >= 0.5:
                raise KinrelError(f"ci_half_width: expected a number in (0, 0.5), got {hw:g}")
            out["ci_half_width"] = hw
        if a["rel_ci"] is not None:
            out["rel_ci"] = check_positive(a["rel_ci"], "rel_ci")
        st = a["stability"]
        if st is not None and st is not False:
            out["stability"] = 1e-3 if st is True else check_positive(st, "stability")
        if a["max_samples"] is not None:
            out["max_samples"] = _count(a["max_samples"], "max_samples")
        if a["time_budget"] is not None:
            out["time_budget"] = check_positive(a["time_budget"], "time_budget")
        out["seed"] = _seed(a["seed"])
        if a["confidence"] is not None:
            out["confidence"] = check_probability(a["confidence"], "confidence")
        if a["progress"] is not None and not callable(a["progress"]):
            raise KinrelError(f"progress: expected a callable or None, got {type(a['progress']).__name__}")
        out["progress"] = a["progress"]
        if a["baselines"] is not None:
            out["baselines"] = bool(a["baselines"])
        if not any(k in out for k in ("samples", "ci_half_width", "rel_ci", "stability")):
            out[default_target[0]] = default_target[1]
        return cls(**out)


R = TypeVar("R", bound=Callable[..., ReliabilityResult])


def estimator(method: str, *, ignores: tuple[str, ...] = ()) -> Callable[[R], R]:
    """Decorate the estimator ``method``: check option names, fill the shared docstring.

    The wrapper keeps the function's signature (``help()`` and ``inspect.signature`` show
    it); it raises a :class:`KinrelError` naming any unknown option and listing the valid
    ones. Options in ``ignores`` (e.g. the sampling options given to a deterministic
    method) are accepted and dropped; those given a value (other than ``progress``) are
    named in a note of the result. ``{sampling_options}`` in the docstring becomes
    :data:`SAMPLING_DOC`.

    Times: an estimator that splits its own time sets ``setup_s`` (the sampling estimators
    do, through their :class:`~kinrel._core.timing.Stopwatch`). For one that leaves it None
    (a deterministic method timing its whole work, e.g. ``analytic``) the wrapper measures
    the set-up met during the call (:mod:`kinrel._core.timing`), takes it out of
    ``elapsed_s`` and reports it as ``setup_s``.
    """

    def wrap(func: R) -> R:
        setup_total()  # start counting Numba's loads now, if the estimator's module imported Numba
        params = inspect.signature(func).parameters
        valid = [p for p, v in params.items() if v.kind is inspect.Parameter.KEYWORD_ONLY]
        if func.__doc__:
            func.__doc__ = func.__doc__.replace("{sampling_options}", SAMPLING_DOC)

        @functools.wraps(func)
        def checked(problem, /, **options):
            unknown = [k for k in options if k not in valid and k not in ignores]
            if unknown:
                raise KinrelError(f"{method}: unknown option(s) {', '.join(map(repr, unknown))}; "
                                  f"valid options: {', '.join(valid + [k for k in ignores if k not in valid])}")
            dropped = [k for k in options if k in ignores and k not in valid]
            clock = Stopwatch()
            res = func(problem, **{k: v for k, v in options.items() if k not in dropped})
            if res.setup_s is None:
                setup = clock.setup
                res = dataclasses.replace(res, elapsed_s=max(float(res.elapsed_s) - setup, 0.0), setup_s=setup)
            used = sorted(k for k in dropped if options[k] is not None and k != "progress")
            if used:
                note = f"options {', '.join(used)} do not apply to the {method} estimator and were ignored"
                res = dataclasses.replace(res, notes=tuple(res.notes) + (note,))
            return res

        return checked  # type: ignore[return-value]

    return wrap
