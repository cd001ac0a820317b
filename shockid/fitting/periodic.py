"""The fit as one sparse NLP: every test's loop as a periodic direct-collocation problem.

Each test's cycle, from its first sample phase ``phi_0`` to ``phi_0 + 1``, is cut into steps at
its sample phases (the loop's model grid), each sample interval subdivided into equal steps, about
``steps_per_cycle`` in all, spread by the curvature of the states of one CVODES simulation at the
start parameters (:func:`adaptive_mesh`: where the valves switch and the stroke reverses). On
every step, Radau IIA collocation (``DEGREE`` points, the
last at the step's end) in normalised time, the rates divided by the frequency as in
:meth:`SymbolicRig.sine_integrator`; the collocation states are decision variables, so the force at
every sample is an algebraic output of a state (no interpolation, no second integration).

Constraints, per test:

- the collocation equations (continuity is built in: a step starts where the last one ended);
- the stroke is not a variable: ``x = A sin(2 pi tau)`` exactly at every point;
- periodicity: the end of the last step equals the state at ``phi_0``, except for one row: with
  periodicity alone the oil mass (the pressure level) is free, so the oil mass at ``phi_0`` (at
  the stroke there: the rod's volume moves it) equals its value in the rest state at mid-stroke,
  replacing the periodicity row of the state that moves
  the mass most (the equations conserve the mass, so that row follows to discretisation accuracy);
- optional: chamber pressures (``model.pressures``) above the vapour pressure at every sample
  (``no_cavitation``), valve lifts (outputs ``*_lift``) below ``max_lift``, and ``clamp_radius <
  outer_radius`` of every valve whose radii are free.

The residuals are those of :class:`shockid.fitting.problem.FitProblem` (per-test weights, log
scaled free parameters, the load-cell offset, each test's known conditions, the priors' rows). IPOPT solves it with the exact constraint Jacobian
(assembled from one small SX Jacobian per collocation step, mapped, and placed by index), MUMPS and
the Gauss-Newton Hessian ``J_r^T J_r`` of the cost (constraint curvature left out;
``hessian="exact"`` for the full one); the cost is multiplied by ``COST_SCALE`` so that
IPOPT does not stop on feasibility with a cost of 1e-4. The states start from one CVODES
simulation at the start parameters (from rest, ``discard_cycles`` dropped), so the NLP starts
where single shooting does.

The standard errors come from the reduced Jacobian ``dr/dtheta`` of the *discretised periodic*
solution, by the implicit function theorem on the equality constraints
(``dz/dtheta = -G_z^-1 G_theta``), fed to the same sandwich covariance as the other methods
(:meth:`FitResult.from_solution`). The test errors in that result are recomputed by single
shooting (CVODES), as for every method.

Measured and rejected: multiple shooting with one CVODES call per sample interval (exact to the
integrator tolerance) took 23 s per constraint Jacobian for one test of 128 samples. With equal
steps the Radau defects fall only as about ``h^2.6`` (the smooth valve switches are sharp), and the
oil-mass row once used the stroke 0 instead of the stroke at ``phi_0``: together they put the
estimates on the 13 shipped reference tests up to 0.86 standard errors from single shooting's.
With the stroke in the mass row and the curvature-placed mesh, the periodic loop is within 1e-8 to
4e-6 (NRMSE) of CVODES's at rtol 1e-10, and the estimates within 0.01 standard errors of trf's.

Measured for issue 11 (4 tests x 5 parameters, 18485 variables, 147776 Jacobian nonzeros, 2561 in
the Gauss-Newton Hessian, which is empty on the states away from the samples): with MUMPS's inertia
count IPOPT saw a wrong inertia from the 10th iteration on and raised ``delta_w`` up to 1e14 (the
``lg(rg)`` column), one factorization per try; with MUMPS's default scaling the solves also failed
iterative refinement (info ``q``), IPOPT declared the Jacobian degenerate and perturbed ``delta_c``
at every iteration (``sL``): 42 iterations, 470 s CPU (functions 41 s). The reduced Hessian is
positive definite by construction (least squares with identifiable parameters), so the inertia
test is replaced by the inertia-free curvature test (``neg_curv_test_tol``): 17 iterations, 24 s;
then MUMPS without scaling and ``pivtol`` 1e-4: no ``delta_c`` perturbation, 0.1 s per search
direction. Rejected: a constant 1e-6 on the states' Hessian diagonal (``delta_w`` still 1e12 to
1e14, 45 s). MUMPS orderings (AMD, AMF, METIS) were within the machine's noise per iteration on 4
tests, but MUMPS's analysis (once per solve) of the 13 reference tests' KKT (94699 variables, 820430
Jacobian nonzeros) took 25.7 s with METIS (the automatic choice), 13.2 with AMF, 8.8 with AMD. The functions: CasADi's AD Jacobian of the mapped collocation graph (colouring) took 0.3 s per
evaluation on 2 tests and 45 s to compile on 4; the assembled one takes 0.04 s interpreted, and
``jit`` (the NLP's functions compiled and cached) brings the functions from 2.6 to 0.8 s CPU per fit.
"""

