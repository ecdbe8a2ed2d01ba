"""Batched fixed-iteration Levenberg–Marquardt for small per-pixel least squares.

The hot-path solver of the specular normal (Eq 13), the lobe fit (Eq 15) (:func:`lm2`, 2 parameters)
and the joint n_s/σ fit (:func:`lm_rows`, 4 parameters), in plain JAX and without
a solver library (conventions rule 12; fitting.md §3, §7: 20–100× faster than vmapped library
solvers). Every pixel runs the same fixed number of iterations, so no lane waits on another and no
``while_loop`` is involved; the normal equations come from analytic Jacobians supplied by the caller.

The problem is given by two functions on a batch of ``P`` pixels:

- ``evaluate(x) -> (cost, JᵀJ, Jᵀr)``: ``Σ r²`` and the normal equations at ``x`` in one pass
  (2 parameters: ``JᵀJ = (a, b, c)`` for ``[[a, b], [b, c]]`` and ``Jᵀr = (g0, g1)``, each ``(P,)``);
- ``update(x, d…) -> x'``: apply a step (an addition, or a retraction on the sphere).

A step is accepted per pixel when the cost decreases; the damping ``λ`` is scaled by 0.3 on success and
by 10 on failure (Marquardt's diagonal scaling). ``error`` is ``||∇Σr²|| = 2||Jᵀr||`` at the result,
the metric of the paper's Table 3 (JAXopt's ``state.error``).
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp


class LMResult(NamedTuple):
    """Result of :func:`lm2`: parameters, final cost, gradient norm and a converged flag."""

    x: object
    cost: jnp.ndarray
    error: jnp.ndarray
    converged: jnp.ndarray


def lm2(
    x0,
    evaluate: Callable,
    update: Callable,
    iterations: int,
    lam0: float = 1e-2,
    gtol: float = 1e-4,
) -> LMResult:
    """Run `iterations` damped Gauss–Newton (LM) steps on every pixel; see the module docstring.

    ``evaluate(x) -> (cost, (a, b, c), (g0, g1))`` gives the cost and the normal equations in one pass
    (the Jacobian at a candidate is computed together with its cost, so each iteration costs one
    evaluation)."""

    def body(_, carry):
        x, lam, f, h, g = carry
        a, b, c = h
        d0, d1 = _solve2(a * (1 + lam) + 1e-12, b, c * (1 + lam) + 1e-12, -g[0], -g[1])
        xn = update(x, d0, d1)
        fn, hn, gn = evaluate(xn)
        ok = _improves(fn, f)
        pick = lambda new, old: jnp.where(_bcast(ok, new), new, old)  # noqa: E731
        x = jax.tree_util.tree_map(pick, xn, x)
        h = jax.tree_util.tree_map(pick, hn, h)
        g = jax.tree_util.tree_map(pick, gn, g)
        return x, _next_damping(ok, lam), jnp.where(ok, fn, f), h, g

    f0, h0, g0 = evaluate(x0)
    p = f0.shape[0]
    x, _, f, _, g = jax.lax.fori_loop(0, iterations, body, (x0, jnp.full((p,), lam0, f0.dtype), f0, h0, g0))
    err = 2 * jnp.sqrt(g[0] * g[0] + g[1] * g[1])
    return LMResult(x, f, err, err <= gtol)


def _improves(cost_new, cost):
    """The step is taken where the cost decreases (and stays finite)."""
    return jnp.isfinite(cost_new) & (cost_new < cost)


def _next_damping(ok, lam):
    """Marquardt's schedule: λ × 0.3 after a taken step, × 10 after a refused one, in [1e-9, 1e9]."""
    return jnp.clip(jnp.where(ok, lam * 0.3, lam * 10), 1e-9, 1e9)


def _bcast(ok, like):
    return jnp.reshape(ok, ok.shape + (1,) * (like.ndim - ok.ndim))


def _solve2(a, b, c, r0, r1):
    det = a * c - b * b
    ok = det > 0
    inv = 1 / jnp.where(ok, det, 1)
    return jnp.where(ok, (c * r0 - b * r1) * inv, 0), jnp.where(ok, (a * r1 - b * r0) * inv, 0)


