"""Parameter identification: FitProblem (sine loops, free parameters) -> least squares -> FitResult.

Residual of test ``i`` at phase ``k``: ``sqrt(w_i / N_i) (F_model - F_measured) / max|F_measured|``,
so every test counts by its weight whatever its force level or sample count, and the cost is the
weighted sum of squared NRMSEs. The model runs single shooting from rest at mid-stroke, the
start-up cycle discarded; the Jacobian comes from forward sensitivities (:mod:`fit_sensitivity`).

Solvers: ``"trf"`` (scipy's trust-region reflective least squares, Levenberg-Marquardt-like,
with bounds) and ``"ipopt"`` (IPOPT with the Gauss-Newton Hessian ``J^T J``); ``"periodic"`` (the
default, :func:`default_method`) is trf on the periodic collocation loops of
:mod:`shockid.fitting.periodic_loop` instead of the simulations from rest, and ``"nlp"`` the
full-space NLP of :mod:`shockid.fitting.periodic`. An
integrator (or Newton) failure at a trial point is counted and answered with a finite penalty residual.

Known conditions per test (``conditions``: the gas charge, clicker settings or temperature of each
test) are held at their values in that test and are not fitted. Priors (``priors``: name ->
``(value, sd)`` in SI) make the fit a MAP estimate: one residual ``(value - prior) / sd`` per
fitted variable they name is appended after the tests' residuals.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from shockid.dampers.registry import default_parameters, model_class, topology_of
from shockid.core.errors import InputError, ParameterError, ShockidError
from shockid.fitting.loops import SineLoop
from shockid.fitting.free import FreeParameter, apply_free, resolve_free
from shockid.fitting.loop_model import loop_sensitivity
from shockid.core.params import flatten, with_values
from shockid.simulation.parallel import parallel_map
from shockid.simulation.rig import DamperRig
from shockid.simulation.settings import SolverSettings, call_quietly
from shockid.simulation.symbolic import structure_of

SOLVERS = ("trf", "ipopt", "nlp", "periodic")
FAILURE_RESIDUAL = 10.0  # residual of every sample when the integrator fails: far above any fit's


@dataclass
class FitProblem:
    """What to fit: measured loops, the starting parameter set, free/fixed/per-test parameters."""

    loops: list[SineLoop]
    initial: object = field(default_factory=default_parameters)  # a parameter set of any topology
    free: tuple[str, ...] | None = None  # None: the topology's default free set
    fixed: dict[str, float] = field(default_factory=dict)
    per_test: tuple[str, ...] = ()
    settings: SolverSettings = field(default_factory=lambda: SolverSettings(rtol=1e-7, atol=1e-9))
    discard_cycles: int = 1
    conditions: list[dict] = field(default_factory=list)  # per test: {name: SI value} held for that test
    priors: dict[str, tuple[float, float]] = field(default_factory=dict)  # name -> (value, sd) in SI

    def __post_init__(self) -> None:
        if not self.loops:
            raise InputError("a fit needs at least one test")
        names = [loop.name for loop in self.loops]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise InputError(f"two tests are both named '{repeated[0]}': every test needs its own name")
        if self.free is None:
            self.free = model_class(topology_of(self.initial)).default_free
        _check_free_and_fixed(self.free, self.fixed)
        if self.conditions and len(self.conditions) != len(self.loops):
            raise InputError(f"{len(self.conditions)} sets of known conditions for {len(self.loops)} tests")
        self.conditions = [dict(c) for c in self.conditions] or [{} for _ in self.loops]
        _check_free_and_set(self.free, self.conditions, [loop.name for loop in self.loops])
        self.start = with_values(self.initial, self.fixed)
        self.free_parameters = tuple(resolve_free(self.start, self.free, self.per_test))
        if not self.free_parameters:
            raise InputError("no free parameters: name some with --free NAME,... (or free=...)")
        self.damper_free = tuple(f for f in self.free_parameters if f.entries)
        flat = flatten(self.start)
        self.names, self.base = tuple(flat), np.array(list(flat.values()))
        self.structure = structure_of(self.start)
        self.test_starts, self.bases = [], []  # per test: the start with its known conditions applied
        for loop, known in zip(self.loops, self.conditions):
            try:
                test_start = with_values(self.start, known)
                test_flat = flatten(test_start)
                if tuple(test_flat) != self.names:
                    raise ParameterError("a known condition may not change the number of entries of a tuple")
                DamperRig(test_start, self.settings).check_stroke(-loop.amplitude, loop.amplitude)
            except (InputError, ParameterError) as err:
                raise InputError(f"{loop.name}: {err}") from None
            self.test_starts.append(test_start)
            self.bases.append(np.array(list(test_flat.values())))
        self._grids = [loop.model_grid() for loop in self.loops]
        self._layout = self._theta_layout()
        self.prior_terms, self.unused_priors = self._prior_terms()

    @cached_property
    def _models(self) -> list:
        """The single-shooting sensitivity integrators, one per test (built, and compiled, on first use)."""
        transforms = tuple(f.transform() for f in self.damper_free)
        return [loop_sensitivity(self.structure, transforms, grid, self.discard_cycles, self.settings)
                for grid, _ in self._grids]

    def _theta_layout(self) -> np.ndarray:
        """Index into the global theta of each (test, free parameter): shared ones once, per-test ones per test."""
        layout = np.zeros((len(self.loops), len(self.free_parameters)), dtype=int)
        k = 0
        for j, f in enumerate(self.free_parameters):
            if f.per_test:
                layout[:, j] = np.arange(k, k + len(self.loops))
                k += len(self.loops)
            else:
                layout[:, j] = k
                k += 1
        return layout

    def _prior_terms(self) -> tuple[list[tuple[int, float, float]], list[str]]:
        """``(theta index, prior value, sd)`` of every fitted variable with a prior (a per-test
        parameter: one per test), and the names of priors on parameters that are not fitted."""
        by_name = {f.name: j for j, f in enumerate(self.free_parameters)}
        terms, unused = [], []
        for name, (value, sd) in self.priors.items():
            if not (np.isfinite(value) and np.isfinite(sd) and sd > 0):
                raise ParameterError(f"prior on {name}: {value:g} +- {sd:g} needs a finite value and a positive "
                                     "standard deviation")
            if name not in by_name:
                unused.append(name)
                continue
            f = self.free_parameters[by_name[name]]
            if len(f.entries) > 1:
                raise ParameterError(f"prior on {name}: a whole tuple is fitted as one factor; put the prior "
                                     "on one entry, or free entries one by one")
            for k in sorted(set(self._layout[:, by_name[name]])):
                terms.append((int(k), float(value), float(sd)))
        return terms, unused

    def prior_residuals(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Prior residuals ``(value(theta) - prior) / sd`` and their Jacobian rows (rows x theta)."""
        r = np.zeros(len(self.prior_terms))
        J = np.zeros((len(self.prior_terms), self.theta_size))
        for row, (k, value, sd) in enumerate(self.prior_terms):
            f = self.theta_parameter(k)
            current = float(f.value(theta[k]))
            r[row] = (current - value) / sd
            J[row, k] = (current if f.log else f.scale) / sd
        return r, J

    @property
    def theta_size(self) -> int:
        return int(self._layout.max()) + 1 if self.free_parameters else 0

    def theta_names(self) -> list[str]:
        names = [""] * self.theta_size
        for i, loop in enumerate(self.loops):
            for j, f in enumerate(self.free_parameters):
                names[self._layout[i, j]] = f"{f.name}@{loop.name}" if f.per_test else f.name
        return names

    def theta_parameter(self, k: int) -> FreeParameter:
        j = int(np.argwhere(self._layout == k)[0, 1])
        return self.free_parameters[j]

    def theta_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        bounds = np.array([self.theta_parameter(k).theta_bounds() for k in range(self.theta_size)])
        return bounds[:, 0], bounds[:, 1]

    # --- model evaluation -------------------------------------------------------------------
    def model_forces(self, theta: np.ndarray, models=None) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per test: model force at each kept sample [N] (plus the load-cell offset, if free) and its
        Jacobian (samples x theta), by single shooting or by ``models`` (one per test, e.g. the
        periodic loops of :func:`shockid.fitting.periodic_loop.periodic_models`)."""
        nd = len(self.damper_free)
        models = self._models if models is None else models
        offsets = self.force_offsets(theta)

        def one(i):
            (_, inverse), model = self._grids[i], models[i]
            force, jac = model.evaluate(theta[self._layout[i, :nd]], self.bases[i],
                                        self.loops[i].amplitude, self.loops[i].frequency)
            force, jac = np.asarray(force).ravel()[inverse] + offsets[i], np.asarray(jac)[inverse]
            full = np.zeros((force.size, self.theta_size))
            full[:, self._layout[i, :nd]] = jac
            if nd < len(self.free_parameters):
                full[:, self._layout[i, nd]] += self.free_parameters[nd].scale
            return force, full

        return call_quietly(parallel_map, one, range(len(models)))

    def force_offsets(self, theta: np.ndarray) -> np.ndarray:
        """Load-cell offset [N] of each test (zeros unless ``rig.force_offset`` is free)."""
        nd = len(self.damper_free)
        if nd == len(self.free_parameters):
            return np.zeros(len(self.loops))
        return np.array([self.free_parameters[nd].value(theta[self._layout[i, nd]]) for i in range(len(self.loops))])

    def residual_weights(self) -> list[np.ndarray]:
        """Per test, each point's residual factor ``sqrt(w n_k / N) / max|F|`` (``n_k`` the samples the
        point stands for, ``N`` the test's samples: 1 and the point count unless phase-averaged)."""
        return [np.sqrt(loop.weight * loop.point_counts / loop.raw_samples) / np.max(np.abs(loop.force))
                for loop in self.loops]

    def parameters_at(self, theta: np.ndarray, test: int = 0):
        """The full parameter set at ``theta`` (per-test parameters and known conditions as for ``test``)."""
        values = np.array(apply_free(self.bases[test], [f.transform() for f in self.free_parameters],
                                     list(theta[self._layout[test]])), dtype=float)
        changed = np.flatnonzero(values != self.bases[test])  # setting every entry costs ~0.2 s
        return with_values(self.test_starts[test], {self.names[k]: values[k] for k in changed})


