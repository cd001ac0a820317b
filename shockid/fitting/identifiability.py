"""Which parameters the tests can determine: the free-set chooser and the identifiable combinations.

Everything here is linear algebra on the Jacobian ``J`` of the model forces with respect to the
scaled variables ``theta`` (log of a positive parameter, so a column is the force's response to a
relative change; value / scale of a linear one), from :meth:`FitProblem.model_forces`.

- The predicted covariance of ``theta`` for a given force noise ``sigma_i`` [N] per test is the
  sandwich of the fit's weighted least squares, ``(J^T W J)^-1 (sum_i sigma_i^2 J_i^T W_i^2 J_i)
  (J^T W J)^-1`` (``W_i``: the squared residual weights of test ``i``), which is the inverse Fisher
  information when the weights match the noise.
- The chooser (:func:`choose_free_set`) walks the candidates in order of preference and keeps one
  only if the normalised Jacobian of the kept set stays well conditioned (smallest relative singular
  value above ``min_singular_value``): a subset selection, like QR with column pivoting but with the
  physics' preference deciding ties. It then drops, one by one, the kept parameter whose predicted
  relative standard error is largest while that exceeds ``max_relative_stderr``.
- :func:`identifiable_combinations` reads the right singular vectors of the weighted Jacobian at a
  fit's solution as power laws of the parameters (``stack[0]^3 / outer_radius^4``), each with its
  standard error, and the value each parameter would take with the others held at their start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shockid.core.params import flatten
from shockid.fitting.free import FORCE_OFFSET
from shockid.fitting.loops import SineLoop
from shockid.fitting.start import GAS, ROD, noise_level

NOISE_FLOOR = 1e-3  # lowest noise (NRMSE) assumed: a model never matches a real damper better
MAX_EXPONENT_DENOMINATOR = 6  # exponents of a combination are read as ratios of integers up to this


@dataclass(frozen=True)
class Thresholds:
    """When a candidate is fixed: a relative singular value of the normalised Jacobian below
    ``min_singular_value``, or a predicted relative standard error above ``max_relative_stderr``."""

    min_singular_value: float = 1e-3
    max_relative_stderr: float = 0.5


def candidate_free(loops: list[SineLoop], parameters, derived: dict | None = None,
                   conditions: list[dict] | None = None, known=()) -> tuple[str, ...]:
    """The candidate free set of a parameter set, in order of preference (names every topology has):
    the gas charge (unless stated, per test or in ``known``), friction, bleeds, preloads, stacks, entrained air, the
    load-cell offset when the start found one, and the rod diameter when the tests span gas charges."""
    flat = flatten(parameters)
    conditions = conditions or [{} for _ in loops]
    stated = {name for c in conditions for name in c} | set(known)
    names = [GAS, "friction.coulomb_force"]
    for part in ("bleed_area", "preload", "stack"):
        for valve in ("rebound_valve", "compression_valve"):
            names.append(f"{valve}.{part}")
    names.append("oil.entrained_air")
    offset = (derived or {}).get(FORCE_OFFSET, {}).get("value", 0.0)
    if offset:
        names.append(FORCE_OFFSET)
    charges = {c.get(GAS) for c in conditions if GAS in c}
    if len(charges) > 1:
        names.append(ROD)
    return tuple(n for n in names if n not in stated and (n == FORCE_OFFSET or n in flat or f"{n}[0]" in flat))


def whitened_blocks(problem, theta: np.ndarray | None = None) -> tuple[list[np.ndarray], np.ndarray]:
    """Per test, the Jacobian of the model force [N per unit theta] at ``theta`` (default: the start),
    and the model forces' residuals against the measured ones [N], concatenated."""
    theta = np.zeros(problem.theta_size) if theta is None else np.asarray(theta, dtype=float)
    parts = problem.model_forces(theta)
    residual = np.concatenate([force - loop.force for (force, _), loop in zip(parts, problem.loops)])
    return [jac for _, jac in parts], residual


def predicted_covariance(jacobians: list[np.ndarray], weights, sigmas) -> np.ndarray:
    """Covariance of theta from per-test Jacobians [N per theta], residual weights [1/N] and
    force noise [N] of the points (each per test or per point; the sandwich of the module
    docstring); infinite where ``J^T W J`` is singular."""
    n = jacobians[0].shape[1]
    information = np.zeros((n, n))
    middle = np.zeros((n, n))
    for J, w, s in zip(jacobians, weights, sigmas):
        w2 = np.broadcast_to(np.asarray(w, dtype=float) ** 2, (J.shape[0],))
        s2 = np.broadcast_to(np.asarray(s, dtype=float) ** 2, (J.shape[0],))
        information += (J * w2[:, None]).T @ J
        middle += (J * (w2 ** 2 * s2)[:, None]).T @ J
    try:
        inverse = np.linalg.inv(information)
    except np.linalg.LinAlgError:
        return np.full((n, n), np.inf)
    if not np.all(np.isfinite(inverse)):
        return np.full((n, n), np.inf)
    return inverse @ middle @ inverse