def upper_index(i: int, j: int, k: int) -> int:
    """Position of entry ``(i, j)`` (either order) of a symmetric ``k × k`` matrix in its row-major
    upper triangle ``(0,0), (0,1), …, (0,k−1), (1,1), …``."""
    i, j = min(i, j), max(i, j)
    return i * k - i * (i - 1) // 2 + (j - i)


def symmetric(upper, k: int):
    """``(P, k, k)`` from the row-major upper triangle (a tuple of ``(P,)`` entries)."""
    return jnp.stack([jnp.stack([upper[upper_index(i, j, k)] for j in range(k)], -1) for i in range(k)], -2)


def _cholesky_upper(upper, b, k: int):
    """Solve the SPD system given by its row-major upper triangle and right-hand side (tuples of
    ``(P,)`` arrays) by an unrolled Cholesky (k static, small). No ``(P, k, k)`` array is built:
    every entry stays a separate, fusible elementwise value; non-positive pivots give 0."""
    L = [[None] * k for _ in range(k)]
    ok = None
    for i in range(k):
        for j in range(i + 1):
            s = upper[upper_index(i, j, k)]
            for m in range(j):
                s = s - L[i][m] * L[j][m]
            if i == j:
                good = s > 0
                ok = good if ok is None else ok & good
                L[i][i] = jnp.sqrt(jnp.where(good, s, 1))
            else:
                L[i][j] = s / L[j][j]
    y = [None] * k
    for i in range(k):
        s = b[i]
        for m in range(i):
            s = s - L[i][m] * y[m]
        y[i] = s / L[i][i]
    x = [None] * k
    for i in reversed(range(k)):
        s = y[i]
        for m in range(i + 1, k):
            s = s - L[m][i] * x[m]
        x[i] = s / L[i][i]
    return tuple(jnp.where(ok, xi, 0) for xi in x)


def lm_rows(x0: tuple, evaluate: Callable, update: Callable, iterations: int, lam0: float = 1e-2, gtol: float = 1e-4,
            first: Callable | None = None) -> LMResult:
    """:func:`lm2` for ``k`` parameters, with everything per pixel as ``(P,)`` rows.

    - `x0`: the state, a tuple of ``(P,)`` arrays (parameters and anything `update` derives from them);
    - ``evaluate(x) -> (cost, JᵀJ, Jᵀr)``: ``JᵀJ`` its row-major upper triangle (:func:`upper_index`)
      and ``Jᵀr`` as tuples of ``(P,)`` arrays;
    - ``update(x, d) -> x'`` with ``d`` a tuple of ``k`` ``(P,)`` steps;
    - `first`, if given, evaluates the start instead of `evaluate` (a caller holding parts of it).

    The loop carries one ``(R, P)`` array (state, cost, normal equations): the accept-or-keep choice
    is then one kernel, not one per value (on CPU each small kernel costs more than its arithmetic).
    ``result.x`` is the state tuple."""
    f0, h0, g0 = (evaluate if first is None else first)(x0)
    nx, nh, k = len(x0), len(h0), len(g0)

    def pack(x, f, h, g):
        return jnp.stack([*x, f, *h, *g])

    def unpack(rows):
        r = tuple(rows[i] for i in range(rows.shape[0]))
        return r[:nx], r[nx], r[nx + 1:nx + 1 + nh], r[nx + 1 + nh:]

    def body(_, carry):
        rows, lam = carry
        x, f, h, g = unpack(rows)
        damped = list(h)
        for i in range(k):
            ii = upper_index(i, i, k)
            damped[ii] = h[ii] * (1 + lam) + 1e-12
        d = _cholesky_upper(tuple(damped), tuple(-gi for gi in g), k)
        xn = update(x, d)
        fn, hn, gn = evaluate(xn)
        ok = _improves(fn, f)
        rows = jnp.where(ok[None, :], pack(xn, fn, hn, gn), rows)
        return rows, _next_damping(ok, lam)

    rows0 = pack(x0, f0, h0, g0)
    rows, _ = jax.lax.fori_loop(0, iterations, body, (rows0, jnp.full(f0.shape, lam0, rows0.dtype)))
    x, f, _, g = unpack(rows)
    err = 2 * jnp.sqrt(sum(gi * gi for gi in g))
    return LMResult(x, f, err, err <= gtol)