def _check_free_and_fixed(free, fixed) -> None:
    """A parameter cannot be both fixed and free (a tuple and its entries count as one)."""
    def base(name: str) -> str:
        return name.split("[")[0]

    clash = sorted({base(n) for n in fixed} & {base(n) for n in free})
    if clash:
        raise ParameterError(f"{clash[0]} is both fixed and free: leave it out of the free parameters "
                             "(or do not fix it)")


def _check_free_and_set(free, conditions, tests) -> None:
    """A parameter known in a test (its ``set``) cannot also be fitted."""
    free_bases = {n.split("[")[0] for n in free}
    for known, test in zip(conditions, tests):
        clash = sorted({n.split("[")[0] for n in known} & free_bases)
        if clash:
            raise ParameterError(f"{clash[0]} is set for test {test} and also named free: a known condition is "
                                 "not fitted (leave it out of the free parameters, or out of the test's set)")


class _Objective:
    """Residuals and Jacobian with a small cache of recent points and failure accounting."""

    CACHE_SIZE = 8  # IPOPT asks for cost, gradient and Hessian at alternating points

    def __init__(self, problem: FitProblem, progress=None, models=None):
        self.problem = problem
        self.progress = progress
        self.models = models
        self.size = sum(loop.samples for loop in problem.loops)  # residuals of the tests (priors follow)
        self.weights = problem.residual_weights()
        self.failures = 0
        self.evaluations = 0
        self._cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def evaluate(self, theta: np.ndarray):
        key = theta.tobytes()
        if key not in self._cache:
            self.evaluations += 1
            try:
                parts = self.problem.model_forces(theta, self.models)
                r = np.concatenate([(force - loop.force) * w for (force, _), loop, w
                                    in zip(parts, self.problem.loops, self.weights)])
                J = np.vstack([jac * w[:, None] for (_, jac), w in zip(parts, self.weights)])
                if not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
                    raise RuntimeError("non-finite model output")
            except RuntimeError:
                self.failures += 1
                r = np.full(self.size, FAILURE_RESIDUAL)
                J = np.zeros((r.size, theta.size))
            if self.problem.prior_terms:
                r_prior, J_prior = self.problem.prior_residuals(theta)
                r, J = np.concatenate([r, r_prior]), np.vstack([J, J_prior])
            if len(self._cache) >= self.CACHE_SIZE:
                self._cache.pop(next(iter(self._cache)))
            self._cache[key] = (r, J)
            if self.progress is not None:
                self.progress(self.evaluations, float(r @ r))
        return self._cache[key]

    def residual(self, theta):
        return self.evaluate(np.asarray(theta, dtype=float))[0]

    def jacobian(self, theta):
        return self.evaluate(np.asarray(theta, dtype=float))[1]


