"""Sweeps of the RAFSMSC parameters the paper does not give, one at a time around the defaults.

Prints a markdown table: RMS tracking / contour error [um] and the torque total
variation rate TV(tau) [N m/s] (summed over the three actuators, the definition of
docs/results.md), per scenario, for each variant. These
are the measurements behind the defaults documented in docs/controllers.md.

    python scripts/sweep_rafsmsc.py > out/sweep.md
"""

from __future__ import annotations

import sys

from rapm_cosim.app.api import simulate

SCENARIOS = ("uncertain", "disturbance", "offset", "noise")
VARIANTS: list[tuple[str, str, dict]] = [
    ("ctc", "CTC (reference)", {}),
    ("rafsmsc", "defaults", {}),
    ("rafsmsc", "delta_r = 0 (robust term as printed)", {"delta_r": 0.0}),
    ("rafsmsc", "delta_r = 1", {"delta_r": 1.0}),
    ("rafsmsc", "delta_r = 3", {"delta_r": 3.0}),
    ("rafsmsc", "delta_r = 30", {"delta_r": 30.0}),
    ("rafsmsc", "rho = 0 (no robust term)", {"rho": 0.0}),
    ("rafsmsc", "gamma = 0", {"gamma": 0.0}),
    ("rafsmsc", "gamma = 5", {"gamma": 5.0}),
    ("rafsmsc", "gamma = 50", {"gamma": 50.0}),
    ("rafsmsc", "theta bounds (0.01, 100)", {"theta_lo": 0.01, "theta_hi": 100.0}),
    ("rafsmsc", "tau_max = 1e6 (no saturation)", {"tau_max": 1e6}),
    ("rafsmsc", "s_scale = 0.05", {"s_scale": 0.05}),
    ("rafsmsc", "sdot_scale = 1", {"sdot_scale": 1.0}),
    ("rafsmsc", "eps_scale = 5, k_scale = 20 (unequal)", {"k_scale": 20.0}),
    ("rafsmsc", "eps_scale = k_scale = 20", {"eps_scale": 20.0, "k_scale": 20.0}),
    ("rafsmsc", "sdot_filter = 0", {"sdot_filter": 0.0}),
]


def cell(controller: str, scenario: str, gains: dict) -> str:
    run = simulate(controller, scenario, params={f"controller.{k}": v for k, v in gains.items()}, check=False)
    res, m = run.results, run.info
    if res.status == "failed":
        return f"fails at t = {res.end_time:.3f} s"
    tv = sum(m[f"tv_rate_tau{i}"] for i in (1, 2, 3))
    return f"{m['rms_e'] * 1e6:.3g} / {m['rms_contour'] * 1e6:.3g} / {tv:.3g}"


CAPTION = ("Cells: RMS tracking error [um] / RMS contour error [um] / TV(tau) rate, summed over the three "
           "actuators [N m/s].")


def table() -> str:
    """The markdown table (as docs/controllers.md holds it)."""
    lines = ["| variant | " + " | ".join(SCENARIOS) + " |", "|---|" + "---|" * len(SCENARIOS)]
    for controller, label, gains in VARIANTS:
        cells = [cell(controller, s, gains) for s in SCENARIOS]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> int:
    print(table())
    print("\n" + CAPTION)
    return 0


if __name__ == "__main__":
    sys.exit(main())
