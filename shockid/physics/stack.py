"""Tapered shim stacks: a stepped annular plate, with one crossover gap closing smoothly.

Shims clamped at a common inner radius ``b`` and in contact bend together: at each radius the
rigidity is the sum over the shims that reach it, ``D(r) = E sum_{a_i > r} t_i^3 / (12 (1 - nu^2))``
(free sliding, linear Kirchhoff plates). The stack is a stepped plate clamped at ``b``, free at the
face shim's radius ``a``, under uniform pressure on the face shim. It is solved in closed form:
in each ring ``phi = dw/dr = H(r)/(D r) + alpha r / 2 + beta / r`` with the load terms of the
shear ``Q = q (r^2 - a^2) / (2 r)``; slope and radial moment are carried across each step
(explicit 2 x 2 relations), the clamp fixes ``phi(b) = 0`` and the free edge ``M_r(a) = 0``.
A stack of equal-diameter shims is exactly ``disc.edge_deflection`` with ``sum t^3``.

Shims are given from the face (largest) backwards with non-increasing radii (the structure, not
the values, decides the rings, so radii and thicknesses may be CasADi symbols).
"""

from __future__ import annotations

from .smooth import log, smooth_max0


def _g(x):
    return x * x / 4.0 - log(x) / 2.0


def _h(x):
    return x ** 4 / 16.0 - x * x * log(x) / 4.0 + x * x / 8.0


def _j(x):
    return x ** 4 / 64.0 - x * x * log(x) / 8.0 + x * x / 8.0


def _rings(shims, youngs_modulus, nu):
    """``(outer radii, rigidities)`` of the rings from the clamp outwards."""
    factor = youngs_modulus / (12.0 * (1.0 - nu * nu))
    remaining = 0.0
    for _, thickness in shims:
        remaining = remaining + thickness ** 3
    radii, rigidities = [], []
    for radius, thickness in reversed(shims):
        radii.append(radius)
        rigidities.append(factor * remaining)
        remaining = remaining - thickness ** 3
    return radii, rigidities


def _solve_rings(clamp, radii, rigidities, nu):
    """Ring constants ``[(x_in, x_out, D, alpha, beta)]`` for unit pressure and unit face radius."""
    face = radii[-1]
    xb = clamp / face
    d = rigidities[0]
    alpha = (0.0, 1.0)  # affine in the unknown alpha of the first ring: (constant, coefficient)
    beta = (-_h(xb) / d, -xb * xb / 2.0)
    rings, x_in = [], xb
    for k, radius in enumerate(radii):
        x = radius / face
        rings.append((x_in, x, d, alpha, beta))
        if k + 1 < len(radii):
            phi = tuple(_h(x) / (d * x) * (i == 0) + alpha[i] * x / 2.0 + beta[i] / x for i in (0, 1))
            moment = tuple(d * ((1 + nu) * alpha[i] / 2.0 - (1 - nu) * beta[i] / (x * x)) for i in (0, 1))
            d = rigidities[k + 1]
            s = tuple(phi[i] - _h(x) / (d * x) * (i == 0) for i in (0, 1))
            t = tuple(x * moment[i] / d for i in (0, 1))
            alpha = tuple(((1 - nu) * s[i] + t[i]) / x for i in (0, 1))
            beta = tuple(((1 + nu) * s[i] - t[i]) * x / 2.0 for i in (0, 1))
            x_in = x
    # free edge: M_r(1) = -[G(1) - (1 - nu) H(1)] - D [(1 + nu) alpha / 2 - (1 - nu) beta] = 0
    m = tuple(d * ((1 + nu) * alpha[i] / 2.0 - (1 - nu) * beta[i]) for i in (0, 1))
    alpha1 = -(_g(1.0) - (1 - nu) * _h(1.0) + m[0]) / m[1]
    return [(xi, xo, dk, a[0] + a[1] * alpha1, b[0] + b[1] * alpha1) for xi, xo, dk, a, b in rings]


def _deflection_and_slope(rings, x):
    """``(w, dw/dx)`` at ``x`` (the end of one ring) for unit pressure and unit face radius."""
    w = 0.0
    for x_in, x_out, d, alpha, beta in rings:
        w = w + (_j(x_out) - _j(x_in)) / d + alpha * (x_out * x_out - x_in * x_in) / 4.0 \
            + beta * (log(x_out) - log(x_in))
        slope = _h(x_out) / (d * x_out) + alpha * x_out / 2.0 + beta / x_out
        if x_out is x:
            return w, slope
    return w, slope


