#!/usr/bin/env python3
"""Opens spmhd snapshots, as written, with swiftsimio, yt and pynbody (their SWIFT
readers), and checks what each reports against h5py's raw read of the same file.

Usage: check_readers.py OUT_DIR SNAPSHOT.h5 [SNAPSHOT.h5 ...]
For every snapshot and reader: the particle count, the densities in g/cm^3 and the
coordinates in cm, row for row (matched by ParticleIDs), so that no particle is dropped,
wrapped or converted wrongly, and for MHD runs B in tesla (the code unit of B is
sqrt(4 pi) G, since mu0 = 1); then a slice (or, for a 2D run, swiftsimio's projection
through its slab) of the density, saved as a PNG in OUT_DIR and checked to be finite and
within the particles' range. Prints one JSON object: per snapshot, per reader, what it
found. Exits 1 with the failed check on stderr. Exit 3: a reader is not importable.

Known limits of the readers themselves, checked so that a release that lifts them shows:
pynbody 2.8 reads only 3D SWIFT files (it asserts Dimension == 3), and yt 4.4's SWIFT
frontend sizes its periodicity by Dimension, which its particle index then indexes in 3D,
so a 2D file needs `ds.force_periodicity()` before its first read.
"""

import json
import os
import sys
import warnings

try:
    import h5py
    import numpy as np
    import matplotlib

    matplotlib.use("Agg")
    import swiftsimio
    import yt
    import pynbody
except ImportError as err:  # pragma: no cover - depends on the environment
    print(f"a reader is not importable: {err}", file=sys.stderr)
    sys.exit(3)

# numpy warns when yt converts SWIFT's one-element header arrays with float().
warnings.filterwarnings("ignore", category=DeprecationWarning)
yt.set_log_level(40)

TESLA_PER_CODE_B = np.sqrt(4.0 * np.pi) * 1e-4
# swiftsimio rounds each base unit to 5 significant figures (the current unit among them).
SWIFTSIMIO_UNIT_RTOL = 1e-4


class Failed(Exception):
    pass


def check(condition, what):
    if not condition:
        raise Failed(what)


def raw_read(path):
    with h5py.File(path, "r") as f:
        h = f["Header"].attrs
        p = f["PartType0"]
        raw = {
            "dim": int(h["Dimension"][0]),
            "n": int(h["NumPart_Total"][0]),
            "box": np.asarray(h["BoxSize"], dtype=float),
            "time": float(h["Time"][0]),
            "periodic": int(f["Parameters"].attrs["InitialConditions:periodic"]),
            "ids": p["ParticleIDs"][:],
            "rho": p["Densities"][:],
            "x": p["Coordinates"][:],
            "b": p["MagneticFluxDensities"][:] if "MagneticFluxDensities" in p else None,
        }
    check(raw["x"].shape == (raw["n"], 3), "raw coordinates' shape")
    return raw


def by_id(raw, ids, values):
    """`values` (a reader's rows, named by `ids`) in the file's row order."""
    ids = np.asarray(ids).astype(np.uint64)
    check(len(ids) == raw["n"], f"{len(ids)} rows for {raw['n']} particles")
    order = np.argsort(ids)
    check(np.array_equal(ids[order], np.sort(raw["ids"])), "the particle IDs differ")
    where = np.searchsorted(ids[order], raw["ids"])
    return np.asarray(values)[order][where]


def check_rows(raw, reader, ids, rho, x):
    check(np.array_equal(by_id(raw, ids, rho), raw["rho"]), f"{reader}: densities differ")
    x = by_id(raw, ids, x)
    check(np.array_equal(x, raw["x"]), f"{reader}: coordinates differ (wrapped or moved)")
    check(
        np.all(x >= 0.0) and np.all(x < raw["box"]),
        f"{reader}: coordinates outside [0, BoxSize)",
    )


def check_image(raw, reader, image, png):
    image = np.asarray(image, dtype=float)
    check(image.size > 0 and np.all(np.isfinite(image)), f"{reader}: image not finite")
    lo, hi = raw["rho"].min(), raw["rho"].max()
    # A kernel-weighted mean or sum of densities: never negative, not far above the
    # largest, and over most of the picture within the particles' range.
    check(image.min() >= 0.0, f"{reader}: negative density in the image")
    check(image.max() <= 1.5 * hi, f"{reader}: image max {image.max()} vs rho max {hi}")
    median = float(np.median(image))
    check(0.5 * lo <= median <= 1.5 * hi, f"{reader}: image median {median} vs [{lo}, {hi}]")
    check(os.path.getsize(png) > 1000, f"{reader}: {png} is empty")
    return {"png": png, "min": float(image.min()), "max": float(image.max()), "median": median}


def save(image, png, extent):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4, 4))
    im = ax.imshow(np.asarray(image).T, origin="lower", extent=extent)
    fig.colorbar(im, ax=ax)
    fig.savefig(png)
    plt.close(fig)


