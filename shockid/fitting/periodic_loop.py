"""One test's periodic loop as a function of the parameters: the collocation equations of
:mod:`shockid.fitting.periodic` solved by Newton's method, with the force's parameter Jacobian by
the implicit function theorem.

This is the reduced-space form of the periodic NLP (the ``"periodic"`` fit method): the states are
not optimisation variables but the solution of the square system ``g(z, p) = 0`` (Radau IIA
collocation on the test's mesh, periodicity, the oil mass fixed at its rest value), so that
scipy's trust-region least squares works on the parameters alone, as in single shooting, and sees
the exact periodic steady state of the discretised model instead of a simulation from rest.

Per evaluation: the collocation residuals come from small SX functions (one collocation step with
its local solve ``A^-1 [B, I]``, the step's parameter derivatives, the force at a node, the
oil-mass row), compiled once per model structure and free set (not per data set: the mesh and the
stroke enter as inputs) and mapped over the steps; :class:`PeriodicJacobian` solves ``G_z`` by its
step structure. Newton starts from the last solution moved by its parameter sensitivity (``z +
dz/dtheta dtheta``), so a trust-region step costs two to four iterations; the first evaluation
starts from the CVODES cycle that placed the mesh (:func:`shockid.fitting.periodic.monitored_loops`,
interpolated to the nodes), and a failed solve from a fresh CVODES simulation from rest. A test
sampled at more phases than ``FREE_MESH_FACTOR`` times the steps has steps free of the samples
(:func:`shockid.fitting.periodic.free_mesh`) and its states at the samples from each step's
collocation polynomial.
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np
from scipy.sparse import csc_matrix

from shockid.fitting.free import apply_free
from shockid.fitting.periodic import (DEGREE, collocation_steps, interpolated_states, loop_mesh, monitored_loops,
                                      oil_mass_row, simulated_states)
from shockid.simulation.compiled import compiled_functions
from shockid.simulation.symbolic import symbolic_rig

NEWTON_TOLERANCE = 1e-8  # estimated error [scaled state] left after a Newton step that ends the solve
NEWTON_ITERATIONS = 15  # per start (the predicted one, then a fresh CVODES one)
# steps of a test sampled at more phases than this many times the steps, then free of the samples: inside a
# step the collocation polynomial is of lower order than at its end (measured on 20,000 samples over 400
# cycles: 256 free steps put the sample-by-sample fit 0.1 standard errors from trf's at rtol 1e-10, 512
# 0.018 and 1024 0.001)
FREE_MESH_FACTOR = 2


class PeriodicLoopModel:
    """``evaluate(theta, base, amplitude, frequency) -> (force at the grid [N], d force / d theta)``
    of one test, shaped as :class:`shockid.fitting.loop_model.LoopSensitivity`'s, by the periodic
    collocation loop; it keeps the last solution to start the next one from."""

    def __init__(self, kernels: "CollocationKernels", grid, mesh, discard_cycles: int, settings, monitored=None):
        self.kernels, self.discard_cycles, self.settings = kernels, discard_cycles, settings
        self.phase = np.asarray(grid, dtype=float)
        self.starts, self.lengths, self.sample_steps, self.sample_offsets = mesh
        self.pattern = kernels.pattern(self.starts.size, self.sample_steps, self.sample_offsets)
        self.last = None  # (theta, z, dz/dtheta) of the last solution
        self.first = interpolated_states(monitored, self.starts, self.lengths, kernels.degree) if monitored else None

    def evaluate(self, theta, base, amplitude: float, frequency: float):
        theta = np.asarray(theta, dtype=float)
        p, dp = self.kernels.parameters(base, theta)
        starts = []
        if self.last is not None:
            previous, z, sensitivity = self.last
            starts.append(z + sensitivity @ (theta - previous))
        elif self.first is not None:
            starts.append(self.first)
        starts.append(None)
        for z in starts:
            if z is None:
                z = self.kernels.simulated_start(p, amplitude, frequency, self.starts, self.lengths,
                                                 self.discard_cycles, self.settings)
            solved = self._newton(z, p, dp, amplitude, frequency)
            if solved is not None:
                z, force, jacobian, sensitivity = solved
                self.last = (theta.copy(), z, sensitivity)
                return force, jacobian
        raise RuntimeError("the periodic collocation loop did not converge (Newton's method)")

    def _newton(self, z, p, dp, amplitude, frequency):
        previous = None
        for _ in range(NEWTON_ITERATIONS):
            g, g_z = self.kernels.linearise(self.pattern, z, p, amplitude, frequency, self.starts, self.lengths,
                                            self.phase)
            if not (np.all(np.isfinite(g)) and g_z.finite()):
                return None
            try:
                g_z.factor()
            except np.linalg.LinAlgError:
                return None
            step = g_z.solve(g)
            size = float(np.max(np.abs(step)))
            remaining = size if previous is None else size * min(1.0, size / previous)  # quadratic convergence
            if remaining <= NEWTON_TOLERANCE:
                g_p, force, r_z, r_p = self.kernels.derivatives(self.pattern, z, p, amplitude, frequency,
                                                                self.starts, self.lengths, self.phase)
                sensitivity = -g_z.solve(g_p @ dp)
                force = force - r_z @ step  # to first order at the final z
                return z - step, force, r_p @ dp + r_z @ sensitivity, sensitivity
            z = z - step
            previous = size
        return None


class PeriodicJacobian:
    """``G_z`` of one test's periodic collocation system, solved by its structure: step ``k``'s
    equations ``B_k s_k + A_k Y_k = r_k`` couple its collocation states ``Y_k`` to its start ``s_k``
    (the previous step's end, ``y`` at ``phi_0`` for the first), so ``Y_k = A_k^-1 (r_k - B_k s_k)``
    and the ends follow the affine recursion ``s_{k+1} = a_k - E_k s_k``, whose composition over
    the cycle is computed by a parallel prefix scan (numpy's batched matrix products, log2(steps)
    levels); the periodicity and oil-mass rows then fix ``y`` at ``phi_0`` (an ``ny x ny`` system)."""

    def __init__(self, solved, pattern, mass_row_values):
        self.ny, self.block, self.steps = pattern["ny"], pattern["block"], pattern["steps"]
        # per step, column-major: A_k^-1 B_k (block x ny), then A_k^-1 (block x block)
        solved = solved.reshape(self.steps, self.ny + self.block, self.block).transpose(0, 2, 1)
        self.coupling, self.inverse = solved[:, :, :self.ny], solved[:, :, self.ny:]
        self.closing, self.mass = pattern["closing"], mass_row_values

    def finite(self) -> bool:
        return bool(np.all(np.isfinite(self.inverse)) and np.all(np.isfinite(self.coupling))
                    and np.all(np.isfinite(self.mass)))

    def factor(self) -> None:
        ny = self.ny
        products = -self.coupling[:, -ny:, :]  # the end's dependence on the start: -E_k
        self.levels = []
        shift = 1
        while shift < self.steps:
            self.levels.append((shift, products))
            products = np.concatenate([products[:shift], products[shift:] @ products[:-shift]])
            shift *= 2
        self.products = products  # products[k] = (-E_k) ... (-E_0)
        border = np.zeros((ny, ny))
        border[np.arange(len(self.closing)), self.closing] = -1.0
        border[:len(self.closing)] += products[-1][self.closing]
        border[-1] = self.mass
        self.border_inverse = np.linalg.inv(border)

    def solve(self, rhs):
        """``G_z^-1 rhs`` (``rhs`` in the order of ``g``; the result in the order of ``z``)."""
        vector = rhs.ndim == 1
        rhs = rhs.reshape(rhs.shape[0], -1)
        ny, m, steps = self.ny, self.block, self.steps
        a = self.inverse @ rhs[:m * steps].reshape(steps, m, -1)
        offsets = a[:, -ny:, :]
        for shift, products in self.levels:
            offsets = np.concatenate([offsets[:shift], products[shift:] @ offsets[:-shift] + offsets[shift:]])
        end = offsets[-1]  # the cycle's end state is products[-1] @ y0 + end
        start = self.border_inverse @ np.vstack([rhs[m * steps:m * steps + len(self.closing)] - end[self.closing],
                                                 rhs[-1:]])
        starts = np.concatenate([start[None], self.products[:-1] @ start + offsets[:-1]])
        states = a - self.coupling @ starts
        x = np.vstack([start, states.reshape(m * steps, -1)])
        return x.ravel() if vector else x


class CollocationKernels:
    """The compiled per-step, per-node and oil-mass functions of one structure and free set, and the
    assembly of a test's ``g``, ``G_z``, ``G_p`` and its forces from them."""

    def __init__(self, structure, transforms, degree: int, mass_row: int, mass_scale: float, jit: bool):
        from shockid.fitting.periodic import collocation_function

        rig = symbolic_rig(*structure)
        self.rig, self.structure, self.transforms, self.degree = rig, structure, transforms, degree
        self.ny = ny = rig.z.shape[0] - 1
        self.selected = sorted({i for entries, _, _ in transforms for i in entries})
        self.mass_row, self.mass_scale = mass_row, mass_scale
        p_selected = rig.p[self.selected] if self.selected else ca.SX(0, 1)
        y0, Y = ca.SX.sym("y0", ny), ca.SX.sym("Y", ny, degree)
        amplitude, frequency, t0, h = (ca.SX.sym(n) for n in ("amplitude", "frequency", "t0", "h"))
        equations = ca.vec(collocation_function(rig, degree)(y0, Y, rig.p, amplitude, frequency, t0, h))
        local = ca.densify(ca.jacobian(equations, ca.vec(Y)))
        # A^-1 [B, I] per step (A = d eq / d Y, B = d eq / d y0), by CasADi's symbolic QR, in the compiled kernel
        solved = ca.solve(local, ca.horzcat(ca.densify(ca.jacobian(equations, y0)), ca.SX.eye(ny * degree)))
        inputs = [y0, Y, rig.p, amplitude, frequency, t0, h]
        # the subexpressions of the parameters, amplitude and frequency alone (two thirds of the model's
        # instructions, most of its exp and log) are computed once per call, not at every node of every step
        outputs, constants, definitions = ca.extract_parametric(ca.cse(ca.vertcat(equations, ca.vec(solved))),
                                                               ca.vertcat(rig.p, amplitude, frequency))
        self.step_constants = ca.Function("collocation_constants", [rig.p, amplitude, frequency],
                                          [ca.vertcat(ca.SX(0, 1), *definitions)])
        size = equations.shape[0]
        step = ca.Function("collocation_step", [y0, Y, rig.p, amplitude, frequency, ca.vertcat(ca.SX(0, 1), *constants),
                                                t0, h], [outputs[:size], outputs[size:]])
        step_parameters = ca.Function("collocation_parameters", inputs,
                                      [ca.vec(ca.densify(ca.jacobian(equations, p_selected)))])
        force = rig.outputs(rig.z, rig.v, rig.p)[0]
        node = ca.Function("node_force", [rig.z, rig.v, rig.p],
                           [force, ca.densify(ca.jacobian(force, rig.z[1:])).T,
                            ca.densify(ca.jacobian(force, p_selected)).T])
        y, stroke = ca.SX.sym("y", ny), ca.SX.sym("stroke")
        mass = rig.oil_mass(ca.vertcat(stroke, y), rig.p) - rig.oil_mass(rig.initial(rig.p), rig.p)
        oil = ca.Function("oil_mass_row", [stroke, y, rig.p], [mass, ca.densify(ca.jacobian(mass, y)).T,
                                                      ca.densify(ca.jacobian(mass, p_selected)).T])
        functions = [step, step_parameters, node, oil, self.step_constants]
        if jit:
            functions = compiled_functions("periodic_kernels", functions) or functions
        self.step, self.step_parameters, self.node, self.oil, self.step_constants = functions

    def parameters(self, base, theta):
        """The flat parameter vector at ``theta`` and ``d p_selected / d theta``."""
        p = np.asarray(apply_free(np.asarray(base, dtype=float), self.transforms, list(theta)), dtype=float)
        dp = np.zeros((len(self.selected), theta.size))
        row = {i: k for k, i in enumerate(self.selected)}
        for j, (entries, log, scale) in enumerate(self.transforms):
            for i in entries:
                dp[row[i], j] = p[i] if log else scale
        return p, dp

    def pattern(self, steps: int, sample_steps, sample_offsets) -> dict:
        """What one mesh needs: the states at the samples as weights of ``z``'s columns (the step's
        collocation polynomial at the sample's place in the step), the periodicity rows, and its own
        mapped calls (one per test, so that tests run on threads). ``z = [y at phi_0; vec(Y)]``, ``Y``
        the collocation states (``ny x degree`` per step)."""
        ny, degree = self.ny, self.degree
        samples = len(sample_steps)
        closing = [r for r in range(ny) if r != self.mass_row - 1]
        columns, weights = _sample_interpolation(np.asarray(sample_steps), np.asarray(sample_offsets), ny, degree)
        return {"size": ny + ny * degree * steps, "closing": closing, "steps": steps, "ny": ny, "block": ny * degree,
                "last": ny + ((steps - 1) * degree + degree - 1) * ny,
                "samples": columns, "weights": weights,
                "step": _MappedCall(_own(self.step).map(f"steps_{steps}", "serial", steps, [2, 3, 4, 5], [])),
                "step_constants": _MappedCall(_own(self.step_constants)),
                "step_parameters": _MappedCall(_own(self.step_parameters).map(f"step_parameters_{steps}", "serial",
                                                                              steps, [2, 3, 4], [])),
                "oil": _MappedCall(_own(self.oil)),
                "node": _MappedCall(_own(self.node).map(f"nodes_{samples}", "serial", samples, [2], []))}

    def linearise(self, pattern, z, p, amplitude, frequency, starts, lengths, phase):
        """``g`` and ``G_z`` (a :class:`PeriodicJacobian`, not yet factorised) at the states ``z``."""
        ny, steps = self.ny, pattern["steps"]
        (constants,) = pattern["step_constants"](p, [amplitude], [frequency])
        eq, solved = pattern["step"](self._step_starts(z, steps), z[ny:], p, [amplitude], [frequency], constants,
                                     starts, lengths)
        rows, mass_y, _ = self._closing_and_mass(pattern, z, p, amplitude, phase)
        return np.concatenate([eq, rows]), PeriodicJacobian(solved, pattern, mass_y)

    def derivatives(self, pattern, z, p, amplitude, frequency, starts, lengths, phase):
        """At the states ``z``: ``G_p`` (dense, the selected parameters), the force at the sample
        phases [N] and its Jacobians ``R_z`` (sparse) and ``R_p``."""
        ny, degree, steps = self.ny, self.degree, pattern["steps"]
        m, nsel = ny * degree, len(self.selected)
        (jac_p,) = pattern["step_parameters"](self._step_starts(z, steps), z[ny:], p, [amplitude], [frequency],
                                              starts, lengths)
        g_p = np.zeros((pattern["size"], nsel))
        g_p[:steps * m] = jac_p.reshape(steps, nsel, m).transpose(0, 2, 1).reshape(steps * m, nsel)
        g_p[-1] = self._closing_and_mass(pattern, z, p, amplitude, phase)[2]
        scale = self.rig.model.state_scales[0]
        columns, weights = pattern["samples"], pattern["weights"]
        states = np.einsum("sj,sjk->sk", weights, z[columns])
        nodes = np.vstack([amplitude * np.sin(2 * np.pi * phase) / scale, states.T])
        velocity = 2 * np.pi * frequency * amplitude * np.cos(2 * np.pi * phase)
        force, force_y, force_p = pattern["node"](nodes.ravel(order="F"), velocity, p)
        entries = weights[:, :, None] * force_y.reshape(phase.size, 1, ny)
        rows = np.broadcast_to(np.arange(phase.size)[:, None, None], columns.shape)
        r_z = csc_matrix((entries.ravel(), (rows.ravel(), columns.ravel())), shape=(phase.size, pattern["size"]))
        return g_p, force, r_z, force_p.reshape(phase.size, nsel)

    def _step_starts(self, z, steps):
        """Each step's start state, column-major ``ny x steps``: ``y`` at ``phi_0``, then the steps' ends."""
        ny, degree = self.ny, self.degree
        ends = z[ny:].reshape(ny, degree * steps, order="F")[:, degree - 1::degree]
        return np.hstack([z[:ny, None], ends[:, :-1]]).ravel(order="F")

    def _closing_and_mass(self, pattern, z, p, amplitude, phase):
        """The periodicity and oil-mass rows of ``g`` and the mass row's derivatives (states, parameters)."""
        scale = self.rig.model.state_scales[0]
        mass, mass_y, mass_p = pattern["oil"]([amplitude * np.sin(2 * np.pi * phase[0]) / scale], z[:self.ny], p)
        closing = pattern["closing"]
        rows = np.concatenate([z[pattern["last"] + np.array(closing)] - z[closing], [self.mass_scale * float(mass[0])]])
        return rows, self.mass_scale * mass_y, self.mass_scale * mass_p

    def simulated_start(self, p, amplitude, frequency, starts, lengths, discard_cycles: int, settings):
        """``z`` from one CVODES simulation from rest at mid-stroke, ``discard_cycles`` dropped."""
        return simulated_states(self.structure, p, amplitude, frequency, starts, lengths, discard_cycles, settings,
                                self.degree)


def _own(function: ca.Function) -> ca.Function:
    """An independent copy of ``function`` (serialised and read back): a map evaluates its inner
    function in that function's first memory slot, which tests on parallel threads must not share."""
    return ca.Function.deserialize(function.serialize())


class _MappedCall:
    """A CasADi function called through its buffer (numpy in, numpy out, no DM conversion):
    calling it with the inputs returns copies of its outputs as flat column-major arrays."""

    def __init__(self, function: ca.Function):
        self.function = function
        self.sizes = [function.nnz_in(i) for i in range(function.n_in())]
        self.outputs = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        self.buffer, self.trigger = function.buffer()
        for i, out in enumerate(self.outputs):
            self.buffer.set_res(i, memoryview(out))

    def __call__(self, *inputs):
        keep = [np.ascontiguousarray(x, dtype=float).ravel() for x in inputs]
        for i, x in enumerate(keep):
            if x.size != self.sizes[i]:
                raise ValueError(f"{self.function.name()}: input {i} has {x.size} values, expected {self.sizes[i]}")
            self.buffer.set_arg(i, memoryview(x))
        self.trigger()
        return [out.copy() for out in self.outputs]


def _sample_interpolation(steps, offsets, ny: int, degree: int) -> tuple[np.ndarray, np.ndarray]:
    """The states at samples inside steps: ``(samples, degree + 1, ny)`` columns of ``z`` (the step's
    start state, ``y`` at ``phi_0`` for the first step and the previous step's end after it, then its
    collocation states) and ``(samples, degree + 1)`` weights, the Lagrange basis of the collocation
    polynomial through ``[0, radau points]`` at each sample's place ``offsets`` in its step."""
    previous_end = ny + ((steps - 1) * degree + degree - 1) * ny
    start = np.where(steps == 0, 0, previous_end)
    collocation = ny + (steps[:, None] * degree + np.arange(degree)[None, :]) * ny
    bases = np.hstack([start[:, None], collocation])
    nodes = np.concatenate([[0.0], np.asarray(ca.collocation_points(degree, "radau"))])
    weights = np.ones((offsets.size, nodes.size))
    for j, node in enumerate(nodes):
        for m, other in enumerate(nodes):
            if m != j:
                weights[:, j] *= (offsets - other) / (node - other)
    return bases[:, :, None] + np.arange(ny)[None, None, :], weights


@lru_cache(maxsize=16)
def collocation_kernels(structure, transforms, degree: int, mass_row: int, mass_scale: float,
                        jit: bool) -> CollocationKernels:
    """Cached :class:`CollocationKernels` (the compiled library itself is cached on disk)."""
    return CollocationKernels(structure, transforms, degree, mass_row, mass_scale, jit)


def periodic_models(problem, steps_per_cycle: int | None = None) -> list[PeriodicLoopModel]:
    """One :class:`PeriodicLoopModel` per test of ``problem`` (the mesh of :mod:`shockid.fitting.periodic`)."""
    rig = symbolic_rig(*problem.structure)
    row, scale = oil_mass_row(rig, problem.base)
    transforms = tuple(f.transform() for f in problem.damper_free)
    kernels = collocation_kernels(problem.structure, transforms, DEGREE, row, scale, problem.settings.jit)
    monitored = monitored_loops(problem)
    steps = steps_per_cycle or collocation_steps(problem.settings)
    models = []
    for i, loop in enumerate(problem.loops):
        grid = loop.model_grid()[0]
        if len(grid) > FREE_MESH_FACTOR * steps:  # more sample phases than that: the samples fall inside steps
            mesh = loop_mesh(problem, i, FREE_MESH_FACTOR * steps, monitored[i], at_samples=False)
        else:
            starts, lengths, sample_steps = loop_mesh(problem, i, steps, monitored[i])
            mesh = starts, lengths, sample_steps, np.zeros(len(grid))
        models.append(PeriodicLoopModel(kernels, grid, mesh, problem.discard_cycles, problem.settings, monitored[i]))
    return models