def stack_compliance(clamp_radius, shims, youngs_modulus, nu):
    """Face-edge deflection per unit pressure [m/Pa] of a stack of shims in full contact.

    ``shims``: ``(outer_radius [m], thickness [m])`` from the face shim backwards, radii non-increasing.
    """
    radii, rigidities = _rings(shims, youngs_modulus, nu)
    face = radii[-1]
    w, _ = _deflection_and_slope(_solve_rings(clamp_radius, radii, rigidities, nu), 1.0)
    return w * face ** 4


def stack_deflection(pressure, clamp_radius, shims, youngs_modulus, nu):
    """Face-edge deflection [m] of a tapered stack in full contact under ``pressure`` [Pa] (linear)."""
    return pressure * stack_compliance(clamp_radius, shims, youngs_modulus, nu)


def crossover_law(clamp_radius, front, crossover, rear, youngs_modulus, nu):
    """``(c_pre [m/Pa], c_post [m/Pa], contact pressure q* [Pa])`` of a stack with a crossover gap.

    ``front`` (face shims), ``crossover`` ``(radius, thickness)`` and ``rear`` (ramp shim first),
    each ``(outer_radius, thickness)``, radii non-increasing within ``front`` and ``rear``,
    ``crossover radius < every rear radius <= every front radius``. Before contact the rear shims
    bend with the stack only inside the crossover radius ``a_c`` (they carry on straight beyond):
    the face-edge compliance is ``c_pre``. The clearance ``t_c`` at the ramp shim's radius ``a_r``
    closes at ``q* = t_c / (w(a_r) - w(a_c) - w'(a_c) (a_r - a_c))`` per unit pressure; after it
    the whole stack bends in contact, compliance ``c_post``. Radii and thicknesses may be CasADi symbols.
    """
    a_c, t_c = crossover
    a_r = rear[0][0]
    pre = list(front) + [(a_c, t) for _, t in rear] + [crossover]
    radii, rigidities = _rings(pre, youngs_modulus, nu)
    face = radii[-1]
    rings = _solve_rings(clamp_radius, radii, rigidities, nu)
    w_face, _ = _deflection_and_slope(rings, 1.0)
    ring_out = [r[1] for r in rings]
    w_c, slope_c = _deflection_and_slope(rings, ring_out[len(rear)])  # ring ending at a_c
    w_r = _deflection_at(rings, a_r / face)
    opening = (w_r - w_c - slope_c * (a_r - a_c) / face) * face ** 4
    c_pre = w_face * face ** 4
    c_post = stack_compliance(clamp_radius, list(front) + list(rear) + [crossover], youngs_modulus, nu)
    return c_pre, c_post, t_c / opening


def crossover_stack_deflection(pressure, clamp_radius, front, crossover, rear, youngs_modulus, nu, width):
    """Face-edge deflection [m] of a stack with a crossover gap, stiffening when the gap closes.

    The stack of :func:`crossover_law`: ``w = c_pre q - (c_pre - c_post) [s(q - q*) - s(-q*)]``,
    ``s = smooth_max0(., width)``, ``width`` [Pa] the smoothing of the transition. The ``s(-q*)``
    term makes ``w(0) = 0`` exactly; the law departs from the sharp knee by at most
    ``(c_pre - c_post) width / 2`` (at ``q = q*``), and by ``(c_pre - c_post) width^2 / (4 |q - q*|)``
    away from it.
    """
    c_pre, c_post, contact_pressure = crossover_law(clamp_radius, front, crossover, rear, youngs_modulus, nu)
    closing = smooth_max0(pressure - contact_pressure, width) - smooth_max0(-contact_pressure, width)
    return c_pre * pressure - (c_pre - c_post) * closing


def _deflection_at(rings, x):
    """Deflection for unit pressure and face radius at ``x`` inside the outermost ring (the face shim)."""
    w = 0.0
    for x_in, x_out, d, alpha, beta in rings[:-1]:
        w = w + (_j(x_out) - _j(x_in)) / d + alpha * (x_out * x_out - x_in * x_in) / 4.0 \
            + beta * (log(x_out) - log(x_in))
    x_in, _, d, alpha, beta = rings[-1]
    return w + (_j(x) - _j(x_in)) / d + alpha * (x * x - x_in * x_in) / 4.0 + beta * (log(x) - log(x_in))
