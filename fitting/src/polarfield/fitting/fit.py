"""The ``polarfield fit`` driver: capture in, maps out — streamed, resumable and distributable.

Flow per camera: a small statistics pre-pass over a few evenly spaced row bands (Alg 1's global
``δ = mean(Λ)``, the foreground threshold), a plan of tiles (row bands, optionally split in columns),
the tiles themselves (:func:`polarfield.fitting.tiles.run_tile`, in this process or on a Dask cluster),
then the assembly of the tile files into EXR maps, PNG previews, ``summary.json``, ``report.html`` and, when the capture
has ``truth/``, an error report.

Resumability: ``run.json`` records the capture id, the configuration, the pre-pass scalars and the tile
plan. A rerun with the same inputs reuses them and skips every tile whose file exists; tiles are
written atomically, and their results depend only on the tile and ``run.json``, so a run killed at any
point (even ``kill -9``) and rerun gives maps identical to an uninterrupted run. A rerun with a
different configuration is refused unless ``restart=True``.

Memory: one tile's band of all frames (``2N × rows × W × 3`` float32) plus one batch of solver
intermediates; assembly holds one output map at a time.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np
from polarfield.sdk.errors import InputError

from .codes import Code
from .pipeline import FitConfig
from .report_html import write_report
from .tiles import run_tile, tile_path

RUN_FILE = "run.json"
SUMMARY_FILE = "summary.json"
RUN_VERSION = 1
#: Default batch of pixels per solver call (fitting.md §3: 2^12–2^13 is the cache sweet spot).
DEFAULT_BATCH = 4096
#: Foreground threshold as a fraction of the 99th percentile of Σ_k gray(Λ_d) (method.md §8 [P]).
FOREGROUND_FRACTION = 2e-3
#: Default ε of Alg 1 as a fraction of the separated white level (method.md §4.1 suggestion).
EPSILON_FRACTION = 0.5


class FitInputError(InputError):
    """Bad input to ``polarfield fit`` (unknown camera, bad tile size, mismatched rerun …)."""


def _atomic_json(path: Path, doc) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(doc, indent=1, sort_keys=True, default=_jsonable) + "\n")
    os.replace(tmp, path)


def _jsonable(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o))


def parse_tile(spec, chunk_rows: int, width: int) -> tuple[int, int]:
    """``--tile`` as ``ROWS`` or ``ROWSxCOLS`` → (rows, cols)."""
    if spec is None:
        return max(chunk_rows, 32 // chunk_rows * chunk_rows if chunk_rows <= 32 else chunk_rows), width
    try:
        parts = [int(x) for x in str(spec).lower().split("x")]
    except ValueError:
        raise FitInputError(f"--tile must be ROWS or ROWSxCOLS (integers), got {spec!r}") from None
    if len(parts) not in (1, 2) or min(parts) <= 0:
        raise FitInputError(f"--tile must be ROWS or ROWSxCOLS with positive sizes, got {spec!r}")
    return parts[0], (parts[1] if len(parts) == 2 else width)


def prepass(cap, camera: str, pairs, config: FitConfig, epsilon=None, max_bands: int = 3) -> dict:
    """Global scalars of one camera from a few evenly spaced bands: δ_d, δ_s (Alg 1's ``mean(Λ)``),
    ε_d, ε_s and the foreground threshold."""
    cam = cap.camera(camera)
    rows = cap.band_rows()
    starts = np.unique(np.linspace(0, max(cam.height - rows, 0), max_bands).astype(int) // rows * rows)
    frames = np.concatenate([pairs.cross, pairs.parallel])
    n = len(pairs)
    sums = np.zeros(2)
    count = 0
    energies = []
    for y0 in starts:
        y1 = min(y0 + rows, cam.height)
        band = cap.read_band(camera, frames, int(y0), int(y1))
        cross, par = band[:n], band[n:]
        d = config.c_d * cross
        s = config.c_s * (par - cross)
        sums += [d.sum(dtype=np.float64), s.sum(dtype=np.float64)]
        count += d.size
        energies.append(d.mean(-1).sum(0).ravel())
    e = np.concatenate(energies)
    white = cap.calibration.white_level
    if epsilon is not None:
        eps_d = eps_s = float(epsilon)
    elif white is not None:
        eps_d = EPSILON_FRACTION * config.c_d * float(white)
        eps_s = EPSILON_FRACTION * config.c_s * float(white)
    else:
        eps_d = eps_s = None
    delta_d, delta_s = (sums / max(count, 1)).tolist()
    p99 = float(np.percentile(e, 99)) if e.size else 0.0
    return {
        "epsilon_d": eps_d, "epsilon_s": eps_s, "delta_d": delta_d, "delta_s": delta_s,
        "foreground_threshold": FOREGROUND_FRACTION * p99 if p99 > 0 else 0.0,
    }


class Progress:
    """Tile progress with throughput and ETA on stderr (one line, redrawn on a terminal)."""

    def __init__(self, total: int, pixels_total: int, label: str, stream=None, enabled: bool = True):
        self.total, self.pixels_total, self.label = total, pixels_total, label
        self.done = 0
        self.pixels = 0
        self.t0 = time.perf_counter()
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last = 0.0

    def update(self, pixels: int) -> None:
        self.done += 1
        self.pixels += pixels
        if not self.enabled:
            return
        now = time.perf_counter()
        if not self.tty and now - self._last < 2.0 and self.done < self.total:
            return
        self._last = now
        el = now - self.t0
        rate = self.pixels / el if el > 0 else 0.0
        eta = (self.pixels_total - self.pixels) / rate if rate > 0 else float("nan")
        msg = (f"{self.label}: {self.done}/{self.total} tiles ({100 * self.done / max(self.total, 1):.0f}%), "
               f"{rate:,.0f} px/s, elapsed {_hms(el)}, ETA {_hms(eta)}")
        end = "\n" if (not self.tty or self.done == self.total) else ""
        print(("\r" if self.tty else "") + msg, end=end, file=self.stream, flush=True)


def _hms(s: float) -> str:
    if not np.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


def run_fit(
    capture,
    out,
    cameras=None,
    tile=None,
    workers: int = 0,
    scheduler: str | None = None,
    method: str = "paper",
    batch: int = DEFAULT_BATCH,
    epsilon: float | None = None,
    restart: bool = False,
    config_overrides: dict | None = None,
    progress: bool = True,
    previews: bool = True,
    log=print,
) -> dict:
    """Fit `capture` into `out`; returns the summary dict (also written to ``summary.json``).

    **Raises:** :class:`~polarfield.sdk.errors.CaptureFormatError` for a bad capture and
    :class:`FitInputError` for bad arguments (both are ``InputError``s: exit status 2 in the CLI).
    """
    from polarfield.sdk.capture import Capture

    if method not in ("paper", "ma2007"):
        raise FitInputError(f"--method must be 'paper' or 'ma2007', got {method!r}")
    if batch <= 0:
        raise FitInputError(f"batch size must be positive, got {batch}")
    t_start = time.perf_counter()
    if str(capture).startswith("synthetic:"):
        from .synthetic import SyntheticCapture

        cap = SyntheticCapture.from_spec(str(capture))
        capture_ref = cap.spec
    else:
        cap = Capture.open(capture)
        capture_ref = str(cap.path.resolve())
    pairs = cap.olat_pairs()
    names = [c.name for c in cap.cameras]
    cameras = list(cameras) if cameras else names
    for c in cameras:
        if c not in names:
            raise FitInputError(f"no camera {c!r} in the capture; it has {names}", path=capture_ref, field="cameras")
    overrides = dict(config_overrides or {})
    config = FitConfig(method=method, **overrides)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)

    run_doc_path = out / RUN_FILE
    plan = {}
    for c in cameras:
        cam = cap.camera(c)
        rows, cols = parse_tile(tile, cap.band_rows(), cam.width)
        plan[c] = {"rows": rows, "cols": cols, "tiles": [[y0, min(y0 + rows, cam.height), x0, min(x0 + cols, cam.width)]
                                                        for y0 in range(0, cam.height, rows) for x0 in range(0, cam.width, cols)]}
    key = {"version": RUN_VERSION, "capture_id": cap.doc.get("id"), "capture": capture_ref, "cameras": cameras,
           "config": config.to_dict(), "plan": plan, "batch": batch, "epsilon": epsilon}
    previous = json.loads(run_doc_path.read_text()) if run_doc_path.is_file() else None
    if previous is not None and not restart:
        prev_key = {k: previous.get(k) for k in key}
        if json.loads(json.dumps(prev_key, default=_jsonable)) != json.loads(json.dumps(key, default=_jsonable)):
            raise FitInputError("holds a run with other inputs or options; use another output folder or --restart", path=run_doc_path)
        scalars = previous["scalars"]
        log(f"fit: resuming the run in {out}")
    else:
        if previous is not None:
            for d in ("tiles", "tiles_near", "near"):
                shutil.rmtree(out / d, ignore_errors=True)
        scalars = {}
        for c in cameras:
            scalars[c] = prepass(cap, c, pairs, config, epsilon)
        _atomic_json(run_doc_path, {**key, "scalars": scalars})

    summary = {"capture": str(capture), "capture_id": cap.doc.get("id"), "method": method, "lights": len(pairs),
               "config": config.to_dict(), "cameras": {}}
    for c in cameras:
        sc = dict(scalars[c])
        cfg = config
        if method == "paper" and config.overexposure and (sc["epsilon_d"] is None or sc["epsilon_s"] is None):
            cfg = FitConfig(**{**config.to_dict(), "overexposure": False})
            log(f"fit {c}: overexposure removal skipped: the capture has no calibration.white_level; pass --epsilon to enable it")
        elif method == "paper" and cfg.overexposure:
            for s in ("d", "s"):
                if not sc[f"delta_{s}"] < sc[f"epsilon_{s}"]:
                    raise FitInputError(f"Alg 1 needs delta < epsilon; got delta_{s}={sc[f'delta_{s}']:.4g} >= epsilon {sc[f'epsilon_{s}']:.4g}; pass a larger --epsilon")
        kernel_scalars = {k: float(sc[k] if sc[k] is not None else 1.0) for k in ("epsilon_d", "epsilon_s", "delta_d", "delta_s")}
        tiles = plan[c]["tiles"]

        def run_stage(stage: str, label: str, **extra) -> tuple[list, list, float]:
            """Run the tiles of `stage` not stored yet; returns (jobs, results, seconds)."""
            pending = [t for t in tiles if not tile_path(out, c, t[0], t[2], stage).is_file()]
            jobs = [{"capture": capture_ref, "camera": c, "y0": t[0], "y1": t[1], "x0": t[2], "x1": t[3], "out_dir": str(out),
                     "config": cfg.to_dict(), "scalars": kernel_scalars, "foreground_threshold": sc["foreground_threshold"],
                     "batch": batch, "stage": stage, **extra} for t in pending]
            if len(pending) < len(tiles):
                log(f"{label}: {len(tiles) - len(pending)} of {len(tiles)} tiles already done, skipping them")
            prog = Progress(len(jobs), sum((j["y1"] - j["y0"]) * (j["x1"] - j["x0"]) for j in jobs), label, enabled=progress)
            t0 = time.perf_counter()
            results = _execute(jobs, workers, scheduler, prog)
            return jobs, results, time.perf_counter() - t0

        cam = cap.camera(c)
        jobs, results, t_fit = run_stage("tiles", f"fit {c}")
        fg = sum(r["foreground"] for r in results)
        read_s = sum(r["read_s"] for r in results)
        cam_summary = {"width": cam.width, "height": cam.height, "tiles": len(tiles), "tiles_run": len(jobs), "scalars": sc,
                       "overexposure_removal": bool(cfg.overexposure and method == "paper"),
                       "timing": {"fit_s": t_fit, "read_s": read_s, "foreground_pixels_run": fg,
                                  "px_per_s": (sum(r["pixels"] for r in results) / t_fit) if t_fit > 0 and results else None}}
        from .report import assemble_and_report

        stage = "tiles"
        if cfg.near_lights and method == "paper":
            stage = "tiles_near"
            points = _near_points(cap, c, out, tiles, len(pairs), log)
            cam_summary["timing"]["near_s"] = run_stage(stage, f"fit {c} (near lights)", points=str(points))[2]
            cam_summary["near_lights"] = True
        cam_summary.update(assemble_and_report(cap, c, out, cfg, tiles, len(pairs), previews=previews, stage=stage))
        summary["cameras"][c] = cam_summary
    summary["wall_s"] = time.perf_counter() - t_start
    _atomic_json(out / SUMMARY_FILE, summary)
    write_report(summary, out)
    return summary


def _near_points(cap, camera: str, out: Path, tiles, n_lights: int, log) -> Path:
    """The near-light pass's world points of `camera` (near_light.py), from the first pass's fused
    normals: ``OUT/near/<camera>_points.npy`` (written once, atomically; a resumed run reuses it)."""
    from .near_light import integrate_depth, surface_points
    from .report import assemble

    path = out / "near" / f"{camera}_points.npy"
    if path.is_file():
        return path
    cam = cap.camera(camera)
    h, w = cam.height, cam.width
    code = assemble(out, camera, tiles, "code", h, w, n_lights)[..., 0]
    normal = assemble(out, camera, tiles, "normal_f", h, w, n_lights).astype(np.float64)
    fg = ((code & int(Code.BACKGROUND)) == 0) & (np.linalg.norm(normal, axis=-1) > 0.5)
    pts = np.zeros((h, w, 3), np.float32)
    if fg.any():
        depth = integrate_depth(normal, fg, cam)
        pts[fg] = surface_points(depth, cam)[fg]
        d = depth[fg]
        log(f"fit {camera}: near-light pass: depth from the fused normals, {d.min():.3f}–{d.max():.3f} m along the optical axis "
            f"(stage centre {float(cam.t[2]):.3f} m)")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.npy")
    np.save(tmp, pts)
    os.replace(tmp, path)
    return path


def _execute(jobs, workers: int, scheduler: str | None, prog: Progress) -> list[dict]:
    if not jobs:
        return []
    if not workers and not scheduler:
        results = []
        for j in jobs:
            r = run_tile(j)
            results.append(r)
            prog.update(r["pixels"])
        return results
    from .cluster import run_on_dask

    return run_on_dask(jobs, workers, scheduler, prog)
