"""The fitting commands of the ``polarfield`` CLI: ``fit``, ``eval`` and ``bench``.

Registered through the ``polarfield.commands`` entry point (``fit = polarfield.fitting.cli:register``):
:func:`register` adds every subcommand; each parser's ``func(args)`` returns the exit status. Bad
input raises :class:`~polarfield.sdk.errors.InputError` subclasses, which the top-level CLI prints as
one line and turns into exit status 2.
"""

from __future__ import annotations

import sys


def register(subparsers) -> None:
    """Add ``fit``, ``eval`` and ``bench`` to the ``polarfield`` sub-parsers."""
    p = subparsers.add_parser("fit", help="fit a capture into reflectance maps (method.md)",
                              description="Fit a polarized OLAT capture: EXR maps, PNG previews, summary.json and, "
                                          "when the capture has truth/, an error report. Resumable: a rerun skips finished tiles.")
    p.add_argument("capture", help="capture directory (or its capture.json)")
    p.add_argument("-o", "--out", required=True, help="output folder")
    p.add_argument("--camera", action="append", help="camera to fit (repeatable; default: every camera)")
    p.add_argument("--tile", help="tile size: ROWS (full-width bands, the fastest to read) or ROWSxCOLS (default: 32 rows)")
    p.add_argument("--workers", type=int, default=0, help="run tiles on a local Dask cluster of N worker processes (default: in this process)")
    p.add_argument("--scheduler", help="address of an existing Dask scheduler (instead of a local cluster)")
    p.add_argument("--method", choices=("paper", "ma2007"), default="paper", help="the paper's full method, or the gradient-only baseline of Ma et al. 2007")
    p.add_argument("--batch", type=int, default=4096, help="pixels per solver call (default 4096)")
    p.add_argument("--epsilon", type=float, help="Alg 1 gap threshold ε in separated data units (default: half the separated white level)")
    p.add_argument("--no-overexposure", action="store_true", help="skip overexposure removal (Alg 1)")
    p.add_argument("--overexposure-mode", choices=("single", "cluster"), default="single")
    p.add_argument("--overexposure-replace", choices=("neighbour", "ambient"), default="neighbour")
    p.add_argument("--delta-scope", choices=("global", "pixel"), default="global")
    p.add_argument("--separation", nargs=2, type=float, metavar=("C_D", "C_S"), help="separation factors (default: the paper's 2 2)")
    p.add_argument("--tau-norm", choices=("paper", "exact"), default="paper")
    p.add_argument("--lobe-form", choices=("paper", "tan2"), default="paper")
    p.add_argument("--paper-sigma-form", action="store_true", help="fit σ without the foreshortening cosine (the printed Eq 15)")
    p.add_argument("--shadow-passes", type=int, default=0, metavar="N",
                   help="cast-shadow rejection passes of the diffuse normal ([P], off by default; 2 on scenes with cast shadows)")
    p.add_argument("--near-lights", action="store_true",
                   help="second pass with each pixel's own light directions and irradiance, from the depth of the first pass's normals ([P], docs/fitting.md)")
    p.add_argument("--restart", action="store_true", help="discard a previous run in the output folder")
    p.add_argument("--no-previews", action="store_true", help="skip PNG previews")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=cmd_fit)

    from .diligent import register_eval

    register_eval(subparsers)
    try:
        from .bench.solvers import register_bench
    except ImportError:  # pragma: no cover
        return
    register_bench(subparsers)


def cmd_fit(args) -> int:
    from .fit import run_fit

    overrides = {}
    if args.no_overexposure:
        overrides["overexposure"] = False
    overrides["overexposure_mode"] = args.overexposure_mode
    overrides["overexposure_replace"] = args.overexposure_replace
    overrides["overexposure_delta_scope"] = args.delta_scope
    if args.separation:
        overrides["c_d"], overrides["c_s"] = args.separation
    overrides["tau_norm"] = args.tau_norm
    overrides["lobe_form"] = args.lobe_form
    if args.paper_sigma_form:
        overrides["sigma_ward_cos"] = False
    if args.shadow_passes < 0:
        print(f"polarfield fit: --shadow-passes must be 0 or more, got {args.shadow_passes}", file=sys.stderr)
        return 2
    overrides["shadow_passes"] = args.shadow_passes
    if args.near_lights:
        overrides["near_lights"] = True
    log = (lambda *a, **k: None) if args.quiet else (lambda *a, **k: print(*a, file=sys.stderr, **k))
    summary = run_fit(args.capture, args.out, cameras=args.camera, tile=args.tile, workers=args.workers, scheduler=args.scheduler,
                      method=args.method, batch=args.batch, epsilon=args.epsilon, restart=args.restart, config_overrides=overrides,
                      progress=not args.quiet, previews=not args.no_previews, log=log)
    print_summary(summary)
    return 0


def print_summary(summary: dict, stream=None) -> None:
    """Human-readable digest of ``summary.json`` (the error report when there is truth)."""
    stream = stream or sys.stdout
    print(f"fit ({summary['method']}): {summary['lights']} lights, {summary['wall_s']:.1f} s wall", file=stream)
    for cam, cs in summary["cameras"].items():
        t = cs["timing"]
        rate = f"{t['px_per_s']:,.0f} px/s" if t.get("px_per_s") else "all tiles reused"
        print(f"  {cam}: {cs['width']}x{cs['height']}, {cs['foreground']} foreground px, {cs['valid']} valid; {rate}", file=stream)
        for name, e in cs.get("errors", {}).items():
            if "mask" in e:
                m = e["mask"]
                if m["count"]:
                    print(f"    {name:18s} angular error mean {m['mean']:.3f} deg, median {m['median']:.3f} deg (p95 {m['p95']:.3f}, {m['count']} px)", file=stream)
            elif "relative" in e and e["relative"]["count"]:
                r = e["relative"]
                print(f"    {name:18s} relative error mean {100 * r['mean']:.2f} %, median {100 * r['median']:.2f} %", file=stream)
            elif "absolute" in e and e["absolute"]["count"]:
                print(f"    {name:18s} absolute error mean {e['absolute']['mean']:.4f}", file=stream)