from __future__ import annotations

import time
from functools import lru_cache

import casadi as ca
import numpy as np

from shockid.core.errors import InputError
from shockid.fitting.free import apply_free
from shockid.simulation.compiled import IntegratorFactory, compiled_functions
from shockid.simulation.parallel import parallel_map
from shockid.simulation.settings import call_quietly
from shockid.simulation.symbolic import symbolic_rig

VAPOUR_PRESSURE = 2e3  # Pa (absolute): the oil cavitates below this
RADIUS_MARGIN = 1e-5  # m: the least clamp-to-outer-radius gap a shim stack keeps
PRESSURE_SCALE = 1e6  # Pa: scale of the cavitation constraints
LIFT_SCALE = 1e-3  # m: scale of the lift constraints
STEPS_PER_CYCLE = 256  # collocation steps per cycle at the fit's default rtol (see collocation_steps)
STEPS_RTOL = 1e-7  # the rtol of STEPS_PER_CYCLE
MONITOR_POINTS = 4096  # intervals per cycle of the simulation that places the steps
MONITOR_POWER = 0.5  # steps spread as |y''|^0.5 (measured against 1/3 and 1/4: see adaptive_mesh)
MONITOR_FLOOR = 0.05  # of the mean monitor, so that no part of the cycle is left without steps
COST_SCALE = 1e4  # the cost (a weighted sum of squared NRMSEs, 1e-6 to 1e-2) times this is IPOPT's objective
DEGREE = 3  # Radau IIA collocation points per step (order 5)
# IPOPT's linear algebra, measured on 4 tests (see PeriodicSolver): the inertia-free curvature test
# (Chiang and Zavala 2014) instead of MUMPS's inertia, no MUMPS scaling, a larger pivot tolerance, and
# the AMD ordering (MUMPS's analysis of the 13 reference tests' KKT: 8.8 s, METIS (auto) 25.7, AMF 13.2)
IPOPT_LINEAR_ALGEBRA = {"ipopt.neg_curv_test_tol": 1e-11, "ipopt.mumps_scaling": 0, "ipopt.mumps_pivtol": 1e-4,
                        "ipopt.mumps_pivot_order": 0}


