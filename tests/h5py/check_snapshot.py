#!/usr/bin/env python3
"""Checks an spmhd snapshot against the contract with h5py, i.e. the reference C library.

spmhd writes HDF5 with a pure-Rust library; this script is the independent reader that
proves the files are standard HDF5 (what yt, swiftsimio and h5dump will see).

Usage: check_snapshot.py SNAPSHOT.h5
Prints one JSON object (counts, per-dataset shape/dtype/chunks/compression, sums) and
exits 0; on a contract violation prints the problems on stderr and exits 1. Exit 3 means
h5py or numpy is not importable (the Rust test decides whether that is fatal).
"""

import json
import sys

try:
    import h5py
    import numpy as np
except ImportError as err:  # pragma: no cover - depends on the environment
    print(f"h5py/numpy not importable: {err}", file=sys.stderr)
    sys.exit(3)

# name -> (numpy kind and size, columns or None for a 1-D dataset)
CONTRACT_DATASETS = {
    "Coordinates": ("f8", 3),
    "Velocities": ("f8", 3),
    "Masses": ("f8", None),
    "SmoothingLengths": ("f8", None),
    "Densities": ("f8", None),
    "InternalEnergies": ("f8", None),
    "Pressures": ("f8", None),
    "ParticleIDs": ("u8", None),
    "ViscosityParameters": ("f8", None),
    "MagneticFluxDensities": ("f8", 3),
    "DivergenceCleaningScalars": ("f8", None),
    "IsBoundary": ("u1", None),
}
REQUIRED_DATASETS = [
    "Coordinates", "Velocities", "Masses", "SmoothingLengths", "Densities",
    "InternalEnergies", "Pressures", "ParticleIDs", "ViscosityParameters",
]
UNIT_NAMES = [
    "Unit mass in cgs (U_M)", "Unit length in cgs (U_L)", "Unit time in cgs (U_t)",
    "Unit current in cgs (U_I)", "Unit temperature in cgs (U_T)",
]


def text(value):
    """A string attribute as str, whether h5py hands back bytes (fixed-length) or str."""
    if isinstance(value, (bytes, np.bytes_)):
        return value.decode("utf-8")
    return str(value)


def one(value):
    """A header number stored as a scalar or, SWIFT-style, a one-element array."""
    arr = np.asarray(value)
    if arr.size != 1:
        raise ValueError(f"expected one value, got shape {arr.shape}")
    return arr.reshape(()).item()


def check_header(f, problems):
    h = f["Header"].attrs
    for name in ["Time", "Dimension", "NumPart_Total", "NumPart_ThisFile",
                 "NumFilesPerSnapshot", "BoxSize", "Scene", "Step"]:
        if name not in h:
            problems.append(f"/Header/{name} missing")
    if problems:
        return None
    expect_kind = {"Time": "f", "Dimension": "i", "NumFilesPerSnapshot": "i", "Step": "u"}
    for name, kind in expect_kind.items():
        if np.asarray(h[name]).dtype.kind != kind:
            problems.append(f"/Header/{name} has dtype {np.asarray(h[name]).dtype}")
    for name in ["NumPart_Total", "NumPart_ThisFile"]:
        arr = np.asarray(h[name])
        if arr.shape != (6,) or arr.dtype != np.uint64:
            problems.append(f"/Header/{name}: {arr.dtype} {arr.shape}, want uint64 (6,)")
    box = np.asarray(h["BoxSize"])
    if box.shape != (3,) or box.dtype != np.float64:
        problems.append(f"/Header/BoxSize: {box.dtype} {box.shape}")
    if one(h["NumFilesPerSnapshot"]) != 1:
        problems.append("/Header/NumFilesPerSnapshot is not 1")
    if not np.array_equal(h["NumPart_Total"], h["NumPart_ThisFile"]):
        problems.append("NumPart_Total != NumPart_ThisFile in a single-file snapshot")
    return {
        "time": one(h["Time"]),
        "dimension": one(h["Dimension"]),
        "num_part": int(h["NumPart_Total"][0]),
        "box_size": [float(x) for x in box],
        "scene": text(h["Scene"]),
        "step": one(h["Step"]),
    }


