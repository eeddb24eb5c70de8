#!/usr/bin/env python3
"""Reads an spmhd Phantom export with sarracen (and, if given, splash's ASCII conversion
of it) and compares what they read with the snapshot it came from, read with h5py.

Usage: check_dump.py SNAPSHOT.h5 DUMP [SPLASH_ASCII]
Prints one JSON object of counts and largest relative differences; the Rust test
(tests/phantom_export.rs) holds the tolerances. Exit 3 means sarracen, h5py or numpy is
not importable (the Rust test decides whether that is fatal); exit 1 a reading failure.
"""

import json
import re
import sys

try:
    import h5py
    import numpy as np
    import sarracen
except ImportError as err:  # pragma: no cover - depends on the environment
    print(f"sarracen/h5py/numpy not importable: {err}", file=sys.stderr)
    sys.exit(3)


def rel(a, b):
    """Largest |a - b| / max(|b|, tiny) over the arrays (0 for empty ones)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        return float("inf")
    if a.size == 0:
        return 0.0
    scale = np.maximum(np.abs(b), np.finfo(np.float64).tiny)
    return float(np.max(np.abs(a - b) / scale))


def absdiff(a, b):
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        return float("inf")
    return float(np.max(np.abs(a - b))) if a.size else 0.0


def snapshot(path):
    with h5py.File(path, "r") as f:
        p = f["PartType0"]
        origin = f["Header"].attrs.get("Origin", np.zeros(3))
        snap = {
            "x": p["Coordinates"][:] + np.asarray(origin),
            "m": p["Masses"][:],
            "h": p["SmoothingLengths"][:],
            "rho": p["Densities"][:],
            "u": p["InternalEnergies"][:],
            "v": p["Velocities"][:],
            "dim": int(np.ravel(f["Header"].attrs["Dimension"])[0]),
            "time": float(np.ravel(f["Header"].attrs["Time"])[0]),
        }
        if "MagneticFluxDensities" in p:
            snap["B"] = p["MagneticFluxDensities"][:]
        return snap


def check_sarracen(snap, dump):
    sdf = sarracen.read_phantom(dump)
    if isinstance(sdf, list):  # sink particles would come as a second frame
        sdf = sdf[0]
    report = {
        "count": len(sdf),
        "time": float(sdf.params["time"]),
        "hfact": float(sdf.params["hfact"]),
        "ndim_param": int(sdf.params.get("ndim", 3)),
        "x": absdiff(sdf[["x", "y", "z"]].to_numpy(), snap["x"]),
        "v": absdiff(sdf[["vx", "vy", "vz"]].to_numpy(), snap["v"]),
        "u": rel(sdf["u"], snap["u"]),
        "h": rel(sdf["h"], snap["h"]),
        "rho_column": rel(sdf["rho"], snap["rho"]),
    }
    # Masses: one per type (massoftype), or a column when walls make two types.
    mass = sdf["mass"] if "mass" in sdf.columns else np.full(len(sdf), sdf.params["mass"])
    report["mass"] = rel(mass, snap["m"])
    # Density as sarracen derives it, m (hfact / h)^dim: in the snapshot's own dimension
    # (sarracen takes 3D when a z column is present, so 1D and 2D drop it first).
    frame = sdf.drop(columns=["rho"])
    if snap["dim"] < 3:
        frame = sarracen.SarracenDataFrame(frame.drop(columns=["z"]), params=sdf.params)
        if "mass" in sdf.columns:
            frame["mass"] = sdf["mass"]
    report["sarracen_dim"] = int(frame.get_dim())
    frame.calc_density()
    report["rho_derived"] = rel(frame["rho"], snap["rho"])
    if "B" in snap:
        report["B"] = absdiff(sdf[["Bx", "By", "Bz"]].to_numpy(), snap["B"])
        report["B_scale"] = float(np.max(np.abs(snap["B"])))
    return report


def read_splash_ascii(path):
    """Columns of `splash to ascii` by their labels (the '# x  y ...' line)."""
    labels = None
    with open(path, "rb") as f:
        for raw in f:
            line = raw.decode("latin-1")
            if line.startswith("# x "):
                # Labels are padded to fixed widths; with units they read "x [cm]".
                labels = [re.sub(r"\s*\[.*\]$", "", s) for s in re.split(r"\s{2,}", line[1:].strip()) if s]
    if labels is None:
        raise ValueError("no column labels in the splash output")
    data = np.loadtxt(path, comments="#", encoding="latin-1", ndmin=2)
    # The last column is the particle type splash adds; label the rest in order.
    return {label: data[:, k] for k, label in enumerate(labels[: data.shape[1]])}, data


def check_splash(snap, ascii_path):
    cols, data = read_splash_ascii(ascii_path)
    report = {
        "count": int(data.shape[0]),
        "x": absdiff(np.stack([cols["x"], cols["y"], cols["z"]], axis=1), snap["x"]),
        "h": rel(cols["h"], snap["h"]),
        "mass": rel(cols["particle mass"], snap["m"]),
        "density": rel(cols["density"], snap["rho"]),
        "u": rel(cols["u"], snap["u"]),
    }
    if "B" in snap:
        # splash shows physical units by default: B in gauss, code B times umagfd.
        b = np.stack([cols["B_x"], cols["B_y"], cols["B_z"]], axis=1)
        report["B_gauss"] = absdiff(b, snap["B"] * np.sqrt(4.0 * np.pi))
    return report


def main():
    snap = snapshot(sys.argv[1])
    report = {
        "snapshot": {"count": len(snap["m"]), "dim": snap["dim"], "time": snap["time"]},
        "sarracen": check_sarracen(snap, sys.argv[2]),
    }
    if len(sys.argv) > 3:
        report["splash"] = check_splash(snap, sys.argv[3])
    print(json.dumps(report))


if __name__ == "__main__":
    main()