class PeriodicTranscription:
    """The NLP of a :class:`FitProblem`: variables ``w = [theta; per test: z at phi_0, collocation
    states]``, the residuals ``r(w)``, equality constraints ``g(w) = 0``, inequalities ``h(w) >= 0``."""

    def __init__(self, problem, no_cavitation: bool = False, max_lift: float | None = None,
                 steps_per_cycle: int | None = None, degree: int = DEGREE):
        self.problem = problem
        rig = symbolic_rig(*problem.structure)
        self.model = rig.model
        self.nz = rig.z.shape[0]
        steps_per_cycle = steps_per_cycle or collocation_steps(problem.settings)
        self.steps_per_cycle, self.degree = steps_per_cycle, degree
        self.collocation = collocation_function(rig, degree)
        self.outputs_map = _OutputsMaps(rig)
        self.theta = ca.MX.sym("theta", problem.theta_size)
        self.layout = theta_layout(problem)
        self.grids = [loop.model_grid() for loop in problem.loops]
        self.mass_row, self.mass_scale = oil_mass_row(rig, problem.base)
        self.monitored = monitored_loops(problem)
        self.meshes = [loop_mesh(problem, i, steps_per_cycle, monitored) for i, monitored in enumerate(self.monitored)]
        ny = self.nz - 1
        firsts = [ca.MX.sym(f"z0_{i}", ny) for i in range(len(problem.loops))]
        blocks = [ca.MX.sym(f"y{i}", ny, degree * mesh[0].size) for i, mesh in enumerate(self.meshes)]
        self.w = ca.vertcat(self.theta, *[ca.vertcat(a, ca.vec(b)) for a, b in zip(firsts, blocks)])
        equalities, residuals, inequalities, self.inequality_names = [], [], [], []
        jacobian_blocks = []  # d g / d w, row block by row block, in the order of ``equalities``
        columns = _variable_columns(problem.theta_size, ny, [mesh[0].size for mesh in self.meshes], degree)
        weights = problem.residual_weights()
        offsets = self._offsets()
        for i, (loop, (grid, inverse)) in enumerate(zip(problem.loops, self.grids)):
            p = self.parameters(i)
            starts, lengths, sample_steps = self.meshes[i]
            first, block = firsts[i], blocks[i]
            ends = block[:, degree - 1::degree]
            step_starts = ca.horzcat(first, ends[:, :-1])
            count = starts.size
            equalities.append(ca.vec(self.collocation.map("collocation", "serial", count, [2, 3, 4], [])(
                step_starts, block, p, loop.amplitude, loop.frequency, ca.DM(starts).T, ca.DM(lengths).T)))
            jacobian_blocks.append(self._collocation_jacobian(i, step_starts, block, loop, columns[i]))
            closing = [r for r in range(ny) if r != self.mass_row - 1]
            equalities.append((ends[:, -1] - first)[closing])
            stroke_first = loop.amplitude * np.sin(2 * np.pi * grid[0]) / self.model.state_scales[0]
            z_first = ca.vertcat(stroke_first, first)  # the oil mass depends on the stroke (the rod's volume)
            equalities.append(self.mass_scale * (rig.oil_mass(z_first, p) - rig.oil_mass(rig.initial(p), p)))
            jacobian_blocks.append(ca.jacobian(ca.vertcat(equalities[-2], equalities[-1]), self.w))
            phase = np.asarray(grid)
            nodes = step_starts[:, list(sample_steps)]
            states = ca.vertcat(ca.DM(loop.amplitude * np.sin(2 * np.pi * phase) / self.model.state_scales[0]).T,
                                nodes)
            velocity = ca.DM(2 * np.pi * loop.frequency * loop.amplitude * np.cos(2 * np.pi * phase)).T
            outputs = self.outputs_map[phase.size](states, velocity, p)
            force = outputs[0, :].T
            residuals.append(ca.DM(weights[i]) * (force[list(inverse)] + offsets[i] - ca.DM(loop.force)))
            if no_cavitation:
                for name in self.model.pressures:
                    row = rig.output_names.index(name)
                    inequalities.append(((outputs[row, :] - VAPOUR_PRESSURE) / PRESSURE_SCALE).T)
                    self.inequality_names += [f"{loop.name}: {name} >= vapour pressure"] * phase.size
            if max_lift is not None:
                for row, name in enumerate(rig.output_names):
                    if name.endswith("_lift"):
                        inequalities.append(((max_lift - outputs[row, :]) / LIFT_SCALE).T)
                        self.inequality_names += [f"{loop.name}: {name} <= {max_lift:g} m"] * phase.size
            for clamp, outer in self._free_radius_pairs():
                inequalities.append((p[outer] - p[clamp] - RADIUS_MARGIN) / RADIUS_MARGIN)
                self.inequality_names.append(f"{loop.name}: {problem.names[clamp]} < {problem.names[outer]}")
        for k, value, sd in problem.prior_terms:  # after the tests' rows, as FitResult reads them
            residuals.append((problem.theta_parameter(k).value(self.theta[k]) - value) / sd)
        self.r = ca.vertcat(*residuals)
        self.g = ca.vertcat(*equalities)
        self.jac_g = ca.vertcat(*jacobian_blocks)
        self.h = ca.vertcat(*inequalities) if inequalities else ca.MX(0, 1)

    def _collocation_jacobian(self, test: int, step_starts, block, loop, columns) -> ca.MX:
        """``d(collocation equations of test)/dw`` assembled from one small SX Jacobian per step
        (mapped), instead of CasADi's colouring of the whole mapped graph, which cost ~1 s per
        evaluation on 4 tests and 45 s of C compilation."""
        ny, degree, nt = self.nz - 1, self.degree, self.problem.theta_size
        starts, lengths, _ = self.meshes[test]
        theta = ca.SX.sym("theta", nt)
        y0, Y, t0, h = ca.SX.sym("y0", ny), ca.SX.sym("Y", ny, degree), ca.SX.sym("t0"), ca.SX.sym("h")
        parameters = ca.Function("parameters", [self.theta], [self.parameters(test)]).expand()
        equations = ca.vec(self.collocation(y0, Y, parameters(theta), loop.amplitude, loop.frequency, t0, h))
        local = ca.jacobian(equations, ca.vertcat(y0, ca.vec(Y), theta))
        rows, cols = (np.asarray(v) for v in local.sparsity().get_triplet())
        step = ca.Function("collocation_jacobian", [y0, Y, theta, t0, h], [ca.vertcat(*local.nonzeros())])
        count = starts.size
        values = ca.vec(step.map("collocation_jacobian", "serial", count, [2], [])(
            step_starts, block, self.theta, ca.DM(starts).T, ca.DM(lengths).T))
        k = np.repeat(np.arange(count), rows.size)
        global_rows = k * equations.shape[0] + np.tile(rows, count)
        global_cols = columns(k, np.tile(cols, count))
        order = np.lexsort((global_rows, global_cols))
        sparsity = ca.Sparsity.triplet(count * equations.shape[0], self.w.shape[0],
                                       global_rows[order].tolist(), global_cols[order].tolist())
        return ca.MX(sparsity, values[order.tolist()])

    def parameters(self, test: int):
        """The flat parameter vector (MX) of test ``test`` as a function of theta."""
        nd = len(self.problem.damper_free)
        transforms = [f.transform() for f in self.problem.damper_free]
        theta = [self.theta[k] for k in self.layout[test, :nd]]
        return ca.vertcat(*apply_free(ca.DM(self.problem.bases[test]), transforms, theta))

    def _offsets(self) -> list:
        problem = self.problem
        nd = len(problem.damper_free)
        if nd == len(problem.free_parameters):
            return [0.0] * len(problem.loops)
        offset = problem.free_parameters[nd]
        return [offset.value(self.theta[self.layout[i, nd]]) for i in range(len(problem.loops))]

    def _free_radius_pairs(self) -> list[tuple[int, int]]:
        """(clamp, outer) flat indices of every valve whose clamp or outer radius is free."""
        names = self.problem.names
        free = {i for f in self.problem.damper_free for i in f.entries}
        pairs = []
        for i, name in enumerate(names):
            if name.endswith(".clamp_radius"):
                outer = name[: -len("clamp_radius")] + "outer_radius"
                if outer in names and (i in free or names.index(outer) in free):
                    pairs.append((i, names.index(outer)))
        return pairs

    # --- initial guess ----------------------------------------------------------------------
    def initial_guess(self, theta0: np.ndarray) -> np.ndarray:
        """``w`` at ``theta0``: every test's collocation states from a CVODES cycle from rest at
        mid-stroke, ``discard_cycles`` dropped: at the start (``theta0 = 0``) the monitored cycle that
        placed the mesh, interpolated (:func:`interpolated_states`), elsewhere a simulation at the nodes."""
        problem = self.problem
        parts = [np.asarray(theta0, dtype=float)]
        parameters = ca.Function("p", [self.theta], [ca.vertcat(*[self.parameters(i) for i in range(len(problem.loops))])])
        flat = np.asarray(parameters(theta0)).ravel().reshape(len(problem.loops), -1)
        for i, loop in enumerate(problem.loops):
            starts, lengths, _ = self.meshes[i]
            states = interpolated_states(self.monitored[i], starts, lengths, self.degree) if not np.any(theta0) else None
            if states is None:
                states = simulated_states(problem.structure, flat[i], loop.amplitude, loop.frequency, starts, lengths,
                                          problem.discard_cycles, problem.settings, self.degree)
            parts.append(states)
        return np.concatenate(parts)