def check_metadata(f, problems):
    spec = None
    try:
        spec = json.loads(text(f["Parameters"].attrs["Specification"]))
    except (KeyError, ValueError) as err:
        problems.append(f"/Parameters/Specification: {err!r}")
    code = {}
    for name in ["Code", "Version", "GitRevision"]:
        try:
            code[name] = text(f["Code"].attrs[name])
        except KeyError:
            problems.append(f"/Code/{name} missing")
    units = f["Units"].attrs if "Units" in f else {}
    for name in UNIT_NAMES:
        if name not in units:
            problems.append(f"/Units/{name} missing")
    restart = {k: float(one(v)) for k, v in f["Restart"].attrs.items()} if "Restart" in f else None
    # What SWIFT's readers look for (swiftsimio, yt, pynbody: tests/readers.rs runs them).
    if text(f["Header"].attrs.get("Code", b"")) != "SWIFT":
        problems.append("/Header/Code is not SWIFT (yt's SWIFT frontend keys on it)")
    for group, name in [("Policy", "cosmological integration"), ("Cosmology", "Cosmological run")]:
        if group not in f or one(f[group].attrs.get(name, 1)) != 0:
            problems.append(f"/{group}/{name} is not 0")
    for group in ["HydroScheme", "SubgridScheme"]:
        if group not in f:
            problems.append(f"/{group} missing")
    if "InitialConditions:periodic" not in f["Parameters"].attrs:
        problems.append("/Parameters/InitialConditions:periodic missing")
    return spec, code, restart


def check_datasets(f, num_part, problems):
    group = f["PartType0"]
    for name in REQUIRED_DATASETS:
        if name not in group:
            problems.append(f"/PartType0/{name} missing")
    out = {}
    for name, ds in group.items():
        info = {
            "shape": list(ds.shape),
            "dtype": ds.dtype.str,
            "chunks": list(ds.chunks) if ds.chunks else None,
            "compression": ds.compression,
            "shuffle": ds.shuffle,
        }
        out[name] = info
        if ds.shape[:1] != (num_part,):
            problems.append(f"/PartType0/{name}: shape {ds.shape} for {num_part} particles")
        if ds.chunks is None:
            problems.append(f"/PartType0/{name}: not chunked")
        if ds.compression != "gzip":
            problems.append(f"/PartType0/{name}: compression {ds.compression}")
        if name in CONTRACT_DATASETS:
            kind, width = CONTRACT_DATASETS[name]
            want_shape = (num_part, width) if width else (num_part,)
            if ds.dtype != np.dtype(kind) or ds.shape != want_shape:
                problems.append(
                    f"/PartType0/{name}: {ds.dtype} {ds.shape}, want {np.dtype(kind)} {want_shape}"
                )
        info["units"] = {}
        for unit in ["U_M", "U_L", "U_t", "U_I", "U_T"]:
            exponent = ds.attrs.get(f"{unit} exponent")
            if exponent is None or np.asarray(exponent).shape != (1,):
                problems.append(f"/PartType0/{name}: no one-element '{unit} exponent'")
            else:
                info["units"][unit] = float(exponent[0])
        data = ds[...]
        info["sum"] = float(np.sum(data, dtype=np.float64)) if data.size else 0.0
    return out


def main(path):
    problems = []
    with h5py.File(path, "r") as f:
        header = check_header(f, problems)
        if header is None:
            print("\n".join(problems), file=sys.stderr)
            return 1
        spec, code, restart = check_metadata(f, problems)
        datasets = check_datasets(f, header["num_part"], problems)
        ids = f["PartType0/ParticleIDs"][...] if "ParticleIDs" in f["PartType0"] else None
    report = {
        "h5py": h5py.version.version,
        "hdf5": h5py.version.hdf5_version,
        "header": header,
        "specification": spec,
        "code": code,
        "restart": restart,
        "datasets": datasets,
        "sum_densities": datasets.get("Densities", {}).get("sum"),
        "max_particle_id": int(ids.max()) if ids is not None and ids.size else None,
    }
    print(json.dumps(report, indent=1, sort_keys=True))
    if problems:
        print("\n".join(problems), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[1]))
