"""The per-camera pipeline of method.md §7 on one batch of pixels.

:func:`fit_batch` runs every step on a fixed-size batch of ``P`` pixels (light-major stacks) and
returns a dict of per-pixel maps; it is jitted once per (method, batch size, light count), so edge
tiles are padded rather than recompiled. Steps, in order:

1. separation (Eq 3); 2. overexposure removal (Alg 1) on each sequence, per channel;
3. initial albedos (Eq 7), gradient synthesis (Eq 8–9), initial normals (Eq 10);
4. diffuse normal (Eq 12, closed form + active set), specular normal (Eq 13, batched LM), fusion;
5. σ (Eq 15, log-LM) in the reference-axis tangent frame; by default ([P]) n_s and σ are then refined
   jointly on the Ward lobe (:mod:`~polarfield.fitting.lobe_normal`); anisotropy ς, roughness γ;
6. refined albedos (Eq 16–17);
7. ζ, visibility, inter-reflection (Eq 4), occlusion (Eq 5) with the refined normals, and the
   shadow-compensated albedos.

``method="ma2007"`` is the gradient-only baseline (Ma et al. 2007): separation, initial albedos and
gradient normals, no overexposure removal and no refinement. Pixels flagged as background or with
non-finite samples get zero maps and their code; they run through the same fixed-iteration kernels,
so they never stall a batch.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass
from functools import partial

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from . import albedo_refinement, anisotropy, diffuse_normal, fusion, gradient_normals, initial_albedo
from . import interreflection, lobe_fit, lobe_normal, occlusion, overexposure, separation, shadow_removal, specular_normal, visibility, ward
from .codes import Code, flag
from .linalg import gray


_M_PAPER = overexposure.M_PAPER
#: Lobe energy Σ_k A_k f_σ cos on the sampled lights below which Eq 17 is not trusted (ideal: ≈ 0.8–1).
UNSAMPLED_ENERGY = 0.25


@dataclass(frozen=True)
class FitConfig:
    """Every option of the method (defaults = method.md's recommended readings)."""

    method: str = "paper"  # "paper" | "ma2007"
    c_d: float = separation.C_D_PAPER
    c_s: float = separation.C_S_PAPER
    clamp_specular: bool = False
    overexposure: bool = True
    overexposure_iterations: int = _M_PAPER
    overexposure_mode: str = "single"
    overexposure_replace: str = "neighbour"
    overexposure_delta_scope: str = "global"
    diffuse_iterations: int = diffuse_normal.ACTIVE_SET_ITERATIONS
    specular_iterations: int = specular_normal.ITERATIONS
    specular_clamp: bool = False
    lobe_iterations: int = lobe_fit.ITERATIONS
    #: "joint": refine n_s and σ jointly on the Ward lobe after Eq 13 / Eq 15 ([P], lobe_normal.py);
    #: "none": the literal paper (n_s from Eq 13, σ from Eq 15 with it).
    specular_refine: str = "joint"
    joint_iterations: int = lobe_normal.ITERATIONS
    #: Lights per pixel in the joint fit, nearest the specular peak (lobe_normal.py); 0 = all.
    lobe_lights: int = lobe_normal.LOBE_LIGHTS
    lobe_form: str = "paper"  # "paper" | "tan2"
    #: Foreshortening cosine in the σ fit. On by default: the simulated and real radiance carry the
    #: cosine (method.md §10.6 renders with it); the paper's printed form (False) biases σ.
    sigma_ward_cos: bool = True
    rho_s_ward_cos: bool = True  # A27 default
    #: The paper's constraint pre-filter n·ω > 0 (§4.6, App. B); False only for the ablation.
    prefilter: bool = True
    tau_norm: str = "paper"
    tau_min: float = shadow_removal.TAU_MIN
    zeta_percentile: float = visibility.ZETA_PERCENTILE
    literal_anisotropy: bool = False
    #: Refit with per-pixel light directions from a first pass's depth ([P], near_light.py).
    near_lights: bool = False
    #: Cast-shadow rejection passes of the diffuse normal ([P], diffuse_normal.py; 0 = Eq 12 as printed).
    shadow_passes: int = 0
    shadow_fraction: float = diffuse_normal.SHADOW_FRACTION

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Rig:
    """Per-capture constants of one camera view, as arrays (numpy or jax)."""

    dirs_d: object  # (N, 3) directions for the diffuse sequence (cross LEDs)
    dirs_s: object  # (N, 3) directions for the specular sequence (parallel LEDs)
    solid_angles: object  # (N,) A_k
    reference_axis: object  # (3,) camera x axis in world coordinates (tangent rule)
    kappa: float = 1.0
    #: (N, 3) LED positions (metres) of each sequence, for the near-light pass (near_light.py)
    positions_d: object = None
    positions_s: object = None
    #: (N, m ≥ lobe_lights) light-neighbour table of `dirs_s` (lobe_normal.lobe_neighbourhoods), built
    #: once per tile by the caller; None: built once per fit_batch call
    lobe_table: object = None


#: Maps returned by :func:`fit_batch` for each method, with their channel counts.
MAPS_MA2007 = {
    "rho_d_init": 3, "rho_s_init": 1, "normal_init_d": 3, "normal_init_s": 3, "code": 1,
}
MAPS_PAPER = {
    **MAPS_MA2007,
    "normal_d": 3, "normal_s": 3, "normal_s_eq13": 3, "normal_f": 3, "corr": 2, "fusion_weights": 2,
    "sigma": 2, "tangent": 3, "anisotropy": 1, "roughness": 1,
    "rho_d": 3, "rho_s": 1, "zeta_d": 1, "zeta_s": 1,
    "rho_inter_d": 3, "rho_inter_s": 1, "tau_d": 1, "tau_s": 1,
    "rho_d_shadowfree": 3, "rho_s_shadowfree": 1,
    "visibility_d": -1, "visibility_s": -1,  # (N,) booleans per pixel, bit-packed on output
}


def maps_of(method: str) -> dict:
    return MAPS_PAPER if method == "paper" else MAPS_MA2007


def fit_batch(
    cross: Float[Array, "N P 3"],
    parallel: Float[Array, "N P 3"],
    omega_o: Float[Array, "P 3"],
    foreground: jnp.ndarray,
    rig: Rig,
    scalars: dict,
    config: FitConfig = FitConfig(),
    dark=None,
    points=None,
) -> dict:
    """Run the method on one batch; see the module docstring.

    **Arguments:**
    - `cross`, `parallel`: light-major OLAT stacks paired by light, ``(N, P, 3)``.
    - `omega_o`: view directions ``(P, 3)``; `foreground`: ``(P,)`` bool (False → BACKGROUND).
    - `rig`: directions, solid angles, tangent reference axis and κ.
    - `scalars`: ``epsilon_d, epsilon_s, delta_d, delta_s`` (Alg 1, data units; ignored when
      overexposure removal is off).
    - `config`: :class:`FitConfig` (static).
    - `dark`: optional ``(P,)`` gray dark-frame level; ζ is then ``c_d·dark`` for the diffuse sequence
      and ``c_s·dark`` for the specular one (method.md §4.2) instead of the low percentile.

    - `points`: optional ``(P, 3)`` world points of the pixels (near-light pass, near_light.py): each
      pixel then gets its own light directions from `rig.positions_d/_s` and its samples are scaled
      to the stage centre's irradiance; without it the lights are distant (the method as printed).

    **Returns:** dict name → ``(P, c)`` arrays (see :data:`MAPS_PAPER`); ``code`` is int32.
    """
    kappa = jnp.asarray(rig.kappa, cross.dtype)
    if points is None:
        return _fit_batch_jit(cross, parallel, omega_o, foreground, rig.dirs_d, rig.dirs_s, rig.solid_angles,
                              rig.reference_axis, kappa, scalars, config, dark, rig.lobe_table)
    if rig.positions_d is None or rig.positions_s is None:
        raise ValueError("fit_batch: points need the rig's LED positions (Rig.positions_d, Rig.positions_s)")
    return _fit_batch_near_jit(cross, parallel, omega_o, foreground, rig.dirs_s, rig.positions_d, rig.positions_s, rig.solid_angles,
                               rig.reference_axis, kappa, scalars, config, dark, points, rig.lobe_table)


def lobe_table(dirs_s, config: FitConfig):
    """The joint fit's light-neighbour table for `dirs_s` (:func:`lobe_normal.lobe_neighbourhoods`),
    or None where `config` does not use one. Numpy when `dirs_s` is concrete (build it once per
    tile and pass it in :class:`Rig`), ``lax.top_k`` when traced (≈ 3.5 ms per N = 346 table here)."""
    if config.method == "paper" and config.specular_refine == "joint" and 0 < config.lobe_lights < dirs_s.shape[0]:
        return lobe_normal.lobe_neighbourhoods(dirs_s, config.lobe_lights)
    return None


def _in_chunks(body, light_major, pixel_major, p: int, chunk: int):
    """``body(*light_major, *pixel_major)`` over sub-batches of `chunk` pixels with ``lax.map`` (one
    call when `chunk` does not divide `p`); `light_major` are ``(N, P, …)``, `pixel_major` ``(P, …)``
    or None. Each pixel is independent, so the result is the per-pixel one."""
    if chunk <= 0 or p <= chunk or p % chunk:
        return body(*light_major, *pixel_major)
    k = p // chunk
    xs = tuple(x.reshape((x.shape[0], k, chunk) + x.shape[2:]).swapaxes(0, 1) for x in light_major)
    xs += tuple(None if x is None else x.reshape((k, chunk) + x.shape[1:]) for x in pixel_major)
    out = jax.lax.map(lambda a: body(*a), xs)
    return {name: v.reshape((p,) + v.shape[2:]) for name, v in out.items()}


@partial(jax.jit, static_argnames=("config",))
def _fit_batch_near_jit(cross, parallel, omega_o, foreground, dirs_s, pos_d, pos_s, solid_angles, ref_axis, kappa, scalars, config,
                        dark, points, table=None):
    """:func:`fit_batch` with per-pixel light directions: the body is vmapped over pixels (one pixel
    per instance), the joint fit's light-neighbour table comes from the stage centre's directions."""
    from .near_light import local_lights

    dt = cross.dtype
    pos_d, pos_s, points = pos_d.astype(dt), pos_s.astype(dt), points.astype(dt)
    dirs_d, gain_d = local_lights(pos_d, points)
    dirs_px, gain_s = local_lights(pos_s, points)
    cross = cross * gain_d.T[:, :, None]
    parallel = parallel * gain_s.T[:, :, None]
    table = lobe_table(dirs_s.astype(dt), config) if table is None else table
    # The quadrature weights seen from the point: a light at distance |p − X| instead of |p|
    # subtends |p|²/|p − X|² times its solid angle from the centre.
    local_a = solid_angles.astype(dt)[None, :] / gain_d

    def one(cr, pa, wo, fg, dd, ds, aa, dk):
        res = _fit_body(cr[:, None], pa[:, None], wo[None], fg[None], dd, ds, aa, ref_axis, kappa, scalars, config,
                        None if dk is None else dk[None], lobe_table=table)
        return {k: v[0] for k, v in res.items()}

    # Sub-batches of NEAR_CHUNK pixels (measured at P = 4096: 1024 → 5.1k px/s, one body 4.4k,
    # 256 → 3.2k; per-pixel results, hence the same up to float rounding).
    return _in_chunks(jax.vmap(one, in_axes=(1, 1, 0, 0, 0, 0, 0, 0)), (cross, parallel),
                      (omega_o, foreground, dirs_d, dirs_px, local_a, dark), cross.shape[1], NEAR_CHUNK)


#: Pixels per sub-batch inside one jitted :func:`fit_batch` call. The body runs over sub-batches of
#: this size with ``lax.map``, so its ``(N, chunk)`` intermediates (a few dozen per step) stay in
#: cache instead of streaming ``(N, P)`` arrays through memory (measured back to back at P = 4096:
#: +0–10 % end to end, within the shared machine's noise). Each pixel is independent, so the result
#: is the same. ``POLARFIELD_FIT_CHUNK=0`` runs one body.
CHUNK = int(os.environ.get("POLARFIELD_FIT_CHUNK", "1024"))
#: The same for the near-light pass (per-pixel directions: (chunk, N, 3) arrays per step).
NEAR_CHUNK = int(os.environ.get("POLARFIELD_FIT_NEAR_CHUNK", "1024"))


@partial(jax.jit, static_argnames=("config",))
def _fit_batch_jit(cross, parallel, omega_o, foreground, dirs_d, dirs_s, solid_angles, ref_axis, kappa, scalars, config, dark=None,
                   table=None):
    # the neighbour table once per call, not once per sub-batch
    table = lobe_table(dirs_s.astype(cross.dtype), config) if table is None else table

    def one(cr, pa, wo, fg, dk):
        return _fit_body(cr, pa, wo, fg, dirs_d, dirs_s, solid_angles, ref_axis, kappa, scalars, config, dk, table)

    return _in_chunks(one, (cross, parallel), (omega_o, foreground, dark), cross.shape[1], CHUNK)


def _correlation(model, signal, valid):
    """Cosine similarity of two ``(N, P)`` stacks over the `valid` lights, per pixel (0 when empty)."""
    m = jnp.where(valid, model, 0)
    i = jnp.where(valid, signal, 0)
    den = jnp.sqrt(jnp.sum(m * m, 0) * jnp.sum(i * i, 0))
    return jnp.where(den > 0, jnp.sum(m * i, 0) / jnp.where(den > 0, den, 1), 0)


def _fit_body(cross, parallel, omega_o, foreground, dirs_d, dirs_s, solid_angles, ref_axis, kappa, scalars, config, dark=None,
              lobe_table=None):
    dt = cross.dtype
    dirs_d = dirs_d.astype(dt)
    dirs_s = dirs_s.astype(dt)
    a_k = solid_angles.astype(dt)
    n_l, p, _ = cross.shape

    finite = jnp.all(jnp.isfinite(cross) & jnp.isfinite(parallel), axis=(0, 2))
    cross = jnp.where(finite[None, :, None], cross, 0)
    parallel = jnp.where(finite[None, :, None], parallel, 0)
    live = foreground & finite
    base_code = flag(~foreground, Code.BACKGROUND) | flag(~finite, Code.NONFINITE)

    # 2. separation (Eq 3)
    lam_d, lam_s = separation.separate(cross, parallel, config.c_d, config.c_s, config.clamp_specular)

    # 3. overexposure removal (Alg 1), per pixel and channel
    if config.method == "paper" and config.overexposure:
        def alg1(x, eps, delta):
            flat = x.reshape(n_l, p * 3)
            out = overexposure.remove_overexposure(
                flat, eps, delta if config.overexposure_delta_scope == "global" else None,
                config.overexposure_iterations, config.overexposure_mode, config.overexposure_replace,
                config.overexposure_delta_scope)
            return out.reshape(n_l, p, 3)
        lam_d = alg1(lam_d, scalars["epsilon_d"], scalars["delta_d"])
        lam_s = alg1(lam_s, scalars["epsilon_s"], scalars["delta_s"])
    gray_d = gray(lam_d)
    gray_s = gray(lam_s)

    # 4. initialisation (Eq 7–10)
    rho_d0 = initial_albedo.initial_diffuse_albedo(lam_d, a_k, kappa)
    rho_s0 = initial_albedo.initial_specular_albedo(gray_s, a_k, kappa)
    grad_d = gradient_normals.synthesize_gradients(lam_d, dirs_d, a_k, kappa)
    grad_s = gradient_normals.synthesize_gradients(gray_s, dirs_s, a_k, kappa)
    n_d0, _ = gradient_normals.diffuse_initial_normal(grad_d, rho_d0)
    n_s0 = gradient_normals.specular_initial_normal(grad_s, omega_o)

    out = {
        "rho_d_init": rho_d0, "rho_s_init": rho_s0[:, None], "normal_init_d": n_d0, "normal_init_s": n_s0,
    }
    code = base_code
    if config.method == "paper":
        nd = diffuse_normal.fit_diffuse_normal(gray_d, dirs_d, n_d0, config.diffuse_iterations, prefilter=config.prefilter,
                                               shadow_passes=config.shadow_passes, shadow_fraction=config.shadow_fraction)
        ns = specular_normal.fit_specular_normal(gray_s, dirs_s, omega_o, n_s0, config.specular_iterations, config.specular_clamp,
                                                 prefilter=config.prefilter)
        if config.specular_refine == "joint":
            # Eq 15 solved jointly with n_s, from the isotropic-grid start, on the lights around the
            # specular peak (lobe_normal.py); the full-set lobe geometry is built once, after it.
            jn = lobe_normal.fit_lobe_and_normal(gray_s, dirs_s, omega_o, ns.normal, None, ref_axis, config.joint_iterations,
                                                 config.lobe_form, config.sigma_ward_cos, config.lobe_lights, lobe_table)
            n_s, sigma, c_s, lobe_code = jn.normal, jn.sigma, jn.correlation, jn.code
            t, b = ward.tangent_frame(n_s, ref_axis.astype(dt))
            geom = ward.lobe_geometry(dirs_s, omega_o, n_s, t, b, config.lobe_form, config.sigma_ward_cos)
        else:
            t, b = ward.tangent_frame(ns.normal, ref_axis.astype(dt))
            geom = ward.lobe_geometry(dirs_s, omega_o, ns.normal, t, b, config.lobe_form, config.sigma_ward_cos)
            lf = lobe_fit.fit_sigma(gray_s, geom, config.lobe_iterations)
            n_s, sigma, c_s, lobe_code = ns.normal, lf.sigma, ns.correlation, lf.code
        lobe_fit_shape = ward.ward_from_geometry(geom, sigma[:, 0], sigma[:, 1])
        if config.specular_refine == "joint" and config.lobe_lights:
            # The joint fit saw only the lights around the peak; fusion weighs c_s against c_d, a
            # correlation over every lit light, so c_s is taken over every lit light too.
            c_s = _correlation(lobe_fit_shape, gray_s, geom.valid)
        n_f, weights = fusion.fuse_normals(nd.normal, n_s, nd.correlation, c_s)
        aniso, rough = anisotropy.anisotropy_roughness(sigma, config.literal_anisotropy)
        rho_d = albedo_refinement.refine_diffuse_albedo(lam_d, dirs_d, nd.normal, kappa, nd.unshadowed)
        if config.rho_s_ward_cos == config.sigma_ward_cos:
            lobe = lobe_fit_shape
        else:
            geom_r = ward.lobe_geometry(dirs_s, omega_o, n_s, t, b, config.lobe_form, config.rho_s_ward_cos)
            lobe = ward.ward_from_geometry(geom_r, sigma[:, 0], sigma[:, 1])
        rho_s = albedo_refinement.refine_specular_albedo(gray_s, lobe, kappa)
        # Eq 17 divides by Σ g²: where the lobe barely reaches the sampled lights it explodes.
        lobe_energy = a_k @ lobe if config.rho_s_ward_cos else a_k @ (lobe * jnp.maximum(geom.cos_i, 0))
        unsampled = lobe_energy < UNSAMPLED_ENERGY
        rho_s = jnp.where(unsampled, rho_s0, rho_s)
        lobe_code = lobe_code | flag(unsampled, Code.UNSAMPLED_LOBE)
        zeta_d = visibility.ambient_level(gray_d, None if dark is None else config.c_d * dark, config.zeta_percentile)
        zeta_s = visibility.ambient_level(gray_s, None if dark is None else config.c_s * dark, config.zeta_percentile)
        vis_d = visibility.visibility(gray_d, zeta_d)
        vis_s = visibility.visibility(gray_s, zeta_s)
        inter_d = interreflection.interreflection(lam_d, vis_d, dirs_d, nd.normal)
        inter_s = interreflection.interreflection(gray_s, vis_s, dirs_s, n_s)
        tau_d = occlusion.occlusion(vis_d, dirs_d, nd.normal, a_k, config.tau_norm)
        tau_s = occlusion.occlusion(vis_s, dirs_s, n_s, a_k, config.tau_norm)
        out.update({
            "normal_d": nd.normal, "normal_s": n_s, "normal_s_eq13": ns.normal, "normal_f": n_f,
            "corr": jnp.stack([nd.correlation, c_s], -1), "fusion_weights": weights,
            "sigma": sigma, "tangent": t, "anisotropy": aniso[:, None], "roughness": rough[:, None],
            "rho_d": rho_d, "rho_s": rho_s[:, None], "zeta_d": zeta_d[:, None], "zeta_s": zeta_s[:, None],
            "rho_inter_d": inter_d, "rho_inter_s": inter_s[:, None], "tau_d": tau_d[:, None], "tau_s": tau_s[:, None],
            "rho_d_shadowfree": shadow_removal.shadow_free_albedo(rho_d, tau_d, config.tau_min),
            "rho_s_shadowfree": shadow_removal.shadow_free_albedo(rho_s, tau_s, config.tau_min)[:, None],
            "visibility_d": vis_d.T, "visibility_s": vis_s.T,
        })
        code = code | nd.code | ns.code | lobe_code
    # Background / non-finite pixels: zero maps (normals too), keep only the code.
    res = {}
    for k, v in out.items():
        m = live.reshape((p,) + (1,) * (v.ndim - 1))
        res[k] = jnp.where(m, v, jnp.zeros((), v.dtype))
    res["code"] = jnp.where(live, code, base_code)[:, None]
    return res