def node_phases(starts: np.ndarray, lengths: np.ndarray, degree: int = DEGREE) -> np.ndarray:
    """The phases [cycles] of a test's collocation states ``[y at phi_0; vec(Y)]``: ``phi_0``, then
    every step's Radau points."""
    points = np.asarray(ca.collocation_points(degree, "radau"))
    return np.concatenate([[starts[0]], (starts[:, None] + lengths[:, None] * points[None, :]).ravel()])


def simulated_states(structure, p, amplitude: float, frequency: float, starts: np.ndarray, lengths: np.ndarray,
                     discard_cycles: int, settings, degree: int = DEGREE) -> np.ndarray:
    """The collocation states ``[y at phi_0; vec(Y)]`` (scaled, column-major) from one CVODES simulation
    at parameters ``p`` from rest at mid-stroke, ``discard_cycles`` dropped, output at :func:`node_phases`."""
    grid = discard_cycles + node_phases(starts, lengths, degree)
    integrator = sine_states_integrator(structure, tuple(grid), settings)
    initial = symbolic_rig(*structure).initial(p)
    return np.asarray(call_quietly(integrator, initial, np.concatenate([p, [amplitude, frequency]]))).ravel(order="F")


def interpolated_states(monitored, starts: np.ndarray, lengths: np.ndarray, degree: int = DEGREE) -> np.ndarray | None:
    """The collocation states ``[y at phi_0; vec(Y)]`` (scaled, column-major) from a test's monitored
    CVODES cycle (:func:`monitored_loops`), interpolated to :func:`node_phases` by a cubic spline;
    ``None`` if that cycle was not simulated."""
    from scipy.interpolate import CubicSpline

    phases, states = monitored
    if states is None:
        return None
    return CubicSpline(phases, states, axis=1)(node_phases(starts, lengths, degree)).ravel(order="F")


def oil_mass_row(rig, p0) -> tuple[int, float]:
    """The state (not the stroke) whose scaled value moves the oil mass most at the rest state of
    ``p0``, and the factor that makes the oil-mass row's largest derivative 1."""
    z0 = np.asarray(rig.initial(p0)).ravel()
    z = ca.SX.sym("z", z0.size)
    gradient = np.abs(np.asarray(ca.Function("dm", [z], [ca.jacobian(rig.oil_mass(z, p0), z)])(z0)).ravel())
    gradient[0] = -1.0
    return int(np.argmax(gradient)), 1.0 / gradient.max()


def _variable_columns(theta_size: int, ny: int, counts: list[int], degree: int) -> list:
    """Per test, ``columns(step, local)``: the column of ``w`` of a step's local variable
    ``[y0; vec(Y); theta]`` (``y0`` is the test's ``z`` at ``phi_0`` on the first step, the end of the
    previous step after it)."""
    offsets = theta_size + np.concatenate([[0], np.cumsum([ny + ny * degree * n for n in counts])])

    def make(first):
        block = first + ny

        def columns(step, local):
            previous_end = block + ((step - 1) * degree + degree - 1) * ny + local
            y0 = np.where(step == 0, first + local, previous_end)
            Y = block + step * degree * ny + (local - ny)
            return np.where(local < ny, y0, np.where(local < ny + ny * degree, Y, local - ny - ny * degree))
        return columns
    return [make(first) for first in offsets[:-1]]