def relative_stderr(problem, covariance: np.ndarray) -> np.ndarray:
    """Standard error of each variable relative to its value (log variables: the theta standard error
    itself; linear ones over max(|value|, scale))."""
    out = np.sqrt(np.clip(np.diag(covariance), 0, None))
    for k in range(problem.theta_size):
        f = problem.theta_parameter(k)
        if not f.log:
            out[k] = out[k] * f.scale / max(abs(f.reference), f.scale)
    return out


def force_noise(loops: list[SineLoop]) -> np.ndarray:
    """Force noise [N] of each loop: :func:`~shockid.fitting.start.noise_level` times its max |F|,
    at least ``NOISE_FLOOR`` of it."""
    return np.array([max(noise_level([loop]), NOISE_FLOOR) * np.max(np.abs(loop.force)) for loop in loops])


def _relative_singular_values(columns: np.ndarray) -> np.ndarray:
    norms = np.linalg.norm(columns, axis=0)
    if np.any(norms == 0):
        return np.zeros(columns.shape[1])
    singular = np.linalg.svd(columns / norms, compute_uv=False)
    return singular / singular[0]


def _partners(columns: np.ndarray, k: int, kept: list[int], names: list[str]) -> list[str]:
    """The kept parameters that column ``k`` is most nearly a combination of (largest shares)."""
    if not kept:
        return []
    basis = columns[:, kept] / np.linalg.norm(columns[:, kept], axis=0)
    target = columns[:, k] / np.linalg.norm(columns[:, k])
    coefficients, *_ = np.linalg.lstsq(basis, target, rcond=None)
    order = np.argsort(-np.abs(coefficients))
    return [names[kept[i]] for i in order[:3] if abs(coefficients[i]) > 0.1 * np.max(np.abs(coefficients))]


def choose_free_set(loops: list[SineLoop], parameters, candidates=None, settings=None, *,
                    thresholds: Thresholds = Thresholds(), derived: dict | None = None,
                    conditions: list[dict] | None = None):
    """Reduce ``candidates`` (default :func:`candidate_free`) to the parameters the loops determine,
    from the Jacobian at ``parameters`` (the start). Returns ``(free names, report)``; the report
    lists every candidate with ``kept``, ``relative_stderr`` (predicted at the loops' noise) and,
    for a fixed one, ``reason``; and the ``noise_N`` assumed per test."""
    from shockid.fitting.problem import FitProblem

    candidates = tuple(candidates) if candidates is not None else candidate_free(loops, parameters, derived,
                                                                                 conditions)
    options = {"settings": settings} if settings is not None else {}
    if conditions:
        options["conditions"] = conditions
    problem = FitProblem(loops, initial=parameters, free=candidates, **options)
    names = problem.theta_names()
    jacobians, _ = whitened_blocks(problem)
    weights = problem.residual_weights()
    sigmas = force_noise(loops)
    point_sigmas = [s / np.sqrt(loop.point_counts) for loop, s in zip(loops, sigmas)]
    stacked = np.vstack([J / s[:, None] for J, s in zip(jacobians, point_sigmas)])  # whitened: unit noise per row
    by_name = {name: k for k, name in enumerate(names)}
    order = [by_name[n] for n in _theta_order(problem, candidates)]
    kept: list[int] = []
    entries: dict[str, dict] = {}
    for k in order:
        trial = kept + [k]
        smallest = float(_relative_singular_values(stacked[:, trial])[-1])
        if smallest < thresholds.min_singular_value:
            partners = _partners(stacked, k, kept, names)
            entries[names[k]] = {"kept": False, "relative_singular_value": smallest,
                                 "reason": f"its effect on the force is (nearly) a combination of "
                                           f"{', '.join(partners) or 'the others'} (relative singular value "
                                           f"{smallest:.1e} < {thresholds.min_singular_value:g})"}
        else:
            kept.append(k)
    while kept:
        covariance = predicted_covariance([J[:, kept] for J in jacobians], weights, point_sigmas)
        rel = relative_stderr(_Subset(problem, kept), covariance)
        worst = int(np.argmax(rel))
        if not rel[worst] > thresholds.max_relative_stderr:
            break
        k = kept.pop(worst)
        entries[names[k]] = {"kept": False, "relative_stderr": float(rel[worst]),
                             "reason": f"predicted standard error {100 * rel[worst]:.0f} % of its value "
                                       f"(above {100 * thresholds.max_relative_stderr:.0f} %) at the noise of "
                                       "these tests"}
    if kept:
        for k, r in zip(kept, rel):
            entries[names[k]] = {"kept": True, "relative_stderr": float(r)}
    free = tuple(problem.theta_parameter(k).name for k in sorted(kept, key=order.index))
    report = {"candidates": list(candidates), "free": list(free),
              "fixed": {n: e["reason"] for n, e in entries.items() if not e["kept"]},
              "parameters": {n: entries[n] for n in names if n in entries},
              "noise_N": {loop.name: float(s) for loop, s in zip(loops, sigmas)},
              "thresholds": {"min_singular_value": thresholds.min_singular_value,
                             "max_relative_stderr": thresholds.max_relative_stderr}}
    return free, report