def _solve_trf(objective: _Objective, theta0, lower, upper, max_iterations: int):
    from scipy.optimize import least_squares

    sol = least_squares(objective.residual, theta0, jac=objective.jacobian, bounds=(lower, upper),
                        method="trf", x_scale="jac", ftol=1e-12, xtol=1e-10, gtol=1e-10,
                        max_nfev=max_iterations)
    return sol.x, sol.status > 0, int(sol.njev), sol.message


def _gauss_newton_callbacks(objective: _Objective, n: int):
    """CasADi callbacks: objective 0.5 |r|^2 with gradient J^T r, and the Gauss-Newton Hessian J^T J."""
    import casadi as ca

    class Part(ca.Callback):
        def __init__(self, name, n_in, shape, value):
            ca.Callback.__init__(self)
            self._n_in, self._shape, self._value = n_in, shape, value
            self.construct(name, {"enable_fd": False})

        def get_n_in(self):
            return self._n_in

        def get_n_out(self):
            return 1

        def get_sparsity_in(self, i):
            return ca.Sparsity.dense(n, 1) if i == 0 else ca.Sparsity.dense(1, 1)

        def get_sparsity_out(self, i):
            return ca.Sparsity.dense(*self._shape)

        def eval(self, args):
            r, J = objective.evaluate(np.asarray(args[0]).ravel())
            return [self._value(r, J)]

    class Cost(Part):
        def __init__(self):
            self.gradient = Part("gn_gradient", 2, (1, n), lambda r, J: (J.T @ r)[None, :])
            Part.__init__(self, "gn_cost", 1, (1, 1), lambda r, J: 0.5 * float(r @ r))

        def has_jacobian(self):
            return True

        def get_jacobian(self, name, inames, onames, opts):
            return self.gradient

    hessian = Part("gn_hessian", 1, (n, n), lambda r, J: J.T @ J)
    return Cost(), hessian


