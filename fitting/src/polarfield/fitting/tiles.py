"""One tile of a fit: read it through the capture reader, fit it in fixed-size batches, store it.

:func:`run_tile` is the unit of work of ``polarfield fit``, the same function whether it runs in the
driver process or on a Dask worker (it is importable, so Dask pickles it by reference; it takes and
returns plain Python/numpy data). A tile is a band of rows (optionally a column range) of one camera;
its result is stored atomically as ``tiles/<camera>/<y0>_<x0>.npz`` under the output folder (written
to a temporary name, then renamed), so a killed run leaves either a complete tile or none, and a rerun
skips finished tiles. Only foreground pixels enter the solvers; batches have a fixed size (the last
one is padded), so each worker compiles each kernel once.
"""

from __future__ import annotations

import functools
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from .codes import Code
from .pipeline import FitConfig, Rig, fit_batch, lobe_table, maps_of


@functools.lru_cache(maxsize=4)
def _open_capture(path: str):
    if path.startswith("synthetic:"):
        from .synthetic import SyntheticCapture

        return SyntheticCapture.from_spec(path)
    from polarfield.sdk.capture import Capture

    return Capture.open(path, check_files=False)


def tile_path(out_dir, camera: str, y0: int, x0: int, stage: str = "tiles") -> Path:
    """Where a tile's result lives: ``OUT/<stage>/<camera>/<y0>_<x0>.npz`` (``tiles`` for the fit,
    ``tiles_near`` for the near-light pass)."""
    return Path(out_dir) / stage / camera / f"{y0:05d}_{x0:05d}.npz"


def rig_arrays(cap, camera: str, pairs) -> Rig:
    """Directions (per polarization, paired order), solid angles, tangent reference axis and κ."""
    st = cap.stage
    cam = cap.camera(camera)
    return Rig(
        dirs_d=np.asarray(st.channel_directions("cross"))[pairs.lights],
        dirs_s=np.asarray(st.channel_directions("parallel"))[pairs.lights],
        solid_angles=np.asarray(st.solid_angles)[pairs.lights],
        reference_axis=np.asarray(cam.R[0], float),
        kappa=float(cap.calibration.kappa),
        positions_d=np.asarray(st.channel_positions("cross"))[pairs.lights],
        positions_s=np.asarray(st.channel_positions("parallel"))[pairs.lights],
    )


