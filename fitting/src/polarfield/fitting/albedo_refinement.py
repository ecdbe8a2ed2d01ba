"""Albedo refinement, Eq 16–17, in the scale-preserving least-squares reading (method.md §6.8, A26–A27).

``ρ_d = κ Σ_K s_k Ĩ_d^k / Σ_K s_k²`` per channel, ``s_k = n_d·ω_k``, ``K_d = {s_k > 0}``;
``ρ_s = κ Σ_K g_k Ĩ_s^k / Σ_K g_k²``, ``g_k = f_σ(ω_k, ω_o, n_s)·(n_s·ω_k)^[ward_cos]`` (``ward_cos``
on by default for ρs, A27). These are the exact minimisers of the printed objectives with the
observation scaled by κ; a Lambertian pixel gives ρ_d = ρ exactly, a Ward pixel ρ_s = ρ_s exactly.
Sums over lights are GEMMs / light-axis reductions.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from .linalg import safe_div


def refine_diffuse_albedo(
    diffuse: Float[Array, "N P 3"], directions: Float[Array, "N 3"], n_d: Float[Array, "P 3"], kappa: float = 1.0, mask=None
) -> Float[Array, "P 3"]:
    """Eq 16: ``κ Σ s Ĩ_d / Σ s²`` per channel on the lit set of ``n_d`` (and `mask` ``(N, P)``, the
    unshadowed samples of the diffuse-normal fit, when given)."""
    s = directions.astype(diffuse.dtype) @ n_d.T  # (N, P)
    s = jnp.maximum(s, 0)  # lit set K_d: s_k > 0
    if mask is not None:
        s = jnp.where(mask, s, 0)
    num = jnp.sum(s[:, :, None] * diffuse, 0)
    den = jnp.sum(s * s, 0)
    return kappa * safe_div(num, den[:, None])


def refine_specular_albedo(specular: Float[Array, "N P"], lobe: Float[Array, "N P"], kappa: float = 1.0) -> Float[Array, " P"]:
    """Eq 17: ``κ Σ g Ĩ_s / Σ g²`` with the lobe values ``g`` ``(N, P)`` (0 off the valid set)."""
    return kappa * safe_div(jnp.sum(lobe * specular, 0), jnp.sum(lobe * lobe, 0))