def _solve_ipopt(objective: _Objective, theta0, lower, upper, max_iterations: int):
    import casadi as ca

    n = theta0.size
    cost, hessian = _gauss_newton_callbacks(objective, n)
    x, p = ca.MX.sym("theta", n), ca.MX.sym("p", 0)
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", 0)
    f = cost(x)
    options = {
        "grad_f": ca.Function("grad_f", [x, p], [f, cost.gradient(x, f).T]),
        "hess_lag": ca.Function("hess_lag", [x, p, lam_f, lam_g], [ca.triu(lam_f * hessian(x))]),
        "ipopt.print_level": 0, "print_time": False, "ipopt.tol": 1e-10, "ipopt.max_iter": max_iterations,
        "ipopt.sb": "yes", "calc_lam_p": False,
    }
    solver = ca.nlpsol("fit", "ipopt", {"x": x, "f": f}, options)
    lbx = np.where(np.isfinite(lower), lower, -1e20)
    ubx = np.where(np.isfinite(upper), upper, 1e20)
    sol = solver(x0=np.clip(theta0, lbx, ubx), lbx=lbx, ubx=ubx)
    stats = solver.stats()
    return (np.asarray(sol["x"]).ravel(), bool(stats["success"]), int(stats.get("iter_count", 0)),
            stats["return_status"])


