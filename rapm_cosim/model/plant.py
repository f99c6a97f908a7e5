"""The plant: the manipulator's state (P, Pdot) integrated with classical RK4.

State vector (4,): (x, y, vx, vy) [m, m, m/s, m/s]. Inputs held constant over a
step (zero-order hold): actuator torques tau_a (3,) [N m] and an external force
f_ext (2,) [N] on the end-effector.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from rapm_cosim.common.errors import InputError, ParameterError
from rapm_cosim.model.disturbance import ForceProfile
from rapm_cosim.model.dynamics import Manipulator, TaskSpaceState
from rapm_cosim.model.kinematics import chain_pose, geometries
from rapm_cosim.model.parameters import ManipulatorParams

#: the upper limit of ``substeps`` (the cost of one step grows linearly with it)
MAX_SUBSTEPS = 10_000


class Plant:
    """The manipulator as a dynamic system with internal state.

    ``step(t, h, tau_a, f_ext)`` integrates [t, t + h] with ``substeps`` RK4 steps,
    the inputs and the ``disturbance`` force (evaluated at t) held constant.
    On a WorkspaceError (the integrator left the workspace) the state is left
    at the start of the failed step.
    """

    def __init__(self, params: ManipulatorParams | None = None,
                 state: Sequence[float] = (0.3, 0.25, 0.0, 0.0), substeps: int = 1,
                 disturbance: ForceProfile | None = None) -> None:
        self.model = Manipulator(params)
        self._geom = geometries(self.model.params)
        self._angles: tuple | None = None  # (state, joint angles) of the last step's end pose
        self.disturbance = disturbance or ForceProfile()
        if isinstance(substeps, bool) or not isinstance(substeps, int) or not 1 <= substeps <= MAX_SUBSTEPS:
            raise ParameterError("substeps", substeps, f"an integer from 1 to MAX_SUBSTEPS = {MAX_SUBSTEPS} "
                                 "(each step costs substeps RK4 steps)")
        self.substeps = substeps
        self._initial = self._checked_state(state)
        self.state = self._initial
        self.model.evaluate(*self.state)  # raises for an unreachable start

    @staticmethod
    def _checked_state(state: Sequence[float]) -> tuple[float, float, float, float]:
        if len(state) != 4:
            raise ParameterError("state", tuple(state), "(x, y, vx, vy), shape (4,)")
        names = ("x0", "y0", "vx0", "vy0")
        for n, v in zip(names, state):
            if not math.isfinite(v):
                raise ParameterError(n, v, "a finite number")
        return (float(state[0]), float(state[1]), float(state[2]), float(state[3]))

    def reset(self, state: Sequence[float] | None = None) -> None:
        """Back to the initial state (or to ``state``)."""
        if state is not None:
            self._initial = self._checked_state(state)
        self.state = self._initial

    def derivative(self, state: Sequence[float], tau_a: Sequence[float],
                   f_ext: Sequence[float]) -> tuple[float, float, float, float]:
        """d/dt (x, y, vx, vy) = (vx, vy, Pddot) with Pddot from the forward dynamics (eq. 7)."""
        x, y, vx, vy = state
        ax, ay = self.model.forward_dynamics(x, y, vx, vy, tau_a, f_ext)
        return vx, vy, ax, ay

    def evaluate(self) -> TaskSpaceState:
        """Kinematics and task-space model at the current state."""
        return self.model.evaluate(*self.state)

    def joint_angles(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(q_a1, q_a2, q_a3), (q_b1, q_b2, q_b3) [rad] at the current position (inverse kinematics only)."""
        cached = self._angles
        if cached is not None and cached[0] is self.state:
            return cached[1]
        x, y = self.state[0], self.state[1]
        poses = [chain_pose(g, x, y, self.model.min_sin) for g in self._geom]
        return (poses[0][0], poses[1][0], poses[2][0]), (poses[0][1], poses[1][1], poses[2][1])

    def step(self, t: float, h: float, tau_a: Sequence[float], f_ext: Sequence[float] = (0.0, 0.0)) -> None:
        """Integrate [t, t + h] with RK4 in ``substeps`` equal steps; tau_a, f_ext and the
        disturbance force at t are held constant over the step."""
        for name, vals in (("tau_a", tau_a), ("f_ext", f_ext)):
            for k, v in enumerate(vals):
                if not math.isfinite(v):
                    raise InputError(f"{name}[{k}] = {v!r} is not finite")
        dx, dy = self.disturbance.force(t)
        force = (f_ext[0] + dx, f_ext[1] + dy)
        new = rk4(self.derivative, self.state, h, self.substeps, tau_a, force)
        # the end pose must be reachable too, else keep the old state; keep its joint angles
        poses = [chain_pose(g, new[0], new[1], self.model.min_sin) for g in self._geom]
        self.state = new
        self._angles = (new, ((poses[0][0], poses[1][0], poses[2][0]), (poses[0][1], poses[1][1], poses[2][1])))


def rk4(f, state, h, substeps, *args):
    """Classical fourth-order Runge-Kutta over [0, h] in ``substeps`` steps of a
    time-invariant f(state, *args) -> d state/dt, for the 4-state (x, y, vx, vy).

    Written out for four components (no per-component loops): with the velocity-product
    forward dynamics this took one plant step from 38 us to 26 us (row 3 of
    benchmarks/bench_model.py, before and after).
    """
    dt = h / substeps
    half = 0.5 * dt
    sixth = dt / 6.0
    x, y, vx, vy = state
    for _ in range(substeps):
        a1, b1, c1, d1 = f((x, y, vx, vy), *args)
        a2, b2, c2, d2 = f((x + half * a1, y + half * b1, vx + half * c1, vy + half * d1), *args)
        a3, b3, c3, d3 = f((x + half * a2, y + half * b2, vx + half * c2, vy + half * d2), *args)
        a4, b4, c4, d4 = f((x + dt * a3, y + dt * b3, vx + dt * c3, vy + dt * d3), *args)
        x += sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        y += sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        vx += sixth * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
        vy += sixth * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
    return x, y, vx, vy
