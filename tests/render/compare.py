#!/usr/bin/env python3
"""Renders the Phantom export of a snapshot with sarracen and compares its pixels with
spmhd's (`spmhd render --values`, a NumPy array, rows from the bottom up).

Usage: compare.py CASES.json
CASES.json is a list of objects: name, dump, values (the .npy), kind ("projection",
"slice" or "plane" for a 2D run), target (a sarracen column: rho, u), nx, ny, xlim,
ylim, x and y (the picture's axes, sarracen's column names), z_slice (slices).
sarracen's exact pixel integration (Petkova, Laibe & Bonnell 2018; `exact=True`) is
used for projections and 2D runs; its cross-sections take the kernel at pixel centres.
periodic maps sarracen's column of each periodic axis to its [lo, hi]: sarracen draws no
periodic images, so they are added to its particles first.
Prints one JSON object: per case, over the pixels where sarracen's value is above
SIGNIFICANT times its largest, the median, 99th percentile and largest relative
difference, and the count of those pixels. Exit 3: sarracen/numpy not importable.
"""

import json
import sys

try:
    import numpy as np
    import sarracen
    from sarracen.interpolate import interpolate_2d, interpolate_3d_cross, interpolate_3d_proj
    from sarracen.kernels import CubicSplineKernel
except ImportError as err:  # pragma: no cover - depends on the environment
    print(f"sarracen/numpy not importable: {err}", file=sys.stderr)
    sys.exit(3)

SIGNIFICANT = 0.01


def with_periodic_images(sdf, periodic):
    """The particles and their images across each periodic face within a kernel's
    reach (2h for the cubic spline): the particles spmhd's picture of a periodic axis
    sums over. `periodic` maps a column to its [lo, hi]."""
    import pandas as pd
    for column, (lo, hi) in periodic.items():
        length = hi - lo
        near_lo = sdf[sdf[column] - lo < 2.0 * sdf["h"]].copy()
        near_hi = sdf[hi - sdf[column] < 2.0 * sdf["h"]].copy()
        near_lo[column] += length
        near_hi[column] -= length
        sdf = sarracen.SarracenDataFrame(pd.concat([sdf, near_lo, near_hi]), params=sdf.params)
    return sdf


def sarracen_grid(case):
    sdf = sarracen.read_phantom(case["dump"])
    if isinstance(sdf, list):
        sdf = sdf[0]
    # Not along the line of sight of a projection, which integrates over the box
    # already: an image there would add a particle's column twice.
    periodic = {c: span for c, span in case.get("periodic", {}).items()
                if not (case["kind"] == "projection" and c == case["z"])}
    sdf = with_periodic_images(sdf, periodic)
    common = dict(
        x=case["x"], y=case["y"], kernel=CubicSplineKernel(),
        x_pixels=case["nx"], y_pixels=case["ny"],
        xlim=tuple(case["xlim"]), ylim=tuple(case["ylim"]),
    )
    target = case["target"]
    density = target == "rho"
    if case["kind"] == "plane":
        flat = sarracen.SarracenDataFrame(sdf.drop(columns=["z"]), params=sdf.params)
        return interpolate_2d(flat, target, exact=True, normalize=not density, **common)
    if case["kind"] == "projection":
        # Density: the column density; another field: its mass-weighted mean along the
        # line of sight (dens_weight and normalize).
        return interpolate_3d_proj(sdf, target, exact=True, dens_weight=not density,
                                   normalize=not density, **common)
    return interpolate_3d_cross(sdf, target, z=case["z"], z_slice=case["z_slice"],
                                normalize=not density, **common)


def compare(case):
    theirs = np.asarray(sarracen_grid(case), dtype=np.float64)
    ours = np.load(case["values"])
    if ours.shape != theirs.shape:
        return {"error": f"shapes differ: {ours.shape} and {theirs.shape}"}
    mask = np.abs(theirs) > SIGNIFICANT * np.nanmax(np.abs(theirs))
    rel = np.abs(ours[mask] - theirs[mask]) / np.abs(theirs[mask])
    return {
        "pixels": int(mask.sum()),
        "median": float(np.median(rel)),
        "p99": float(np.percentile(rel, 99)),
        "max": float(np.max(rel)),
    }


def main():
    with open(sys.argv[1]) as f:
        cases = json.load(f)
    print(json.dumps({c["name"]: compare(c) for c in cases}))


if __name__ == "__main__":
    main()
