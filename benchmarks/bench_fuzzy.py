"""Benchmark of the section IV fuzzy system (Tables 2 and 3): exact inference vs control surface.

Prints microseconds per evaluation (min and median of timeit repeats) of

- scikit-fuzzy's ControlSystemSimulation.compute() (distinct inputs on every call,
  so its result cache never answers),
- the vectorised builder per point,
- FuzzySurface.evaluate (hand-written bilinear lookup) and FuzzyGains.evaluate,
- scipy.interpolate.RegularGridInterpolator on the same table, one point per call,

the time to load the shipped table and to build it, and the interpolation error
of the 129 x 129 table against the exact inference on random points.

Run: python benchmarks/bench_fuzzy.py [--full]   (--full also builds the whole table
through ControlSystemSimulation, about 2.5 minutes).
"""

from __future__ import annotations

import argparse
import statistics
import timeit

import numpy as np
from scipy.interpolate import RegularGridInterpolator

from rapm_cosim.control.fuzzy import builder, rules
from rapm_cosim.control.fuzzy import surface as surfaces

REPEAT = 7


def per_call_us(fn, number: int, repeat: int = REPEAT) -> tuple[float, float]:
    times = timeit.Timer(fn).repeat(repeat=repeat, number=number)
    per = [t / number * 1e6 for t in times]
    return min(per), statistics.median(per)


def line(label: str, stats: tuple[float, float], unit: str = "us/eval") -> None:
    print(f"  {label:<52s} min {stats[0]:10.2f}   median {stats[1]:10.2f}  {unit}")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--full", action="store_true",
                        help="also build 129 x 129 through ControlSystemSimulation (~2.5 min)")
    args = parser.parse_args()
    rng = np.random.default_rng(12345)
    n = rules.DEFAULT_GRID_SIZE

    print(f"fuzzy system: {len(rules.S_TERMS)} x {len(rules.SDOT_TERMS)} = 15 rules, 2 outputs, "
          f"universe {rules.UNIVERSE_POINTS} nodes; table {n} x {n}")

    # ---------------------------------------------------------- table load / build
    print("\ntable")
    surfaces._shipped_surface.cache_clear()
    t_load = min(timeit.repeat(lambda: surfaces.FuzzySurface.from_file(surfaces.shipped_surface_path(n)),
                               repeat=REPEAT, number=1))
    print(f"  load shipped .npz + fingerprint check                 {t_load * 1e3:10.2f} ms")
    surface = surfaces.FuzzySurface.default()
    t_vec = min(timeit.repeat(lambda: builder.build_tables(n, "vectorised"), repeat=3, number=1))
    print(f"  build {n}x{n}, vectorised skfuzzy functions            {t_vec:10.2f} s")

    exact = builder.ExactFuzzySystem()
    pts = iter(rng.uniform(-1.0, 1.0, size=(REPEAT * 60 + 100, 2)).tolist())

    def one_exact() -> None:
        s, d = next(pts)
        exact.exact_inference(s, d)

    ex_stats = per_call_us(one_exact, number=60)
    est = ex_stats[1] * 1e-6 * n * n
    if args.full:
        t0 = timeit.default_timer()
        builder.build_tables(n, "simulation")
        print(f"  build {n}x{n}, ControlSystemSimulation.compute()      "
              f"{timeit.default_timer() - t0:10.2f} s")
    else:
        print(f"  build {n}x{n}, ControlSystemSimulation.compute()      {est:10.2f} s "
              f"(estimated: {n * n} x median compute; --full to measure)")

    # ---------------------------------------------------------- per evaluation
    print("\nper evaluation (both outputs)")
    line("skfuzzy ControlSystemSimulation.compute()", ex_stats)
    batch = rng.uniform(-1.0, 1.0, size=(4096, 2))
    vec = per_call_us(lambda: builder.vectorised_inference(batch[:, 0], batch[:, 1]), number=1, repeat=5)
    line("vectorised_inference, batch of 4096 (per point)",
         (vec[0] / batch.shape[0], vec[1] / batch.shape[0]))

    s_q, d_q = 0.3141, -0.2718
    line("FuzzySurface.evaluate (bilinear, scalar Python)",
         per_call_us(lambda: surface.evaluate(s_q, d_q), number=20000))
    gains = surfaces.FuzzyGains()
    line("FuzzyGains.evaluate (scaling + lookup)",
         per_call_us(lambda: gains.evaluate(0.0123, -0.456), number=20000))
    axis = surface.axis
    rgi = RegularGridInterpolator((axis, axis), np.stack([surface.eps_table, surface.k_table], -1))
    q = np.array([[s_q, d_q]])
    line("scipy RegularGridInterpolator, 1 point per call",
         per_call_us(lambda: rgi(q), number=2000))
    line("scipy RegularGridInterpolator, 1 point, from floats",
         per_call_us(lambda: rgi((s_q, d_q)), number=2000))
    assert np.allclose(rgi(q)[0], surface.evaluate(s_q, d_q), atol=1e-12, rtol=0.0)

    # ---------------------------------------------------------- accuracy
    print(f"\ninterpolation error of the {n}x{n} table (normalised units; range width 2)")
    p200 = rng.uniform(-1.0, 1.0, size=(200, 2))
    ref200 = np.array([exact.exact_inference(s, d) for s, d in p200])
    vec200 = np.stack(builder.vectorised_inference(p200[:, 0], p200[:, 1]), -1)
    print(f"  vectorised vs compute(), 200 random points: max |diff| "
          f"{np.abs(vec200 - ref200).max():.2e}")
    for label, p, ref in (
        ("200 random points vs compute()", p200, ref200),
        ("100000 random points vs vectorised", rng.uniform(-1, 1, size=(100000, 2)), None),
    ):
        if ref is None:
            ref = np.stack(builder.vectorised_inference(p[:, 0], p[:, 1]), -1)
        ours = np.array([surface.evaluate(s, d) for s, d in p])
        err = np.abs(ours - ref).max(axis=0)
        print(f"  {label:<38s} eps {err[0]:.5f} ({err[0] / 2:.4f} of range)   "
              f"K {err[1]:.5f} ({err[1] / 2:.4f} of range)")
        if ref.shape[0] > 1000:
            print(f"  output range (exact): eps [{ref[:, 0].min():.4f}, {ref[:, 0].max():.4f}]  "
                  f"K [{ref[:, 1].min():.4f}, {ref[:, 1].max():.4f}]")
    print(f"  table max |eps_n| {np.abs(surface.eps_table).max():.10f}  "
          f"max |k_n| {np.abs(surface.k_table).max():.10f}  "
          f"(OUTPUT_LIMIT = {rules.OUTPUT_LIMIT:.10f})")


if __name__ == "__main__":
    main()