def _theta_order(problem, candidates) -> list[str]:
    """Theta names in the candidates' order of preference (the offset is placed last by the problem)."""
    names = problem.theta_names()
    return sorted(names, key=lambda n: list(candidates).index(n.split("@")[0]))


class _Subset:
    """The columns ``kept`` of a problem, as :func:`relative_stderr` reads them."""

    def __init__(self, problem, kept: list[int]):
        self.problem, self.kept = problem, kept
        self.theta_size = len(kept)

    def theta_parameter(self, k: int):
        return self.problem.theta_parameter(self.kept[k])


# --- identifiable combinations ------------------------------------------------------------------
def _exponents(vector: np.ndarray) -> tuple[np.ndarray, int]:
    """A singular vector scaled to (near) small integers: the multiplier of the unit-max vector
    up to ``MAX_EXPONENT_DENOMINATOR`` that rounds best, and the rounded exponents."""
    unit = vector / vector[np.argmax(np.abs(vector))]
    significant = np.abs(unit) > 0.1
    best = min(range(1, MAX_EXPONENT_DENOMINATOR + 1),
               key=lambda m: (np.max(np.abs(m * unit[significant] - np.round(m * unit[significant]))) > 0.15, m))
    return np.where(significant, np.round(best * unit), 0.0), best


def _power_law(names: list[str], exponents: np.ndarray, log: list[bool]) -> str:
    """``a^3 b / c^4`` (log variables) and ``+ 2 d`` (linear ones) from integer exponents."""
    top, bottom, linear = [], [], []
    for name, e, is_log in zip(names, exponents, log):
        if e == 0:
            continue
        power = "" if abs(e) == 1 else f"^{abs(e):g}"
        if not is_log:
            linear.append(f"{e:+g} {name}")
        elif e > 0:
            top.append(name + power)
        else:
            bottom.append(name + power)
    text = " ".join(top) or ("1" if bottom else "")
    if bottom:
        text += " / " + (bottom[0] if len(bottom) == 1 else "(" + " ".join(bottom) + ")")
    return " ".join([text] + linear).strip()


def identifiable_combinations(result, thresholds: Thresholds = Thresholds()) -> list[dict]:
    """The combinations of the free parameters that a fit determines, best first.

    For each right singular vector ``u`` of the weighted Jacobian at the solution (columns: log of
    each positive parameter, value / scale of a linear one): ``combination`` (a power law, from
    ``u`` scaled to small integer exponents), ``exponents`` (per parameter), ``relative_stderr``
    (of the combination: ``s / singular value`` times the scale of the exponents, ``s`` the
    residual RMS), ``identifiable`` (below ``thresholds.max_relative_stderr``), and ``implied``:
    the value of each parameter in it with the others held at their start values.
    """
    problem = result.problem
    jacobians, _ = whitened_blocks(problem, result.theta)
    weights = problem.residual_weights()
    J = np.vstack([jac * w[:, None] for jac, w in zip(jacobians, weights)])
    r = np.concatenate([(t.model_force - t.measured_force) * w for t, w in zip(result.tests, weights)])
    m, n = J.shape
    s = math.sqrt(float(r @ r) / max(m - n, 1))
    _, singular, vt = np.linalg.svd(J, full_matrices=False)
    names = problem.theta_names()
    params = [problem.theta_parameter(k) for k in range(n)]
    out = []
    for value, u in zip(singular, vt):
        exponents, multiplier = _exponents(u)
        scale = multiplier / np.max(np.abs(u))  # the exponents are u times this
        stderr = s / value * scale if value > 0 else math.inf
        combined = float(exponents @ result.theta)  # log of the combination over its value at the start
        implied = {}
        for k in np.flatnonzero(exponents):
            theta_k = combined / exponents[k]
            implied[names[k]] = float(params[k].value(theta_k))
        out.append({"combination": _power_law(names, exponents, [p.log for p in params]),
                    "exponents": {names[k]: float(exponents[k]) for k in np.flatnonzero(exponents)},
                    "singular_vector": {names[k]: float(u[k]) for k in range(n)},
                    "relative_stderr": float(stderr), "identifiable": bool(stderr < thresholds.max_relative_stderr),
                    "implied": implied})
    return out