def monitored_loops(problem) -> list[tuple[np.ndarray, np.ndarray | None]]:
    """Per test, one CVODES cycle at the start parameters (from rest, ``discard_cycles`` dropped):
    the phases [cycles] of ``MONITOR_POINTS`` equal intervals from the first sample's, and the scaled
    states there (less the stroke, ``ny x (MONITOR_POINTS + 1)``), or None if the start cannot be
    simulated. They place the steps (:func:`loop_mesh`) and start Newton's loop. The integrators
    are built in this thread, the tests simulated on threads."""
    rig = symbolic_rig(*problem.structure)
    phases = [np.asarray(loop.model_grid()[0])[0] + np.arange(MONITOR_POINTS + 1) / MONITOR_POINTS
              for loop in problem.loops]
    integrators = [sine_states_integrator(problem.structure, tuple(problem.discard_cycles + phase), problem.settings)
                   for phase in phases]

    def simulate(test):
        loop, p = problem.loops[test], problem.bases[test]
        try:
            states = call_quietly(integrators[test], rig.initial(p), np.concatenate([p, [loop.amplitude, loop.frequency]]))
        except RuntimeError:  # the fit's evaluations report the failure
            return phases[test], None
        return phases[test], np.asarray(states)

    return parallel_map(simulate, range(len(problem.loops)))