def _strictly_inside(theta, lower, upper, margin: float = 1e-3):
    """Move a start off its bounds (by ``margin`` of the range, at most 0.1): trust-region
    reflective scaling stalls on a variable that starts exactly at a bound."""
    span = np.where(np.isfinite(upper - lower), upper - lower, 1.0)
    step = np.minimum(margin * span, 0.1)
    return np.clip(theta, lower + step, upper - step)


def default_method(problem: FitProblem) -> str:
    """``"periodic"``, or ``"trf"`` where the model has a thermal state (its temperature drifts
    from cycle to cycle, so the loop is not periodic)."""
    from shockid.simulation.symbolic import symbolic_rig

    return "trf" if symbolic_rig(*problem.structure).model.thermal_state else "periodic"


def fit(problem: FitProblem, method: str | None = None, theta0: np.ndarray | None = None, multistart: int = 0,
        seed: int = 0, max_iterations: int = 100, progress=None, no_cavitation: bool = False):
    """Fit ``problem`` by least squares (see the module docstring). ``multistart`` extra starts are
    drawn (seeded) within +-0.3 of the start in the scaled variables (+-30 % in log space);
    ``progress(evaluation, cost)`` is called after each model evaluation (not by ``"nlp"``).
    ``"nlp"`` is the periodic multiple-shooting NLP of :mod:`shockid.fitting.periodic`;
    ``no_cavitation`` (``"nlp"`` only) keeps the chamber pressures above the vapour pressure."""
    from shockid.fitting.result import FitResult

    method = default_method(problem) if method is None else method
    if method not in SOLVERS:
        raise InputError(f"unknown fit method '{method}' (choose {' or '.join(SOLVERS)})")
    if multistart < 0:
        raise InputError(f"multistart = {multistart}: the number of extra starts cannot be negative")
    lower, upper = problem.theta_bounds()
    start = np.zeros(problem.theta_size) if theta0 is None else np.asarray(theta0, dtype=float)
    start = _strictly_inside(start, lower, upper)
    starts = [start]
    rng = np.random.default_rng(seed)
    for _ in range(multistart):
        starts.append(_strictly_inside(start + rng.uniform(-0.3, 0.3, start.size), lower, upper))
    if method == "nlp":
        from shockid.fitting.periodic import fit_periodic

        return fit_periodic(problem, starts, lower, upper, max_iterations, no_cavitation)
    solve = _solve_ipopt if method == "ipopt" else _solve_trf
    models = None
    if method == "periodic":
        from shockid.fitting.periodic_loop import periodic_models

        models = periodic_models(problem)
    objective = _Objective(problem, progress, models)
    t0 = time.perf_counter()
    best = None
    for s in starts:
        try:
            theta, converged, iterations, message = solve(objective, s, lower, upper, max_iterations)
        except ShockidError:
            raise
        except Exception as err:  # a solver crash is reported, never propagated as a traceback
            theta, converged, iterations, message = s, False, 0, f"solver failed: {err}"
        cost = float(np.sum(objective.residual(theta) ** 2))
        if best is None or cost < best[0]:
            best = (cost, theta, converged, iterations, message)
    _, theta, converged, iterations, message = best
    wall = time.perf_counter() - t0
    return FitResult.from_solution(problem, objective, theta, converged, iterations, str(message), wall, method)