def with_swiftsimio(raw, path, out):
    from swiftsimio.visualisation.projection import project_gas
    from swiftsimio.visualisation.slice import slice_gas

    data = swiftsimio.load(path)
    gas = data.gas
    check(data.metadata.n_gas == raw["n"], "swiftsimio: gas count")
    rho = gas.densities
    check(rho.units == swiftsimio.objects.unyt.Unit("g/cm**3"), f"swiftsimio: rho in {rho.units}")
    x = gas.coordinates.to_value("cm")
    check_rows(raw, "swiftsimio", gas.particle_ids.value, rho.to_value("g/cm**3"), x)
    check(np.array_equal(data.metadata.boxsize.to_value("cm"), raw["box"]), "swiftsimio: box")
    check(data.metadata.time.to_value("s") == raw["time"], "swiftsimio: time")
    found = {"count": int(len(rho)), "density_units": str(rho.units)}
    if raw["b"] is not None:
        b = gas.magnetic_flux_densities.to_value("T")
        check(
            np.allclose(b, raw["b"] * TESLA_PER_CODE_B, rtol=SWIFTSIMIO_UNIT_RTOL, atol=0),
            "swiftsimio: B in tesla",
        )
        found["b_units"] = str(gas.magnetic_flux_densities.units)
    box = data.metadata.boxsize
    if raw["dim"] == 3:
        # SPH slice through the middle of z, without periodic images along open axes.
        image = slice_gas(
            data, resolution=64, z_slice=0.5 * box[2], project="masses", periodic=bool(raw["periodic"])
        ).to_value("g/cm**3")
        kind = "slice"
    else:
        # A 2D run is a slab of unit thickness: its projection is its density.
        image = project_gas(data, resolution=64, project="masses", periodic=bool(raw["periodic"]))
        image = image.to_value("g/cm**2")
        kind = "projection"
    png = os.path.join(out, f"swiftsimio_{raw['dim']}d.png")
    save(image, png, [0, float(box[0].value), 0, float(box[1].value)])
    found[kind] = check_image(raw, "swiftsimio", image, png)
    return found


def with_yt(raw, path, out):
    from yt.frontends.swift.api import SwiftDataset

    ds = yt.load(path)
    check(isinstance(ds, SwiftDataset), f"yt: read as {type(ds).__name__}")
    check(ds.dimensionality == raw["dim"], "yt: dimensionality")
    found = {}
    if raw["dim"] < 3:
        # yt 4.4: a periodicity of `dimensionality` entries, indexed in 3D by the index.
        try:
            ds.all_data()["PartType0", "Densities"]
            found["needs_force_periodicity"] = False
        except IndexError:
            found["needs_force_periodicity"] = True
            check(raw["periodic"] == 1, "yt: no workaround for a 2D run with open axes here")
            ds = yt.load(path)
            ds.force_periodicity()
    check(
        np.array_equal(ds.domain_right_edge.to_value("cm"), raw["box"]), "yt: domain_right_edge"
    )
    check(float(ds.current_time.to_value("s")) == raw["time"], "yt: time")
    ad = ds.all_data()
    rho = ad["PartType0", "Densities"].to("g/cm**3")
    x = ad["PartType0", "Coordinates"].to_value("cm")
    check_rows(raw, "yt", ad["PartType0", "ParticleIDs"].d, rho.d, x)
    found.update({"count": int(len(rho)), "density_units": str(ad["PartType0", "Densities"].units)})
    centre = 0.5 * raw["box"]
    if raw["dim"] < 3:
        centre[2] = 0.0
    plot = yt.SlicePlot(ds, "z", ("gas", "density"), center=ds.arr(centre, "cm"), buff_size=(64, 64))
    image = plot.frb["gas", "density"].to_value("g/cm**3")
    png = plot.save(os.path.join(out, f"yt_{raw['dim']}d.png"))[0]
    found["slice"] = check_image(raw, "yt", image, png)
    return found


def with_pynbody(raw, path, out):
    import pynbody.plot.sph

    if raw["dim"] != 3:
        try:
            pynbody.load(path)
        except AssertionError as err:
            check("3-dimensional" in str(err), f"pynbody: {err}")
            return {"unsupported": str(err)}
        raise Failed("pynbody now reads a 2D SWIFT file: check it here")
    sim = pynbody.load(path)
    check(type(sim).__name__ == "SwiftSnap", f"pynbody: read as {type(sim).__name__}")
    gas = sim.gas
    check(len(gas) == raw["n"] and len(sim) == raw["n"], "pynbody: gas count")
    rho = gas["rho"]
    check(str(rho.units) == "g cm**-3", f"pynbody: rho in {rho.units}")
    x = gas["pos"].in_units("cm")
    check_rows(raw, "pynbody", gas["iord"], rho.in_units("g cm**-3"), x)
    found = {"count": int(len(gas)), "density_units": str(rho.units)}
    box = raw["box"]
    png = os.path.join(out, "pynbody_3d.png")
    import matplotlib.pyplot as plt

    # Centred on the box (pynbody's images are centred on 0), a slice at z = 0 there,
    # drawn by pynbody on the current figure.
    plt.figure(figsize=(4, 4))
    with pynbody.transformation.translate(sim, -0.5 * box):
        image = pynbody.plot.sph.image(
            gas,
            qty="rho",
            units="g cm**-3",
            width=f"{min(box[0], box[1])} cm",
            resolution=64,
            log=False,
            return_array=True,
        )
    plt.savefig(png)
    plt.close()
    found["slice"] = check_image(raw, "pynbody", image, png)
    return found


def main(out, paths):
    report = {}
    for path in paths:
        raw = raw_read(path)
        entry = {"n": raw["n"], "dim": raw["dim"]}
        for name, read in [("swiftsimio", with_swiftsimio), ("yt", with_yt), ("pynbody", with_pynbody)]:
            try:
                entry[name] = read(raw, path, out)
            except Failed as err:
                print(f"{path}: {err}", file=sys.stderr)
                return 1
        report[path] = entry
    report["versions"] = {
        "swiftsimio": swiftsimio.__version__,
        "yt": yt.__version__,
        "pynbody": pynbody.__version__,
        "numpy": np.__version__,
    }
    print(json.dumps(report, indent=1, sort_keys=True))
    return 0


if __name__ == "__main__":
    if len(sys.argv) < 3:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[1], sys.argv[2:]))