def collocation_steps(settings) -> int:
    """Collocation steps per cycle for the integrator tolerance of ``settings``: ``STEPS_PER_CYCLE``
    at ``STEPS_RTOL``, times ``(STEPS_RTOL / rtol) ** (1 / 5)`` (Radau IIA's order), so that the
    periodic loop's discretisation error follows the tolerance a fit asks of CVODES. Measured on the
    4-test benchmark (``scripts/bench_fit.py``): 256 steps at rtol 1e-7 put the estimates within
    0.001 standard errors of trf's at rtol 1e-10 (512: 0.0005; 192: 0.009; 128: 0.025)."""
    return max(STEPS_PER_CYCLE // 2, int(round(STEPS_PER_CYCLE * (STEPS_RTOL / settings.rtol) ** 0.2)))


def loop_mesh(problem, test: int, steps_per_cycle: int, monitored, at_samples: bool = True):
    """The collocation steps of test ``test``, placed by the states of its ``monitored`` cycle
    (:func:`monitored_loops`; equal steps if that cycle was not simulated): cut at the samples
    (:func:`adaptive_mesh`) or, with ``at_samples=False``, free of them (:func:`free_mesh`)."""
    phase = np.asarray(problem.loops[test].model_grid()[0])
    _, states = monitored
    if states is None:
        curvature = np.ones(MONITOR_POINTS)
    else:
        curvature = np.max(np.abs(np.diff(states, n=2, axis=1)), axis=0) * MONITOR_POINTS ** 2
        curvature = np.concatenate([[curvature[0]], curvature])
    return (adaptive_mesh if at_samples else free_mesh)(phase, steps_per_cycle, curvature)


def adaptive_mesh(phase: np.ndarray, steps_per_cycle: int, curvature: np.ndarray):
    """Collocation steps over one cycle from ``phase[0]``: about ``steps_per_cycle`` steps spread in
    proportion to ``curvature ** MONITOR_POWER`` (the largest second derivative of the scaled states
    on ``curvature.size`` equal intervals of the cycle), plus a floor, every sample interval (the last
    one closing the cycle) cut into at least one step of equal parts. Returns the step starts and
    lengths [cycles] and the index of the step that starts at each sample.

    Measured on the 13 shipped reference tests (NRMSE of the periodic loop against CVODES at rtol
    1e-10): steps of at most 1/512 cycle (about 810 per test here) 7e-8 to 1.1e-4; this mesh with the
    same count 1e-8 to 4e-6, and with 575 steps 1.3e-7 to 3e-5."""
    cumulative = _monitor_share(curvature)
    ends = np.append(phase, phase[0] + 1.0) - phase[0]
    share = np.diff(np.interp(ends, np.linspace(0.0, 1.0, cumulative.size), cumulative))
    cuts = np.maximum(1, np.round(share * steps_per_cycle)).astype(int)
    lengths = np.diff(ends)
    starts = np.concatenate([p + h / n * np.arange(n) for p, h, n in zip(phase, lengths, cuts)])
    step_lengths = np.repeat(lengths / cuts, cuts)
    first_steps = np.concatenate([[0], np.cumsum(cuts)[:-1]])
    return starts, step_lengths, first_steps


def free_mesh(phase: np.ndarray, steps_per_cycle: int, curvature: np.ndarray):
    """``steps_per_cycle`` steps over one cycle from ``phase[0]``, spread as by :func:`adaptive_mesh` but
    not cut at the samples (for a test sampled at more phases than that): the step starts and lengths
    [cycles], the step holding each sample, and the sample's place in it (0 at its start, below 1)."""
    cumulative = _monitor_share(curvature)
    edges = phase[0] + np.interp(np.arange(steps_per_cycle + 1) / steps_per_cycle, cumulative,
                                 np.linspace(0.0, 1.0, cumulative.size))
    edges[0], edges[-1] = phase[0], phase[0] + 1.0
    starts, lengths = edges[:-1], np.diff(edges)
    steps = np.clip(np.searchsorted(edges, phase, side="right") - 1, 0, steps_per_cycle - 1)
    return starts, lengths, steps, np.clip((phase - starts[steps]) / lengths[steps], 0.0, 1.0)


def _monitor_share(curvature: np.ndarray) -> np.ndarray:
    """The cumulative share of the cycle's steps at the ends of ``curvature``'s equal intervals (0 to 1):
    ``curvature ** MONITOR_POWER`` plus ``MONITOR_FLOOR`` of its mean."""
    monitor = curvature ** MONITOR_POWER
    monitor = monitor + MONITOR_FLOOR * monitor.mean()
    cumulative = np.concatenate([[0.0], np.cumsum(monitor)])
    return cumulative / cumulative[-1]


def collocation_function(rig, degree: int) -> ca.Function:
    """Radau IIA collocation equations of one step in normalised time, the stroke exact:
    ``(y0, Y, p, A, f, t0, h) -> [y0 Y] C - h ydot(Y)`` (``y`` are the scaled states less the stroke)."""
    points = ca.collocation_points(degree, "radau")
    coefficients, _, _ = ca.collocation_coeff(points)
    ny = rig.z.shape[0] - 1
    y0, Y = ca.SX.sym("y0", ny), ca.SX.sym("Y", ny, degree)
    amplitude, frequency, t0, h = ca.SX.sym("amplitude"), ca.SX.sym("frequency"), ca.SX.sym("t0"), ca.SX.sym("h")
    rates = ca.Function("ydot", [rig.z, rig.v, rig.p], [rig.zdot[1:]])
    scale = rig.model.state_scales[0]
    columns = []
    for j, c in enumerate(points):
        tau = t0 + c * h
        z = ca.vertcat(amplitude * ca.sin(2 * np.pi * tau) / scale, Y[:, j])
        velocity = 2 * np.pi * frequency * amplitude * ca.cos(2 * np.pi * tau)
        columns.append(rates(z, velocity, rig.p) / frequency)
    equations = ca.mtimes(ca.horzcat(y0, Y), coefficients) - h * ca.horzcat(*columns)
    return ca.Function("collocation", [y0, Y, rig.p, amplitude, frequency, t0, h], [equations])


@lru_cache(maxsize=64)
def sine_states_integrator(structure, grid: tuple[float, ...], settings) -> ca.Function:
    """``(z0, [p; A; f]) -> scaled states (less the stroke)`` of the sine test at ``grid`` [cycles]."""
    integrator = _sine_states_integrators(structure, settings)(0.0, grid)
    rig = symbolic_rig(*structure)
    z0, p = ca.MX.sym("z0", rig.z.shape[0]), ca.MX.sym("p", rig.p.shape[0] + 2)
    return ca.Function("sine_states", [z0, p], [integrator(x0=z0, p=p)["xf"][1:, :]])


@lru_cache(maxsize=16)
def _sine_states_integrators(structure, settings) -> IntegratorFactory:
    """The sine test's scaled states in normalised time, parameters ``[p; amplitude; frequency]``."""
    rig = symbolic_rig(*structure)
    tau, amplitude, frequency = ca.SX.sym("tau"), ca.SX.sym("amplitude"), ca.SX.sym("frequency")
    velocity = 2 * np.pi * frequency * amplitude * ca.cos(2 * np.pi * tau)
    dae = {"x": rig.z, "t": tau, "p": ca.vertcat(rig.p, amplitude, frequency),
           "ode": ca.substitute(rig.zdot, rig.v, velocity) / frequency}
    return IntegratorFactory("sine_states", settings, dae)


def theta_layout(problem) -> np.ndarray:
    """Index into theta of each (test, free parameter), read from the problem's theta names."""
    names = {name: k for k, name in enumerate(problem.theta_names())}
    return np.array([[names[f"{f.name}@{loop.name}" if f.per_test else f.name] for f in problem.free_parameters]
                     for loop in problem.loops], dtype=int).reshape(len(problem.loops), len(problem.free_parameters))


class _OutputsMaps:
    """``outputs_map[count](z, v, p)``: the model's outputs at ``count`` nodes, maps built once."""

    def __init__(self, rig):
        self._rig, self._maps = rig, {}

    def __getitem__(self, count: int) -> ca.Function:
        if count not in self._maps:
            self._maps[count] = self._rig.outputs.map("outputs_nodes", "serial", count, [2], [])
        return self._maps[count]


class PeriodicSolution:
    """The residuals and the reduced Jacobian ``dr/dtheta`` at the NLP optimum, shaped as the
    objective :meth:`FitResult.from_solution` reads (``evaluate``, ``evaluations``, ``failures``)."""

    def __init__(self, theta, r, J, evaluations: int):
        self.theta, self.r, self.J = np.asarray(theta), np.asarray(r), np.asarray(J)
        self.evaluations, self.failures = evaluations, 0

    def evaluate(self, theta):
        if not np.array_equal(np.asarray(theta), self.theta):
            raise ValueError("the periodic solution is known at its optimum only")
        return self.r, self.J


class PeriodicSolver:
    """IPOPT on a :class:`PeriodicTranscription` (Gauss-Newton Hessian, MUMPS, the linear-algebra
    options of ``IPOPT_LINEAR_ALGEBRA``: see the module docstring); ``jit`` compiles its functions."""

    def __init__(self, transcription: PeriodicTranscription, max_iterations: int = 100, tol: float = 1e-10,
                 hessian: str = "gauss-newton", cost_scale: float = COST_SCALE, expand: bool = False,
                 jit: bool = False):
        t = transcription
        self.transcription = t
        constraints = ca.vertcat(t.g, t.h)
        self.equalities, self.inequalities = t.g.shape[0], t.h.shape[0]
        cost = 0.5 * cost_scale * ca.dot(t.r, t.r)
        jac_r = ca.jacobian(t.r, t.w)
        p, lam_f, lam_g = ca.MX.sym("p", 0), ca.MX.sym("lam_f"), ca.MX.sym("lam_g", constraints.shape[0])
        functions = _nlp_functions(t.w, p, cost, constraints, ca.vertcat(t.jac_g, ca.jacobian(t.h, t.w)))
        if hessian == "gauss-newton":
            functions.append(ca.Function("nlp_hess_l", [t.w, p, lam_f, lam_g],
                                         [ca.triu(lam_f * cost_scale * ca.mtimes(jac_r.T, jac_r))],
                                         ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]))
        if jit:
            functions = compiled_functions("periodic_nlp", functions) or functions
        cache = {f.name(): f for f in functions}
        options = {"print_time": False, "expand": expand, "calc_lam_p": False,
                   "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": tol, "ipopt.max_iter": max_iterations,
                   "ipopt.linear_solver": "mumps", "ipopt.constr_viol_tol": 1e-9,
                   "ipopt.acceptable_tol": 1e-7, "ipopt.acceptable_constr_viol_tol": 1e-8, **IPOPT_LINEAR_ALGEBRA}
        if hessian == "gauss-newton":
            options["hess_lag"] = cache.pop("nlp_hess_l")
        options["cache"] = cache
        self.solver = ca.nlpsol("periodic_fit", "ipopt", {"x": t.w, "f": cost, "g": constraints}, options)
        self.residual_and_jacobians = ca.Function(
            "periodic_jacobians", [t.w], [t.r, jac_r, t.g, t.jac_g, t.h])

    def solve(self, theta0, lower, upper):
        """``(theta, converged, iterations, message, w, evaluations)`` from ``theta0``."""
        t = self.transcription
        self.timing = {"functions": 0.0, "total": 0.0}  # process time [s] of the last solve
        w0 = t.initial_guess(theta0)
        n = theta0.size
        lbx, ubx = np.full(w0.size, -np.inf), np.full(w0.size, np.inf)
        lbx[:n], ubx[:n] = lower, upper
        lbg = np.concatenate([np.zeros(self.equalities), np.zeros(self.inequalities)])
        ubg = np.concatenate([np.zeros(self.equalities), np.full(self.inequalities, np.inf)])
        t0 = time.process_time()
        sol = call_quietly(self.solver, x0=w0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        total = time.process_time() - t0
        stats = self.solver.stats()
        w = np.asarray(sol["x"]).ravel()
        evaluations = int(stats.get("n_call_nlp_g", 0)) + int(stats.get("n_call_nlp_jac_g", 0))
        self.timing = {"functions": sum(v for k, v in stats.items() if k.startswith("t_proc_nlp_")),
                       "total": total}
        return (w[:n], bool(stats["success"]), int(stats.get("iter_count", 0)), str(stats["return_status"]),
                w, evaluations)

    def reduced(self, w):
        """Residuals, ``dr/dtheta`` of the periodic solution (implicit function theorem), the
        equality residuals and the inequality values at ``w``."""
        from scipy.sparse import csc_matrix
        from scipy.sparse.linalg import splu

        n = self.transcription.theta.shape[0]
        r, jac_r, g, jac_g, h = (_dense_or_sparse(v) for v in self.residual_and_jacobians(w))
        jac_r, jac_g = csc_matrix(jac_r), csc_matrix(jac_g)
        g_theta, g_z = jac_g[:, :n].toarray(), jac_g[:, n:]
        dz = -splu(csc_matrix(g_z)).solve(g_theta) if n else np.zeros((g_z.shape[1], 0))
        J = jac_r[:, :n].toarray() + jac_r[:, n:] @ dz
        return np.ravel(r), np.asarray(J), np.ravel(g), np.ravel(h)


def _nlp_functions(w, p, cost, constraints, jac_constraints) -> list[ca.Function]:
    """IPOPT's functions with the names and signatures CasADi's interface builds (for its ``cache``
    option, so that they can be compiled): cost, constraints, cost gradient and the constraint
    Jacobian (the hand-assembled one)."""
    oracle = ca.Function("nlp", [w, p], [cost, constraints], ["x", "p"], ["f", "g"])
    return [oracle.factory("nlp_f", ["x", "p"], ["f"]), oracle.factory("nlp_g", ["x", "p"], ["g"]),
            oracle.factory("nlp_grad_f", ["x", "p"], ["f", "grad:f:x"]),
            ca.Function("nlp_jac_g", [w, p], [constraints, jac_constraints], ["x", "p"], ["g", "jac_g_x"])]


def _dense_or_sparse(value):
    """A CasADi DM as a numpy array (dense vectors) or a scipy sparse matrix (matrices)."""
    if value.size2() == 1:
        return np.asarray(value).ravel()
    return value.sparse()


def fit_periodic(problem, starts, lower, upper, max_iterations: int = 100, no_cavitation: bool = False,
                 max_lift: float | None = None, steps_per_cycle: int | None = None, jit: bool = False):
    """Fit ``problem`` by the periodic NLP from each start; the :class:`FitResult` of the best."""
    return solve_periodic(problem, starts, lower, upper, max_iterations, no_cavitation, max_lift,
                          steps_per_cycle, jit)[0]


def solve_periodic(problem, starts, lower, upper, max_iterations: int = 100, no_cavitation: bool = False,
                   max_lift: float | None = None, steps_per_cycle: int | None = None, jit: bool = False):
    """``(FitResult, diagnostics)``: the fit of :func:`fit_periodic` and, at its solution, the largest
    continuity/periodicity residual (scaled states), the count of active inequality constraints and
    the time spent building the NLP [s], and IPOPT's process time split into the NLP's functions and
    IPOPT itself (its linear algebra) [s], summed over the starts. ``jit`` compiles the NLP's functions to C and caches them
    (:mod:`shockid.simulation.compiled`): the loops' data are constants of those functions, so a new
    data set compiles once (~30 s on 4 tests), which pays only over repeated fits of the same data."""
    from shockid.fitting.result import FitResult

    if max_lift is not None and not max_lift > 0:
        raise InputError(f"max_lift = {max_lift!r} m must be positive")
    t0 = time.perf_counter()
    transcription = PeriodicTranscription(problem, no_cavitation, max_lift, steps_per_cycle)
    solver = PeriodicSolver(transcription, max_iterations, jit=jit)
    build = time.perf_counter() - t0
    best, evaluations, function_cpu, solver_cpu = None, 0, 0.0, 0.0
    for start in starts:
        try:
            theta, converged, iterations, message, w, calls = solver.solve(np.asarray(start, dtype=float), lower, upper)
        except RuntimeError as err:
            theta, converged, iterations, message, w, calls = start, False, 0, f"solver failed: {err}", None, 0
        evaluations += calls
        function_cpu, solver_cpu = function_cpu + solver.timing["functions"], solver_cpu + solver.timing["total"]
        if w is None:
            continue
        r, J, g, h = solver.reduced(w)
        cost = float(r @ r)
        if best is None or cost < best[0]:
            best = (cost, theta, converged, iterations, message, r, J, g, h)
    if best is None:
        raise InputError("the periodic NLP failed from every start (the model could not be integrated)")
    _, theta, converged, iterations, message, r, J, g, h = best
    wall = time.perf_counter() - t0
    solution = PeriodicSolution(theta, r, J, evaluations)
    result = FitResult.from_solution(problem, solution, theta, converged, iterations, message, wall, "nlp")
    result.warnings.extend(_active_constraint_warnings(transcription.inequality_names, h))
    weights = np.concatenate(problem.residual_weights())
    measured = np.concatenate([loop.force for loop in problem.loops])
    diagnostics = {"continuity_max": float(np.max(np.abs(g))) if g.size else 0.0,
                   "model_force": r[:measured.size] / weights + measured,
                   "active_constraints": int(np.sum(h < 1e-6)), "build_s": build,
                   "function_cpu_s": function_cpu, "ipopt_cpu_s": solver_cpu - function_cpu}
    return result, diagnostics


def _active_constraint_warnings(names: list[str], values: np.ndarray, tolerance: float = 1e-6) -> list[str]:
    """One warning per kind of inequality that binds at the solution, with the count of nodes."""
    counts: dict[str, int] = {}
    for name, value in zip(names, values):
        if value < tolerance:
            counts[name] = counts.get(name, 0) + 1
    return [f"constraint active: {name} ({count} node{'s' if count > 1 else ''})" for name, count in counts.items()]
