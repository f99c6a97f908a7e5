"""Cost of the model's hot path, in microseconds per call.

    python benchmarks/bench_model.py

(1) Manipulator.evaluate: inverse kinematics, J_i, Jdot_i, M_e, C_e and S together;
(2) Manipulator.regressor (Y, 2 x 9) for an already evaluated state;
(3) one Plant.step with substeps = 1 (one RK4 step: 4 forward-dynamics evaluations);
(4) the same M_e / C_e / S evaluation as (1) written with numpy (an np.array per chain and @),
    timed in the same run so that the scalar / numpy ratio is measured on the same machine.

Each is timed with timeit: ``repeat`` runs of ``number`` calls; the min and the median of the
per-call time are printed. Target for (1): <= 20 us.
"""

from __future__ import annotations

import os
import platform
import statistics
import sys
import timeit

import numpy as np

from rapm_cosim.model.dynamics import Manipulator
from rapm_cosim.model.parameters import ManipulatorParams
from rapm_cosim.model.plant import Plant

REPEAT = 7
TARGET_EVALUATE_US = 20.0
STATE = (0.31, 0.27, 0.12, -0.05)  # a pose near the rose, a typical speed


class NumpyModel:
    """M_e, C_e, S with numpy arrays per chain (model-notes sections 1-2), for comparison."""

    def __init__(self, params: ManipulatorParams) -> None:
        self.chains = [(np.array([c.base_x, c.base_y]), c.a.l, c.b.l, c.mode, c.p1, c.p2, c.p3)
                       for c in params.chains]
        self.m_payload = params.m_payload

    def evaluate(self, x, y, vx, vy):
        P = np.array([x, y])
        V = np.array([vx, vy])
        Me = self.m_payload * np.eye(2)
        Ce = np.zeros((2, 2))
        S = np.empty((3, 2))
        for k, (A, la, lb, mode, p1, p2, p3) in enumerate(self.chains):
            d = P - A
            D = np.linalg.norm(d)
            qa = np.arctan2(d[1], d[0]) + mode * np.arccos((D * D + la * la - lb * lb) / (2.0 * la * D))
            r = P - (A + la * np.array([np.cos(qa), np.sin(qa)]))
            qb = np.arctan2(r[1], r[0])
            B = np.array([[-la * np.sin(qa), -lb * np.sin(qb)], [la * np.cos(qa), lb * np.cos(qb)]])
            J = np.linalg.inv(B)
            wa, wb = J @ V
            Bdot = np.array([[-la * np.cos(qa) * wa, -lb * np.cos(qb) * wb],
                             [-la * np.sin(qa) * wa, -lb * np.sin(qb) * wb]])
            Jdot = -J @ Bdot @ J
            c, s = np.cos(qb - qa), np.sin(qb - qa)
            M = np.array([[p1, p2 * c], [p2 * c, p3]])
            C = np.array([[0.0, -p2 * s * wb], [p2 * s * wa, 0.0]])
            Me += J.T @ M @ J
            Ce += J.T @ (M @ Jdot + C @ J)
            S[k] = J[0]
        return Me, Ce, S


def per_call_us(stmt) -> tuple[float, float]:
    """(min, median) of the per-call time in microseconds."""
    timer = timeit.Timer(stmt)
    number, _ = timer.autorange()  # calls per run so that one run takes >= 0.2 s
    runs = [t / number * 1e6 for t in timer.repeat(repeat=REPEAT, number=number)]
    return min(runs), statistics.median(runs)


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main() -> None:
    print(f"python {platform.python_version()} ({platform.python_implementation()}, {sys.platform}, "
          f"{platform.machine()}), numpy {np.__version__}")
    print(f"cpu: {cpu_name()}, {os.cpu_count()} logical; timeit: {REPEAT} repeats, autorange calls each")
    print()

    params = ManipulatorParams()
    model = Manipulator(params)
    numpy_model = NumpyModel(params)
    st = model.evaluate(*STATE)

    # the numpy version computes the same thing (otherwise the comparison means nothing)
    Me, Ce, S = numpy_model.evaluate(*STATE)
    for name, a, b in (("M_e", Me, st.M_e), ("C_e", Ce, st.C_e), ("S", S, st.S)):
        if not np.allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(b).max()):
            raise SystemExit(f"numpy reference disagrees with Manipulator.evaluate on {name}")

    plant = Plant(params, state=(0.31, 0.27, 0.0, 0.0), substeps=1)  # at rest, zero torque: stays put
    zero = (0.0, 0.0, 0.0)
    v_r, a_r = (0.1, -0.04), (0.5, 0.3)

    rows = [
        ("(1) Manipulator.evaluate (IK + M_e, C_e, S)", lambda: model.evaluate(*STATE)),
        ("(2) Manipulator.regressor (given a state)", lambda: model.regressor(st, *v_r, *a_r)),
        ("(3) Plant.step, RK4, substeps=1", lambda: plant.step(0.0, 1e-3, zero)),
        ("(4) numpy M_e, C_e, S (np.array per chain, @)", lambda: numpy_model.evaluate(*STATE)),
        ("(5) forward_dynamics (velocity-product form)", lambda: model.forward_dynamics(*STATE, zero)),
        ("(6) evaluate + acceleration (matrix form)", lambda: model.acceleration(model.evaluate(*STATE), zero)),
    ]
    results = {}
    print(f"{'':48s} {'min us':>9s} {'median us':>10s}")
    for label, fn in rows:
        lo, med = per_call_us(fn)
        results[label[:3]] = (lo, med)
        print(f"{label:48s} {lo:9.2f} {med:10.2f}")
    print()
    ev, npy = results["(1)"], results["(4)"]
    print(f"numpy / scalar ratio for the same evaluation: {npy[0] / ev[0]:.1f}x (min), "
          f"{npy[1] / ev[1]:.1f}x (median)")
    verdict = "met" if ev[1] <= TARGET_EVALUATE_US else "MISSED"
    print(f"target (1) <= {TARGET_EVALUATE_US:g} us: {verdict} (median {ev[1]:.2f} us)")


if __name__ == "__main__":
    main()