def run_tile(job: dict) -> dict:
    """Fit one tile and store it; returns ``{"tile", "pixels", "foreground", "seconds", "read_s"}``.

    `job` keys: ``capture, camera, y0, y1, x0, x1, out_dir, config (dict), scalars (dict),
    foreground_threshold, batch``; for the near-light pass also ``points`` (a ``.npy`` of world points
    ``(H, W, 3)``, near_light.py) and ``stage = "tiles_near"``.
    """
    import jax.numpy as jnp

    t0 = time.perf_counter()
    cap = _open_capture(job["capture"])
    cam = cap.camera(job["camera"])
    config = FitConfig(**job["config"])
    pairs = cap.olat_pairs()
    n = len(pairs)
    y0, y1, x0, x1 = job["y0"], job["y1"], job["x0"], job["x1"]
    frames = np.concatenate([pairs.cross, pairs.parallel])
    if x0 == 0 and x1 == cam.width:
        band = cap.read_band(job["camera"], frames, y0, y1)
    else:
        band = cap.read_tile(job["camera"], frames, y0, y1, x0, x1)
    t_read = time.perf_counter() - t0
    rows, cols = y1 - y0, x1 - x0
    p = rows * cols
    stack = band.reshape(2 * n, p, 3)
    cross, par = stack[:n], stack[n:]
    cal = cap.calibration
    gains = getattr(cal, "led_gains", None)
    if gains:  # per-LED relative intensity: divide it out, light by light (pairs order)
        gc = np.asarray(gains["cross"], np.float32)[pairs.lights]
        gp = np.asarray(gains["parallel"], np.float32)[pairs.lights]
        if not (np.all(gc == 1) and np.all(gp == 1)):
            cross = cross / gc[:, None, None]
            par = par / gp[:, None, None]
    dark = None
    if getattr(cal, "dark_frame", None) is not None:
        # ζ from the dark frame (method.md §4.2): its gray level, in separated units
        if x0 == 0 and x1 == cam.width:
            dframe = cap.read_band(job["camera"], [cal.dark_frame], y0, y1)
        else:
            dframe = cap.read_tile(job["camera"], [cal.dark_frame], y0, y1, x0, x1)
        dark = dframe.reshape(p, 3).mean(-1)
    omega_o = cam.view_directions(slice(y0, y1))[:, x0:x1].reshape(p, 3)
    # Foreground: Σ_k gray(Λ_d) above a threshold (method.md §8, [P]); also catches all-zero pixels.
    energy = config.c_d * cross.mean(-1).sum(0)
    fg = np.flatnonzero(energy > job["foreground_threshold"])
    rig = rig_arrays(cap, job["camera"], pairs)
    f32 = lambda a: jnp.asarray(np.asarray(a, np.float32))  # noqa: E731
    rig_j = Rig(f32(rig.dirs_d), f32(rig.dirs_s), f32(rig.solid_angles), f32(rig.reference_axis), kappa=rig.kappa,
                positions_d=f32(rig.positions_d), positions_s=f32(rig.positions_s),
                lobe_table=lobe_table(np.asarray(rig.dirs_s, np.float32), config))
    points = None
    if job.get("points"):
        points = np.asarray(np.load(job["points"], mmap_mode="r")[y0:y1, x0:x1], np.float32).reshape(p, 3)
    scalars = {k: jnp.asarray(np.float32(v)) for k, v in job["scalars"].items()}
    spec = maps_of(config.method)
    out = {}
    for name, c in spec.items():
        if name == "code":
            out[name] = np.full((p,), int(Code.BACKGROUND), np.int32)
        elif c < 0:
            out[name] = np.zeros((p, n), bool)
        else:
            out[name] = np.zeros((p, c), np.float32)
    batch = int(job["batch"])
    for s in range(0, len(fg), batch):
        idx = fg[s : s + batch]
        k = len(idx)
        pad = np.zeros(batch, np.int64)
        pad[:k] = idx
        live = np.zeros(batch, bool)
        live[:k] = True
        res = fit_batch(jnp.asarray(cross[:, pad]), jnp.asarray(par[:, pad]), jnp.asarray(omega_o[pad], dtype=jnp.float32),
                        jnp.asarray(live), rig_j, scalars, config, None if dark is None else jnp.asarray(dark[pad]),
                        None if points is None else jnp.asarray(points[pad]))
        for name, v in res.items():
            v = np.asarray(v)[:k]
            if name == "code":
                out[name][idx] = v[:, 0]
            else:
                out[name][idx] = v
    packed = {}
    n_stage = len(cap.stage)
    for name, v in out.items():
        if v.dtype == bool:
            # per-light maps are stored by light id (as truth/ is), not in capture (spiral) order
            by_id = np.zeros((p, n_stage), bool)
            by_id[:, pairs.lights] = v
            packed[name] = np.packbits(by_id, axis=-1, bitorder="little")
        else:
            packed[name] = v
    dest = tile_path(job["out_dir"], job["camera"], y0, x0, job.get("stage", "tiles"))
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tile.", suffix=".npz", dir=dest.parent)
    os.close(fd)
    try:
        with open(tmp, "wb") as f:
            np.savez(f, y0=y0, y1=y1, x0=x0, x1=x1, n_lights=n, **packed)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, dest)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return {"tile": [y0, y1, x0, x1], "pixels": p, "foreground": int(len(fg)), "seconds": time.perf_counter() - t0, "read_s": t_read}
