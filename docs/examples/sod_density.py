"""Run a 1D Sod shock tube on an spmhd server, download its last snapshot and plot the
density against the exact Riemann solution; then open the same file with swiftsimio.

    python docs/examples/sod_density.py [--url http://127.0.0.1:8080] [--token T] [--out sod.png]

Needs h5py, numpy and matplotlib (and swiftsimio for the last part).
"""

import argparse
import json
import time
import urllib.request

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def call(url, token, method="GET", body=None):
    request = urllib.request.Request(url, method=method, data=body)
    request.add_header("content-type", "application/json")
    if token:
        request.add_header("authorization", f"Bearer {token}")
    with urllib.request.urlopen(request) as response:
        return response.read()


def sod_exact(x, t, gamma=1.4, left=(1.0, 0.0, 1.0), right=(0.125, 0.0, 0.1)):
    """Density of the exact Riemann solution (Toro 2009, ch. 4) at positions x, time t,
    for an interface at x = 0 and states (rho, v, P)."""
    (rl, vl, pl), (rr, vr, pr) = left, right
    cl, cr = np.sqrt(gamma * pl / rl), np.sqrt(gamma * pr / rr)

    def wave(p, r, pk, ck):  # f_K(p) and its slope, rarefaction or shock
        if p <= pk:
            f = 2 * ck / (gamma - 1) * ((p / pk) ** ((gamma - 1) / (2 * gamma)) - 1)
            return f, (p / pk) ** (-(gamma + 1) / (2 * gamma)) / (r * ck)
        a, b = 2 / ((gamma + 1) * r), (gamma - 1) / (gamma + 1) * pk
        q = np.sqrt(a / (p + b))
        return (p - pk) * q, q * (1 - (p - pk) / (2 * (b + p)))

    p = 0.5 * (pl + pr)
    for _ in range(50):  # Newton on f_L(p) + f_R(p) + v_R - v_L = 0
        (fl, dl), (fr, dr) = wave(p, rl, pl, cl), wave(p, rr, pr, cr)
        p = max(p - (fl + fr + vr - vl) / (dl + dr), 1e-12)
    v = 0.5 * (vl + vr) + 0.5 * (wave(p, rr, pr, cr)[0] - wave(p, rl, pl, cl)[0])
    g = (gamma - 1) / (gamma + 1)
    rho_star_l = rl * (p / pl) ** (1 / gamma)  # behind the left rarefaction
    rho_star_r = rr * (p / pr + g) / (g * p / pr + 1)  # behind the right shock
    shock = vr + cr * np.sqrt((gamma + 1) / (2 * gamma) * p / pr + (gamma - 1) / (2 * gamma))
    head, tail = vl - cl, v - cl * (p / pl) ** ((gamma - 1) / (2 * gamma))
    s = x / t
    fan = rl * (2 / (gamma + 1) + g / cl * (vl - s)) ** (2 / (gamma - 1))
    return np.select(
        [s < head, s < tail, s < v, s < shock],
        [rl, fan, rho_star_l, rho_star_r],
        rr,
    )


def main():
    args = argparse.ArgumentParser()
    args.add_argument("--url", default="http://127.0.0.1:8080")
    args.add_argument("--token", default=None)
    args.add_argument("--out", default="sod.png")
    a = args.parse_args()

    spec = {"scene": "sod", "dim": 1, "resolution": 200, "t_end": 0.2}
    job = json.loads(call(f"{a.url}/v1/jobs", a.token, "POST", json.dumps(spec).encode()))
    while job["status"] in ("queued", "running"):
        time.sleep(0.5)
        job = json.loads(call(f"{a.url}/v1/jobs/{job['id']}", a.token))
    if job["status"] != "succeeded":
        raise SystemExit(f"job {job['id']} ended {job['status']}")
    snapshots = json.loads(call(f"{a.url}/v1/jobs/{job['id']}/snapshots", a.token))["snapshots"]
    last = snapshots[-1]
    with open("sod_last.h5", "wb") as f:
        f.write(call(f"{a.url}{last['href']}", a.token))

    with h5py.File("sod_last.h5", "r") as f:
        t = f["Header"].attrs["Time"][0]
        # Scene coordinates are the file's plus the header's Origin.
        x = f["PartType0/Coordinates"][:, 0] + f["Header"].attrs["Origin"][0]
        rho = f["PartType0/Densities"][:]
        fluid = f["PartType0/IsBoundary"][:] == 0
    exact = sod_exact(x[fluid], t)
    l1 = np.mean(np.abs(rho[fluid] - exact))
    order = np.argsort(x[fluid])
    plt.plot(x[fluid][order], rho[fluid][order], ".", ms=3, label="spmhd")
    plt.plot(x[fluid][order], exact[order], "-", label="exact")
    plt.xlabel("x")
    plt.ylabel("density")
    plt.title(f"Sod, t = {t:.3f}, density L1 {l1:.2e}")
    plt.legend()
    plt.savefig(a.out, dpi=120)
    print(f"t = {t:.3f}: {fluid.sum()} fluid particles, density L1 {l1:.3e}; {a.out}")

    try:
        import swiftsimio
    except ImportError:
        return
    data = swiftsimio.load("sod_last.h5")
    print("swiftsimio:", data.gas.densities[:3], data.metadata.boxsize)


if __name__ == "__main__":
    main()
