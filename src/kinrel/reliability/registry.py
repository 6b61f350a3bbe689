"""The estimators by name: one static table, one dispatcher.

:data:`ESTIMATORS` maps each method name to ``"module:function"``. Nothing registers
itself on import, so the table, the CLI's method list and the report agree without
importing any estimator; :func:`get_estimator` imports only the module of the method
asked for (the Monte Carlo kernels are loaded only when a sampling method is used).
"""
from __future__ import annotations

import importlib
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Callable, Mapping

from kinrel._core.validation import check_choice

if TYPE_CHECKING:  # the table itself stays importable without the error model (fast CLI start-up)
    from kinrel.reliability.problem import Problem, ReliabilityResult

__all__ = ["ESTIMATORS", "SAMPLING_METHODS", "get_estimator", "estimate", "problems", "assess"]

_MC = "kinrel.reliability.montecarlo"

#: Method name -> ``"module:function"`` of the estimator (``func(problem, *, option=...)``;
#: the options of each are in its signature, see :mod:`kinrel.reliability.options`).
ESTIMATORS: Mapping[str, str] = MappingProxyType({
    "analytic": "kinrel.reliability.analytic.estimator:analytic",
    "second_order": "kinrel.reliability.analytic.secondorder:second_order",
    "unscented": "kinrel.reliability.analytic.sigmapoints:unscented",
    "mc": f"{_MC}.estimators:mc",
    "qmc": f"{_MC}.estimators:qmc",
    "lhs": f"{_MC}.estimators:lhs",
    "cv": f"{_MC}.estimators:cv",
    "is": f"{_MC}.rare:directional_is",
    "subset": f"{_MC}.rare:subset",
    "form": f"{_MC}.design_point:form",
    "sorm": f"{_MC}.design_point:sorm",
    "auto": f"{_MC}.automatic:auto",
})

#: Methods that sample the exact kinematics (their results carry a sample count).
SAMPLING_METHODS: tuple[str, ...] = ("mc", "qmc", "lhs", "cv", "is", "subset", "auto")


def get_estimator(method: str) -> Callable[..., ReliabilityResult]:
    """The estimator function of ``method``; an unknown name lists the valid ones."""
    target = check_choice(method, "method", ESTIMATORS)
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


def estimate(problem: Problem, method: str = "analytic", **options: Any) -> ReliabilityResult:
    """Estimate R for a problem with the named method (see :data:`ESTIMATORS`).

    ``options`` go to the estimator by name; an unknown one raises a
    :class:`~kinrel.KinrelError` that lists the method's valid options.
    """
    return get_estimator(method)(problem, **options)


def problems(study: Any, target: str | None = None) -> list[Problem]:
    """The problems of a study (one per target, or the one named)."""
    targets = [study.target(target)] if target is not None else list(study.targets)
    from kinrel.reliability.problem import Problem

    return [Problem(study.errors, t.q, study.tolerance, t.name) for t in targets]


def assess(study: Any, *, target: str | None = None, method: str | None = None,
           progress: Callable[[dict], Any] | None = None, **options: Any) -> list[ReliabilityResult]:
    """Run the study's estimator (or ``method``) on each target; options (None: not given) override the study's."""
    opts = dict(study.estimator)
    m = method or opts.pop("method", "analytic")
    opts.pop("method", None)
    opts.update({k: v for k, v in options.items() if v is not None})
    out = []
    for p in problems(study, target):
        out.append(estimate(p, m, progress=progress, **opts) if progress is not None else estimate(p, m, **opts))
    return out
