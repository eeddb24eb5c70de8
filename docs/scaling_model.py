"""The network model of docs/scaling.md: expected time per step of one run split over P
ranks along the Morton order, from the halo table that `cargo bench --profile dev
--bench halo` prints (read from stdin) and the measured cost per particle-step.

    cargo bench --profile dev --bench halo -- 46 100 215 | python3 docs/scaling_model.py
"""
import math
import sys

# Measured: issue 6's run (3D Sod res 64), 1 thread, 1.790 s for 1,181,232
# particle-steps at 78d3970 (BENCHMARKS.md, "Parallel efficiency").
COST_S = 1.790 / 1_181_232
# Bytes per ghost and exchange (two a step): positions, velocities, mass and h before the
# density pass; density, pressure, Omega, sound speed, alpha and h before the force pass
# (8 doubles each).
BYTES_PER_GHOST = 64
# A rank is one node: 32 cores at a parallel efficiency of 0.9 (measured 0.94-0.96 on 2
# threads; assumed, not measured, at 32).
CORES_PER_RANK = 32
THREAD_EFFICIENCY = 0.9
NETWORKS = {
    "InfiniBand HDR (1.5 us, 12.5 GB/s)": (1.5e-6, 12.5e9),
    "10 GbE (30 us, 1.1 GB/s)": (30e-6, 1.1e9),
}


def rows(lines):
    for line in lines:
        cells = [c.strip().replace(",", "") for c in line.strip().strip("|").split("|")]
        if len(cells) == 6 and cells[0].isdigit():
            n, p, _, mean, worst, partners = cells
            yield int(n), int(p), float(mean), float(worst), int(partners)


def step_time(n, p, worst, partners, latency, bandwidth):
    own = n / p
    compute = own * COST_S / (CORES_PER_RANK * THREAD_EFFICIENCY)
    exchange = 2 * (partners * latency + worst * own * BYTES_PER_GHOST / bandwidth)
    reduce = 2 * math.ceil(math.log2(p)) * latency
    return compute, exchange + reduce


def main():
    table = sorted(rows(sys.stdin))
    print("Efficiency = compute / (compute + exchange) per step, the exchange not overlapped")
    print("with interior work (an upper bound on its cost); a rank is a node of")
    print(f"{CORES_PER_RANK} cores at {THREAD_EFFICIENCY} parallel efficiency.\n")
    names = list(NETWORKS)
    print("| N | P | particles/rank | compute ms/step | " + " | ".join(
        f"exchange ms, {n.split(' (')[0]} | efficiency, {n.split(' (')[0]}" for n in names) + " |")
    print("|---" * (4 + 2 * len(names)) + "|")
    for n, p, _, worst, partners in table:
        cells = []
        for name in names:
            latency, bandwidth = NETWORKS[name]
            compute, comm = step_time(n, p, worst, partners, latency, bandwidth)
            cells += [f"{comm * 1e3:.3f}", f"{compute / (compute + comm):.2f}"]
        print(f"| {n:.2e} | {p} | {n // p} | {compute * 1e3:.3f} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
