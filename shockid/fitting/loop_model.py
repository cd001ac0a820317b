"""Sine-loop forces and their exact parameter sensitivities, integrated by CVODES/IDAS.

The damper's states ``z`` are augmented with their forward sensitivities ``S = dz/dtheta``
(variational equations ``dS/dtau = (df/dz) S + df/dtheta``, built symbolically in SX), so one
integration returns the loop and its Jacobian with respect to the free parameters only. This is
several times cheaper than differentiating the integrator through CasADi's generic AD, which
seeds every entry of the full parameter vector.
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from shockid.core.errors import IntegratorError
from shockid.core.params import flatten
from shockid.fitting.free import apply_free
from shockid.fitting.loops import SineLoop
from shockid.simulation.compiled import IntegratorFactory
from shockid.simulation.parallel import parallel_map
from shockid.simulation.rig import DamperRig
from shockid.simulation.settings import SolverSettings, call_quietly, failure_reason
from shockid.simulation.symbolic import structure_of, symbolic_rig


class LoopSensitivity:
    """``evaluate(theta, base, amplitude, frequency) -> (force [N], dforce/dtheta)`` of one kept cycle.

    The test is a sine ``x = A sin(2 pi tau)`` from rest at mid-stroke; ``discard_cycles`` are
    simulated first and dropped; the kept cycle is sampled at the given ``phases`` (sorted, in [0, 1)).
    """

    def __init__(self, structure: tuple, transforms: tuple[tuple, ...], phases: tuple[float, ...],
                 discard_cycles: int, settings: SolverSettings):
        equations = loop_equations(structure, transforms, settings)
        self.constants, self.initial, self.output = equations.constants, equations.initial, equations.output
        self.integrator = equations.integrators(0.0, [0.0, *(discard_cycles + np.asarray(phases))])
        self.phases, self.n = np.asarray(phases), len(transforms)
        self.evaluate = self._build_evaluate()

    def _build_evaluate(self) -> ca.Function:
        n, points = self.n, self.phases.size
        theta, base = ca.MX.sym("theta", n), ca.MX.sym("base", self.initial.size1_in(1))
        amplitude, frequency = ca.MX.sym("amplitude"), ca.MX.sym("frequency")
        inputs = ca.vertcat(theta, base, amplitude, frequency)
        sol = self.integrator(x0=self.initial(theta, base), p=ca.vertcat(inputs, self.constants(inputs)))
        states = sol["xf"][:, 1:]
        phase = ca.DM(self.phases).T
        velocity = 2 * np.pi * frequency * amplitude * ca.cos(2 * np.pi * phase)
        force, dforce = self.output.map(points)(states, velocity, theta, base)
        jac = ca.reshape(dforce, n, points).T if n else ca.MX(points, 0)
        return ca.Function("loop_eval", [theta, base, amplitude, frequency], [force.T, jac],
                           ["theta", "base", "amplitude", "frequency"], ["force", "jacobian"])


class LoopEquations:
    """The sine test's states and their sensitivities to the free parameters (``transforms``) as a DAE
    in normalised time, with the functions of its constants, start and force: what
    :class:`LoopSensitivity` needs apart from its phase grid, built once per structure and free set."""

    def __init__(self, structure: tuple, transforms: tuple[tuple, ...], settings: SolverSettings):
        rig = symbolic_rig(*structure)
        names = structure[1]
        n = len(transforms)
        theta = ca.SX.sym("theta", n)
        base = ca.SX.sym("base", len(names))
        amplitude, frequency, tau = ca.SX.sym("amplitude"), ca.SX.sym("frequency"), ca.SX.sym("tau")
        p = ca.vertcat(*apply_free(base, transforms, [theta[i] for i in range(n)]))
        velocity = 2 * np.pi * frequency * amplitude * ca.cos(2 * np.pi * tau)
        ode = ca.substitute(ca.substitute(rig.zdot, rig.v, velocity), rig.p, p) / frequency
        sens = ca.SX.sym("S", rig.z.shape[0], n)
        dsens = ca.mtimes(ca.jacobian(ode, rig.z), sens) + ca.jacobian(ode, theta)
        inputs = ca.vertcat(theta, base, amplitude, frequency)
        # merge repeated subexpressions; compute the parameter-only ones once per call, not per step
        rates, constants, definitions = ca.extract_parametric(ca.cse(ca.vertcat(ode, ca.vec(dsens))), inputs)
        self.constants = ca.Function("loop_constants", [inputs], [ca.vertcat(ca.SX(0, 1), *definitions)])
        dae = {"x": ca.vertcat(rig.z, ca.vec(sens)), "p": ca.vertcat(inputs, *constants), "t": tau, "ode": rates}
        self.integrators = IntegratorFactory("loop_sens", settings, dae)
        z0 = rig.initial(p)
        self.initial = ca.Function("loop_x0", [theta, base], [ca.vertcat(z0, ca.vec(ca.jacobian(z0, theta)))])
        force = rig.outputs(rig.z, rig.v, p)[0]
        dforce = ca.mtimes(ca.jacobian(force, rig.z), sens) + ca.jacobian(force, theta)
        self.output = ca.Function("loop_force", [ca.vertcat(rig.z, ca.vec(sens)), rig.v, theta, base],
                                  [force, dforce])


@lru_cache(maxsize=16)
def loop_equations(structure, transforms, settings) -> LoopEquations:
    """Cached :class:`LoopEquations`."""
    return LoopEquations(structure, transforms, settings)


@lru_cache(maxsize=64)
def loop_sensitivity(structure, transforms, phases, discard_cycles, settings) -> LoopSensitivity:
    """Cached :class:`LoopSensitivity` (built once per structure (topology, flat names), free set,
    phase grid and tolerances; parameter values, start values included, are inputs)."""
    return LoopSensitivity(structure, transforms, phases, discard_cycles, settings)


def loop_forces(parameters, loops: list[SineLoop], settings: SolverSettings,
                discard_cycles: int = 1) -> list[np.ndarray]:
    """Model force [N] at every kept sample of each loop, by a plain integration (no sensitivities).

    ``parameters`` is one parameter set or one per loop. Deterministic for given
    inputs: a saved model reproduces these numbers exactly.
    """
    per_loop = parameters if isinstance(parameters, (list, tuple)) else [parameters] * len(loops)
    models = []
    for loop, params in zip(loops, per_loop):
        DamperRig(params, settings).check_stroke(-loop.amplitude, loop.amplitude)
        grid, inverse = loop.model_grid()
        models.append((loop_sensitivity(structure_of(params), (), grid, discard_cycles, settings),
                       np.array(list(flatten(params).values())), inverse))

    def one(k):
        model, base, inverse = models[k]
        try:
            force, _ = model.evaluate(np.zeros(0), base, loops[k].amplitude, loops[k].frequency)
        except RuntimeError as err:
            raise IntegratorError(f"{loops[k].name}: {settings.method.upper()} failed on this test: "
                                  f"{failure_reason(err)}") from None
        return np.asarray(force).ravel()[inverse]

    return call_quietly(parallel_map, one, range(len(loops)))
