"""The main job on a built-in default: simulate a capture, fit it, write maps and a report.

    .venv/bin/python tools/demo.py [--out demo-out] [--size 128] [--scene default]

Runs ``polarfield sim render`` (the digital twin) and then ``polarfield fit --near-lights`` through the CLI, so
the simulator and the fitting core stay independent packages, then prints the fit's summary.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path


def run(cmd: list[str]) -> None:
    print("+ polarfield " + " ".join(cmd[3:]), flush=True)
    status = subprocess.call(cmd)
    if status != 0:
        raise SystemExit(f"demo: step failed with status {status}: polarfield {' '.join(cmd[3:])}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("demo-out"))
    ap.add_argument("--size", type=int, default=128, help="image width and height in pixels")
    ap.add_argument("--scene", default="default", help="built-in scene name or a scene .toml file")
    ap.add_argument("--camera", default="cam00")
    args = ap.parse_args(argv)

    cli = [sys.executable, "-m", "polarfield.sdk.cli"]
    capture = args.out / "capture"
    maps = args.out / "maps"
    t0 = time.perf_counter()
    run(cli + ["sim", "render", args.scene, "-o", str(capture), "--size", str(args.size), "--cameras", args.camera, "--overwrite"])
    t1 = time.perf_counter()
    run(cli + ["fit", str(capture), "-o", str(maps), "--camera", args.camera, "--restart", "--near-lights"])
    t2 = time.perf_counter()

    summary = json.loads((maps / "summary.json").read_text())
    print()
    print(f"demo: rendered in {t1 - t0:.1f} s, fitted in {t2 - t1:.1f} s; capture in {capture}, maps in {maps}, report {maps / 'report.html'}")
    print_report(summary, args.camera)
    return 0


def print_report(summary: dict, camera: str) -> None:
    """The error of each fitted map against the ground truth (from the fit's summary.json)."""
    cam = summary["cameras"][camera]
    errors = cam.get("errors") or {}
    if not errors:
        print("demo: the capture has no ground truth; see summary.json")
        return
    print(f"{'map':<28} {'pixels':>7} {'mean':>9} {'median':>9} {'p95':>9}")
    for name, groups in errors.items():
        group = "convex" if "convex" in groups else next(iter(groups))
        g = groups[group]
        unit = "°" if name.startswith("normal") else ""
        scale = 1.0 if unit else 100.0
        unit = unit or "%"
        print(f"{name + ' (' + group + ')':<28} {g['count']:>7} {g['mean'] * scale:>8.3f}{unit} {g['median'] * scale:>8.3f}{unit} {g['p95'] * scale:>8.3f}{unit}")
    fused = errors.get("normal_f", {}).get("convex")
    if fused:
        print(f"fused normals (near-light pass): mean angular error {fused['mean']:.3f}° on {fused['count']} lit convex pixels")
    grad = errors.get("normal_init_d", {}).get("convex")
    if grad:
        verdict = "below" if grad["mean"] < 2.0 else "NOT below"
        print(f"gradient normals (Eq 8-10): mean angular error {grad['mean']:.3f}° on {grad['count']} lit convex pixels, {verdict} 2°")


if __name__ == "__main__":
    sys.exit(main())
