"""Cost of the platen's magnet field: one direct B_pmy1(g) (seed 002, eqs 5-8) versus the
spline lookup the plant uses, on the same gaps in the same run.

    .venv/bin/python benchmarks/bench_platen_field.py [--repeat N]

Prints the time per gap of each and the ratio, plus the one-off cost of the table and the
largest relative difference between the two over the gaps timed.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from maglab.plants.platen.magnets import MagnetArray, pm_field_table, pm_first_harmonic


def best_of(fun, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fun()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="best of N runs")
    parser.add_argument("--gaps", type=int, default=50, help="gaps per run")
    args = parser.parse_args()

    magnets = MagnetArray()
    gaps = np.linspace(0.01, 0.12, args.gaps) + 1.234e-4  # off the table grid

    t0 = time.perf_counter()
    table = pm_field_table(magnets)
    t_table = time.perf_counter() - t0

    direct_values = pm_first_harmonic(gaps, magnets)  # 8 x 8 Gauss points, 100 images
    t_direct = best_of(lambda: [pm_first_harmonic(float(g), magnets) for g in gaps],
                       args.repeat) / gaps.size
    t_spline = best_of(lambda: [table(float(g)) for g in gaps], args.repeat) / gaps.size
    t_batch = best_of(lambda: table(gaps), args.repeat) / gaps.size
    err = np.max(np.abs(table(gaps) / direct_values - 1))

    print(f"table (once per session, {table.grid.size} gaps, 16 x 16 points): "
          f"{t_table * 1e3:.1f} ms")
    print(f"direct B_pmy1(g), 8 x 8 points, 100 images: {t_direct * 1e6:10.1f} us per gap")
    print(f"spline lookup, one gap per call:            {t_spline * 1e6:10.2f} us per gap")
    print(f"spline lookup, {gaps.size} gaps per call:             {t_batch * 1e6:10.3f} us per gap")
    print(f"ratio direct / spline (one gap per call): {t_direct / t_spline:8.0f}")
    print(f"ratio direct / spline (batched):          {t_direct / t_batch:8.0f}")
    print(f"largest relative difference spline vs direct (8 x 8): {err:.2e}")


if __name__ == "__main__":
    main()
