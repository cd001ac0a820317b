"""What a fit returns: estimates with standard errors, correlations, identifiability, per-test errors.

Standard errors are the square roots of the diagonal of the linearised covariance of the scaled
variables, ``s^2 (J^T J)^-1`` generalised to a noise variance per test (see :func:`_covariance`),
mapped to physical units by the delta method.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shockid.core.errors import IntegratorError

CORRELATION_WARNING = 0.95
CONDITION_WARNING = 1e8
SINGULAR_TOLERANCE = 1e-10  # singular values of J below this share of the largest are taken as zero


def _covariance(J: np.ndarray, r: np.ndarray, blocks: list[int],
                prior_rows: int = 0) -> tuple[np.ndarray, np.ndarray, float]:
    """Covariance of theta, its standard errors and the condition number of J.

    Each test (a block of ``blocks[i]`` residuals) has its own noise variance ``s_i^2``, estimated
    from its residuals: the weighted residuals of a quiet high-force test and of a noisy low-force
    one do not share a noise level. The covariance of the least-squares estimate is then the
    sandwich ``(J^T J)^-1 (sum_i s_i^2 J_i^T J_i) (J^T J)^-1``, which is ``s^2 (J^T J)^-1`` when all
    tests are alike. ``(J^T J)^-1`` comes from the SVD of J: directions of (numerically) zero
    singular value are left out, and every parameter loading on one gets an infinite standard
    error (the data do not determine it).

    The last ``prior_rows`` rows of a MAP fit are prior residuals ``(theta - prior) / sd``: a block of
    known unit variance, which adds ``J_p^T J_p`` to the middle (and to ``J^T J`` through J).
    """
    m, n = J.shape
    if n == 0:
        return np.zeros((0, 0)), np.zeros(0), 1.0
    _, singular, vt = np.linalg.svd(J, full_matrices=False)
    condition = float(singular[0] / singular[-1]) if singular[-1] > 0 else float("inf")
    kept = singular > SINGULAR_TOLERANCE * singular[0] if singular[0] > 0 else np.zeros(n, dtype=bool)
    inverse = (vt[kept].T / singular[kept] ** 2) @ vt[kept]  # (J^T J)^-1 on the determined directions
    data_rows = m - prior_rows
    dof_share = max(1.0 - n / data_rows, 1.0 / data_rows) if data_rows else 1.0
    middle = np.zeros((n, n))
    start = 0
    for size in blocks:
        rows = slice(start, start + size)
        variance = float(r[rows] @ r[rows]) / (size * dof_share)
        middle += variance * J[rows].T @ J[rows]
        start += size
    if prior_rows:
        middle += J[start:].T @ J[start:]
    covariance = inverse @ middle @ inverse
    stderr = np.sqrt(np.clip(np.diag(covariance), 0, None))
    stderr[np.any(np.abs(vt[~kept]) > 1e-3, axis=0)] = np.inf
    return covariance, stderr, condition


@dataclass(frozen=True)
class Estimate:
    """One fitted value with its standard error and the range it was allowed to move in."""

    value: float
    stderr: float
    unit: str
    initial: float
    lower: float
    upper: float

    def as_dict(self) -> dict:
        return {"value": self.value, "stderr": self.stderr, "unit": self.unit, "initial": self.initial,
                "lower": self.lower, "upper": self.upper}


@dataclass(frozen=True)
class LoopErrors:
    """How well the model reproduces one test: NRMSE over its samples, peak errors of its binned loop."""

    name: str
    file: str
    nrmse: float
    peak_error_compression_pct: float
    peak_error_rebound_pct: float
    amplitude: float
    frequency: float
    phase: np.ndarray = field(repr=False)  # [cycles] of each sample
    displacement: np.ndarray = field(repr=False)
    velocity: np.ndarray = field(repr=False)
    measured_force: np.ndarray = field(repr=False)
    model_force: np.ndarray = field(repr=False)

    def as_dict(self) -> dict:
        return {"file": self.file or self.name, "nrmse": self.nrmse,
                "peak_error_compression_pct": self.peak_error_compression_pct,
                "peak_error_rebound_pct": self.peak_error_rebound_pct}


def loop_errors(loop, model_force) -> LoopErrors:
    """NRMSE (RMS force error over the samples / max |measured|) and peak-force errors [%].

    For a phase-averaged loop the RMS is over the samples its points stand for: each point weighted by
    its count, plus the scatter of the samples about their bin's line (exact for a model straight
    within each bin), so the figure does not depend on the reduction. Peaks are taken from the
    phase-binned averages of the loop, so that noise does not bias them.
    """
    measured = loop.force
    counts = loop.point_counts
    squares = counts * (model_force - measured) ** 2
    if loop.scatter is not None:
        squares = squares + counts * loop.scatter ** 2
    nrmse = float(np.sqrt(np.sum(squares) / np.sum(counts)) / np.max(np.abs(measured)))
    measured_avg, model_avg = loop.averaged(), loop.averaged(values=model_force)

    def peak_error(model_peak, measured_peak):
        return float(100 * (model_peak - measured_peak) / abs(measured_peak)) if measured_peak else float("nan")

    return LoopErrors(
        name=loop.name, file=loop.source, nrmse=nrmse,
        peak_error_compression_pct=peak_error(np.nanmax(model_avg), np.nanmax(measured_avg)),
        peak_error_rebound_pct=peak_error(-np.nanmin(model_avg), -np.nanmin(measured_avg)),
        amplitude=loop.amplitude, frequency=loop.frequency, phase=loop.phase, displacement=loop.displacement,
        velocity=loop.peak_velocity * np.cos(2 * np.pi * loop.phase), measured_force=measured,
        model_force=np.asarray(model_force),
    )


@dataclass
class FitResult:
    """Outcome of :func:`shockid.fitting.problem.fit` (see the module docstring for the statistics)."""

    estimates: dict[str, Estimate]
    theta: np.ndarray
    theta_names: list[str]
    covariance: np.ndarray  # of theta
    correlation: np.ndarray
    tests: list[LoopErrors]
    parameters: object  # identified set (per-test values as for the first test)
    converged: bool
    message: str
    iterations: int
    evaluations: int
    failed_evaluations: int
    wall_time_s: float
    method: str
    free: tuple[str, ...]
    per_test: tuple[str, ...]
    warnings: list[str] = field(default_factory=list)
    problem: object = field(default=None, repr=False)
    priors: dict[str, tuple[float, float]] = field(default_factory=dict)  # used priors: name -> (value, sd), SI
    identifiability: dict | None = None  # filled by the free-set analysis, rendered by the report

    @property
    def status(self) -> str:
        return "converged" if self.converged else "not converged"

    @classmethod
    def from_solution(cls, problem, objective, theta, converged, iterations, message, wall, method):
        r, J = objective.evaluate(theta)
        n = J.shape[1]
        prior_terms = problem.prior_terms
        covariance, theta_stderr, condition = _covariance(J, r, [loop.samples for loop in problem.loops],
                                                          len(prior_terms))
        with np.errstate(invalid="ignore", divide="ignore"):
            correlation = np.nan_to_num(covariance / np.outer(theta_stderr, theta_stderr), posinf=0.0, neginf=0.0)
        names = problem.theta_names()
        lower, upper = problem.theta_bounds()
        warnings = []
        if n and condition > CONDITION_WARNING:
            warnings.append(f"J^T J is near-singular (condition number of J {condition:.2g}): "
                            "some free parameters are not identifiable from these tests")
        for a in range(n):
            for b in range(a + 1, n):
                if abs(correlation[a, b]) > CORRELATION_WARNING:
                    warnings.append(f"{names[a]} and {names[b]} are correlated ({correlation[a, b]:+.3f}): "
                                    "the tests cannot separate them")
        estimates = {}
        for k, name in enumerate(names):
            f = problem.theta_parameter(k)
            at_bound = (np.isfinite(lower[k]) and theta[k] - lower[k] < 1e-6) or upper[k] - theta[k] < 1e-6
            if at_bound:
                warnings.append(f"{name} is at a bound of its range [{f.lower:g}, {f.upper:g}] {f.unit}")
            estimates[name] = Estimate(float(f.value(theta[k])), float(f.stderr(theta[k], theta_stderr[k])),
                                       f.unit, float(f.reference), f.lower, f.upper)
        for name in problem.unused_priors:
            warnings.append(f"the prior on {name} is not used: {name} is not fitted")
        if objective.failures:
            warnings.append(f"the integrator failed at {objective.failures} trial point(s) (penalised)")
        if not converged:
            warnings.append(f"the fit did not converge: {message}")
        from shockid.fitting.loop_model import loop_forces

        identified = problem.parameters_at(theta)
        per_test = [problem.parameters_at(theta, i) for i in range(len(problem.loops))]
        try:
            forces = loop_forces(per_test, problem.loops, problem.settings, problem.discard_cycles)
        except IntegratorError as err:
            warnings.append(f"the model at the final parameters could not be simulated: {err}")
            forces = [np.full(loop.samples, np.nan) for loop in problem.loops]
        offsets = problem.force_offsets(theta)
        tests = [loop_errors(loop, force + offset) for loop, force, offset in zip(problem.loops, forces, offsets)]
        return cls(
            estimates=estimates, theta=np.asarray(theta), theta_names=names, covariance=covariance,
            correlation=correlation, tests=tests, parameters=identified,
            converged=converged, message=message, iterations=iterations, evaluations=objective.evaluations,
            failed_evaluations=objective.failures, wall_time_s=wall, method=method,
            free=tuple(problem.free), per_test=tuple(problem.per_test), warnings=warnings, problem=problem,
            priors={n: v for n, v in problem.priors.items()
                    if n not in problem.unused_priors},
        )

    def summary(self) -> dict:
        """The JSON summary of ``shockid fit --json``."""
        conditions = self.problem.conditions if self.problem is not None else [{} for _ in self.tests]
        return {
            "status": self.status,
            "parameters": {name: e.as_dict() for name, e in self.estimates.items()},
            "tests": [{**t.as_dict(), "name": t.name, "conditions": known}
                      for t, known in zip(self.tests, conditions)],
            "wall_time_s": self.wall_time_s,
            "iterations": self.iterations,
            "method": self.method,
            "priors": {n: {"value": v, "sd": sd} for n, (v, sd) in self.priors.items()},
            "warnings": self.warnings,
            **({"identifiability": self.identifiability} if self.identifiability else {}),
        }
