"""Drive the project's FMUs with plain fmpy ``FMU2Slave`` calls, without ``rapm_cosim``.

Standalone on purpose: it imports only the standard library and fmpy, so it runs in an
environment that has no ``rapm_cosim`` (tests/test_clean_env.py copies it into a clean
virtual environment) and, run as a subprocess by the tests, it lets a crash of an FMU fail
a test instead of killing pytest. Usage::

    python fmi_drive.py COMMAND ARGS.json OUT.json

COMMAND is one of the ``cmd_*`` functions below; ARGS.json holds its keyword arguments;
the result is written to OUT.json (floats as JSON numbers, which round-trip exactly).

The closed loop is the shipped systems' (rapm_cosim/app/systems.py): trajectory outputs and
the plant's x, y, vx, vy feed the controller, the controller's torques feed the plant,
stepped Gauss-Seidel like the project's master: at t_k the controller reads the plant
state and the reference valued at t_k and steps, then the plant (with the new torques) and
the trajectory step. Row k holds t_k, the plant's x, y at t_k and the torques computed at
t_k (held over [t_k, t_k+1)).
"""

from __future__ import annotations

import json
import os
import sys
import traceback
from pathlib import Path
from typing import Any

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    calloc,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    free,
)

REFERENCE = ("x_d", "y_d", "vx_d", "vy_d", "ax_d", "ay_d")
MEASURED = ("x", "y", "vx", "vy")
TORQUES = ("tau_a1", "tau_a2", "tau_a3")
CONTROLLER = {"ctc": "CtcController", "rafsmsc": "RafsmscController"}
STEP = 1e-3
STATUS = {0: "ok", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}

# ---------------------------------------------------------------------------- logging
#: (instance name, status, message) of every FMU log message of this process. fmpy's logger
#: proxy is process-wide, so one callback collects everything, keyed by instance name.
MESSAGES: list[tuple[str, int, str]] = []


def _on_log(env: Any, instance: bytes, status: int, category: bytes, message: bytes) -> None:
    MESSAGES.append((instance.decode() if instance else "", int(status), message.decode() if message else ""))


_CALLBACKS = fmi2CallbackFunctions()
_CALLBACKS.logger = fmi2CallbackLoggerTYPE(_on_log)
_CALLBACKS.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
_CALLBACKS.freeMemory = fmi2CallbackFreeMemoryTYPE(free)

_EXTRACTED: dict[str, str] = {}


def unzip(fmu: str | Path) -> str:
    """Extract ``fmu`` once per process, under ``./unzipped/`` (the tests run this script in a
    temporary directory)."""
    key = str(Path(fmu).resolve())
    if key not in _EXTRACTED:
        where = Path.cwd() / "unzipped" / f"{Path(key).stem}-{os.getpid()}-{len(_EXTRACTED)}"
        where.mkdir(parents=True)
        _EXTRACTED[key] = str(extract(key, unzipdir=str(where)))
    return _EXTRACTED[key]


class Fmu:
    """One instance of an FMU, with typed access by variable name."""

    def __init__(self, path: str | Path, name: str, unzip_dir: str | None = None) -> None:
        self.path = str(path)
        self.name = name
        self.md = read_model_description(self.path)
        self.unzip_dir = unzip_dir or unzip(self.path)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.type = {v.name: v.type for v in self.md.modelVariables}
        self.causality = {v.name: v.causality for v in self.md.modelVariables}
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip_dir,
                               modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)

    def messages(self) -> list[tuple[int, str]]:
        return [(s, m) for i, s, m in MESSAGES if i == self.name]

    def instantiate(self) -> None:
        self.slave.instantiate(callbacks=_CALLBACKS, loggingOn=True)

    def set(self, values: dict[str, Any]) -> None:
        """One fmi2SetXxx call per type (in the order given within a type)."""
        by_type: dict[str, tuple[list[int], list[Any]]] = {}
        for name, value in values.items():
            refs, vals = by_type.setdefault(self.type[name], ([], []))
            refs.append(self.vr[name])
            vals.append(value)
        for t, (refs, vals) in by_type.items():
            if t == "Real":
                self.slave.setReal(refs, [float(v) for v in vals])
            elif t == "Integer":
                self.slave.setInteger(refs, [int(v) for v in vals])
            elif t == "Boolean":
                self.slave.setBoolean(refs, [bool(v) for v in vals])
            else:
                raise ValueError(f"{self.name}: unsupported type {t}")

    def get(self, names: tuple[str, ...] | list[str]) -> list[float]:
        return self.slave.getReal([self.vr[n] for n in names])

    def start(self, params: dict[str, Any], t0: float = 0.0) -> None:
        """Instantiate, set the parameters, setupExperiment and enter initialization mode."""
        self.instantiate()
        self.set(params)
        self.slave.setupExperiment(startTime=t0)
        self.slave.enterInitializationMode()

    def free(self) -> None:
        self.slave.terminate()
        self.slave.freeInstance()


# ---------------------------------------------------------------------------- closed loop
class Loop:
    """The shipped closed loop on three FMU instances."""

    def __init__(self, fmu_dir: str | Path, controller: str, params: dict[str, dict[str, Any]],
                 suffix: str = "") -> None:
        d = Path(fmu_dir)
        self.params = params
        self.trajectory = Fmu(d / "RoseTrajectory.fmu", "trajectory" + suffix)
        self.controller = Fmu(d / f"{CONTROLLER[controller]}.fmu", "controller" + suffix)
        self.plant = Fmu(d / "RapmPlant.fmu", "plant" + suffix)
        self.fmus = (self.trajectory, self.controller, self.plant)

    def initialize(self, t0: float = 0.0) -> None:
        for f, role in zip(self.fmus, ("trajectory", "controller", "plant")):
            f.start(self.params.get(role, {}), t0)
        self._exchange_initial()
        for f in self.fmus:
            f.slave.exitInitializationMode()

    def _exchange_initial(self) -> None:
        """Initial outputs to the inputs, in initialization mode (as the master does)."""
        self.controller.set(dict(zip(MEASURED, self.plant.get(MEASURED))))
        self.controller.set(dict(zip(REFERENCE, self.trajectory.get(REFERENCE))))
        self.plant.set(dict(zip(TORQUES, self.controller.get(TORQUES))))

    def step(self, t: float, h: float = STEP) -> list[float]:
        """One Gauss-Seidel step at t: controller, then plant and trajectory; returns the row."""
        x = self.plant.get(MEASURED)
        ref = self.trajectory.get(REFERENCE)
        self.controller.set(dict(zip(MEASURED + REFERENCE, x + ref)))
        self.controller.slave.doStep(t, h)
        tau = self.controller.get(TORQUES)
        self.plant.set(dict(zip(TORQUES, tau)))
        self.plant.slave.doStep(t, h)
        self.trajectory.slave.doStep(t, h)
        return [t, x[0], x[1], *tau]

    def run(self, k0: int, k1: int, h: float = STEP, t0: float = 0.0) -> list[list[float]]:
        """Steps k0 .. k1-1 (t_k = t0 + k h from an integer counter); the rows, then the final
        row at t_k1 (plant x, y; no torques)."""
        rows = [self.step(t0 + k * h, h) for k in range(k0, k1)]
        rows.append([t0 + k1 * h, *self.plant.get(("x", "y"))])
        return rows

    def get_states(self) -> list[Any]:
        return [f.slave.getFMUstate() for f in self.fmus]

    def set_states(self, states: list[Any]) -> None:
        for f, s in zip(self.fmus, states):
            f.slave.setFMUstate(s)

    def free(self) -> None:
        for f in self.fmus:
            f.free()


def loaded_rapm_cosim() -> str | None:
    mod = sys.modules.get("rapm_cosim")
    return getattr(mod, "__file__", None) if mod is not None else None


def _importable(name: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(name) is not None


# ---------------------------------------------------------------------------- commands
def cmd_loop(fmu_dir: str, controller: str, params: dict, n_steps: int, csv: str) -> dict:
    """The closed loop for n_steps, written to ``csv`` (time, plant.x, plant.y,
    controller.tau_a1..3; values with repr, torques empty in the last row)."""
    before = {"rapm_cosim_importable": _importable("rapm_cosim"), "rapm_cosim_loaded": loaded_rapm_cosim()}
    loop = Loop(fmu_dir, controller, params)
    loop.initialize()
    after_init = loaded_rapm_cosim()
    rows = loop.run(0, n_steps)
    loop.free()
    with open(csv, "w", encoding="utf-8") as f:
        f.write("time,plant.x,plant.y,controller.tau_a1,controller.tau_a2,controller.tau_a3\n")
        for r in rows:
            f.write(",".join(repr(v) for v in r) + ("" if len(r) == 6 else ",,,") + "\n")
    return {**before, "rapm_cosim_loaded_after_init": after_init,
            "unzip_dirs": {f.name: f.unzip_dir for f in loop.fmus}, "rows": len(rows)}


def cmd_state(fmu_dir: str, controller: str, params: dict, save_at: int, n_steps: int) -> dict:
    """Save every FMU's state at step ``save_at``, run to ``n_steps``; restore and rerun
    (fmi2SetFMUstate); serialize at ``save_at`` and deserialize into the same instances and
    into fresh instances (instantiated and initialized with the same parameters)."""
    loop = Loop(fmu_dir, controller, params)
    loop.initialize()
    loop.run(0, save_at)
    states = loop.get_states()
    blobs = [bytes(f.slave.serializeFMUstate(s)) for f, s in zip(loop.fmus, states)]
    first = loop.run(save_at, n_steps)
    # restore the saved states and rerun
    loop.set_states(states)
    restored = loop.run(save_at, n_steps)
    # the saved states again, through serialize/deserialize, into the same instances
    loop.run(n_steps, n_steps + 17)  # move away first (on from where the FMUs are: they refuse going back)
    deser = [f.slave.deSerializeFMUstate(b) for f, b in zip(loop.fmus, blobs)]
    loop.set_states(deser)
    same_instance = loop.run(save_at, n_steps)
    reserialized = [bytes(f.slave.serializeFMUstate(s)) for f, s in zip(loop.fmus, deser)]
    for f, s in zip(loop.fmus, states):
        f.slave.freeFMUstate(s)
    for f, s in zip(loop.fmus, deser):
        f.slave.freeFMUstate(s)
    loop.free()
    fresh_rows = _resume(fmu_dir, controller, params, blobs, save_at, n_steps, "-fresh")
    return {"first": first, "restored": restored, "deserialized_same": same_instance,
            "deserialized_fresh": fresh_rows, "sizes": [len(b) for b in blobs],
            "reserialized_equal": reserialized == blobs,
            "blobs": [b.decode("utf-8") for b in blobs]}


def _resume(fmu_dir: str, controller: str, params: dict, blobs: list[bytes], save_at: int, n_steps: int,
            suffix: str) -> list[list[float]]:
    """Fresh instances (instantiated and initialized with ``params``, stepped a little), the
    serialized states deserialized into them, then run from ``save_at`` to ``n_steps``."""
    fresh = Loop(fmu_dir, controller, params, suffix=suffix)
    fresh.initialize()
    fresh.run(0, 3)  # not at the saved point
    states = [f.slave.deSerializeFMUstate(b) for f, b in zip(fresh.fmus, blobs)]
    fresh.set_states(states)
    rows = fresh.run(save_at, n_steps)
    for f, s in zip(fresh.fmus, states):
        f.slave.freeFMUstate(s)
    fresh.free()
    return rows


def cmd_resume(fmu_dir: str, controller: str, params: dict, blobs: list[str], save_at: int,
               n_steps: int) -> dict:
    """Run from serialized states (trajectory, controller, plant; as text) in fresh instances."""
    return {"rows": _resume(fmu_dir, controller, params, [b.encode("utf-8") for b in blobs], save_at, n_steps,
                            "-resumed")}


def _alone_run(fmu: str, name: str, params: dict, inputs: dict, n: int, h: float, outputs: list[str],
               init_inputs: bool = True) -> list[list[float]]:
    f = Fmu(fmu, name)
    f.start(params)
    if init_inputs and inputs:
        f.set(inputs)
    f.slave.exitInitializationMode()
    rows = []
    for k in range(n):
        if inputs:
            f.set(inputs)
        f.slave.doStep(k * h, h)
        rows.append(f.get(outputs))
    f.free()
    return rows


#: per model: (outputs recorded, two (parameters, inputs) cases that differ)
CASES: dict[str, tuple[list[str], list[tuple[dict, dict]]]] = {
    "RapmPlant": (["x", "y", "vx", "vy", "q_a1", "q_b3"], [
        ({}, {"tau_a1": 0.3, "tau_a2": -0.2, "tau_a3": 0.1}),
        ({"m_payload": 0.5, "vx0": 0.2, "fv_1": 0.02}, {"tau_a1": -0.1, "tau_a2": 0.25, "tau_a3": 0.05,
                                                      "f_ext_x": 0.4})]),
    "RoseTrajectory": (["x_d", "y_d", "vx_d", "ax_d"], [
        ({}, {}), ({"amplitude": 0.05, "omega": 2.0, "center_x": 0.31}, {})]),
    "CtcController": (["tau_a1", "tau_a2", "tau_a3", "e_x"], [
        ({}, {"x": 0.301, "y": 0.249, "x_d": 0.3, "y_d": 0.25, "vx_d": 0.1, "vy_d": 0.05}),
        ({"kp_x": 400.0, "noise_pos": 1e-5, "noise_vel": 1e-3, "noise_seed": 3},
         {"x": 0.299, "y": 0.252, "vx": 0.01, "x_d": 0.3, "y_d": 0.25, "vx_d": -0.05, "vy_d": 0.1,
          "ax_d": 0.2})]),
    "RafsmscController": (["tau_a1", "tau_a2", "tau_a3", "e_x"], [
        ({}, {"x": 0.301, "y": 0.249, "x_d": 0.3, "y_d": 0.25, "vx_d": 0.1, "vy_d": 0.05}),
        ({"noise_pos": 1e-5, "noise_vel": 1e-3, "noise_seed": 5, "m_a1": 1.5},
         {"x": 0.299, "y": 0.252, "vx": 0.01, "x_d": 0.3, "y_d": 0.25, "vx_d": -0.05, "vy_d": 0.1,
          "ay_d": -0.1})]),
}


def cmd_repeat(fmu_dir: str, models: list[str], times: int, n_steps: int) -> dict:
    """Instantiate, step ``n_steps`` and free each FMU ``times`` times (alternating the two
    cases); returns every run's outputs."""
    out: dict[str, list] = {}
    for model in models:
        outputs, cases = CASES[model]
        runs = []
        for i in range(times):
            params, inputs = cases[i % 2]
            runs.append(_alone_run(str(Path(fmu_dir) / f"{model}.fmu"), f"{model}-{i}", params, inputs,
                                   n_steps, STEP, outputs))
        out[model] = runs
    return {"runs": out, "sys_path_entries": sum(1 for p in sys.path if p.endswith("resources"))}


def cmd_two(fmu_dir: str, models: list[str], n_steps: int) -> dict:
    """Two instances of each FMU in one process, stepped interleaved with different parameters
    and inputs; then each alone (fresh instances) for comparison."""
    out = {}
    for model in models:
        outputs, cases = CASES[model]
        path = str(Path(fmu_dir) / f"{model}.fmu")
        a, b = Fmu(path, f"{model}-A"), Fmu(path, f"{model}-B")
        (pa, ia), (pb, ib) = cases
        a.start(pa)
        b.start(pb)  # interleaved initialization too
        if ia:
            a.set(ia)
        if ib:
            b.set(ib)
        a.slave.exitInitializationMode()
        b.slave.exitInitializationMode()
        rows_a, rows_b = [], []
        for k in range(n_steps):
            if ib:
                b.set(ib)
            if ia:
                a.set(ia)
            b.slave.doStep(k * STEP, STEP)
            a.slave.doStep(k * STEP, STEP)
            rows_a.append(a.get(outputs))
            rows_b.append(b.get(outputs))
        a.free()
        b.free()
        out[model] = {"together": [rows_a, rows_b],
                      "alone": [_alone_run(path, f"{model}-alone-A", pa, ia, n_steps, STEP, outputs),
                                _alone_run(path, f"{model}-alone-B", pb, ib, n_steps, STEP, outputs)]}
    return out


def cmd_reset(fmu_dir: str, controller: str, params: dict, n_steps: int) -> dict:
    """Run the loop, fmi2Reset every FMU, rerun (parameters set again after the reset, as
    FMI 2.0 requires); also what a parameter reads right after the reset."""
    loop = Loop(fmu_dir, controller, params)
    loop.initialize()
    first = loop.run(0, n_steps)
    for f in loop.fmus:
        f.slave.reset()
    probe = {}
    for f, role in zip(loop.fmus, ("trajectory", "controller", "plant")):
        start = {v.name: v.start for v in f.md.modelVariables}
        reals = {n: v for n, v in params.get(role, {}).items()
                 if f.type[n] == "Real" and float(v) != float(start[n])}
        if reals:
            name = sorted(reals)[0]
            probe[f.name] = {"name": name, "set_before_reset": reals[name],
                             "after_reset": f.slave.getReal([f.vr[name]])[0]}
    # after fmi2Reset the instance is as after fmi2Instantiate: parameters, setupExperiment, init
    for f, role in zip(loop.fmus, ("trajectory", "controller", "plant")):
        f.set(params.get(role, {}))
        f.slave.setupExperiment(startTime=0.0)
        f.slave.enterInitializationMode()
    loop._exchange_initial()
    for f in loop.fmus:
        f.slave.exitInitializationMode()
    second = loop.run(0, n_steps)
    # a reset in the middle of stepping, without setting the parameters again: defaults
    loop.run(n_steps, n_steps + 5)  # on from where the FMUs are (they refuse going back)
    for f in loop.fmus:
        f.slave.reset()
    for f in loop.fmus:
        f.slave.setupExperiment(startTime=0.0)
        f.slave.enterInitializationMode()
    loop._exchange_initial()
    for f in loop.fmus:
        f.slave.exitInitializationMode()
    defaults = loop.run(0, n_steps)
    loop.free()
    return {"first": first, "second": second, "defaults": defaults, "probe": probe}


# ---------------------------------------------------------------------------- calling sequences
def _call(fn: Any, *args: Any) -> str:
    try:
        fn(*args)
    except FMICallException as exc:
        return STATUS.get(exc.status, str(exc.status))
    except Exception as exc:
        return f"exception: {exc}"
    return "ok"


def cmd_sequences(fmu_dir: str, models: list[str]) -> dict:
    """Calls out of sequence on fresh instances; for each case the status of every call, then
    whether the instance still answers a proper sequence (and is freed without a crash)."""
    results: dict[str, dict] = {}
    for model in models:
        path = str(Path(fmu_dir) / f"{model}.fmu")
        md = read_model_description(path)
        param = next(v.name for v in md.modelVariables if v.causality == "parameter" and v.type == "Real")
        output = next(v.name for v in md.modelVariables if v.causality == "output")
        inputs = [v.name for v in md.modelVariables if v.causality == "input"]
        res: dict[str, Any] = {}
        n = 0

        def fresh() -> Fmu:
            nonlocal n
            n += 1
            f = Fmu(path, f"{model}-seq{n}")
            f.instantiate()
            return f

        good_inputs = CASES[model][1][0][1]

        def enter_exit(f: Fmu) -> list[str]:
            out = [_call(f.slave.setupExperiment, None, 0.0), _call(f.slave.enterInitializationMode)]
            if good_inputs:
                out.append(_call(f.set, good_inputs))
            return out + [_call(f.slave.exitInitializationMode)]

        def still_works(f: Fmu) -> dict:
            """After the case: can the instance still be stepped? Then free it."""
            statuses = []
            if good_inputs:
                _call(f.set, good_inputs)
            # at the FMU's time (FMUs refuse a communication point that goes back)
            statuses.append(_call(f.slave.doStep, getattr(f, "t_next", 0.0), STEP))
            value = None
            try:
                value = f.slave.getReal([f.vr[output]])[0]
            except Exception as exc:
                value = f"get failed: {exc}"
            statuses.append(_call(f.slave.terminate))
            statuses.append(_call(f.slave.freeInstance))
            return {"after": statuses, "output": value}

        def case(label: str, body: Any) -> None:
            print(f"{model}: {label}", file=sys.stderr, flush=True)
            f = fresh()
            try:
                calls = body(f)
            except Exception:
                calls = {"driver error": traceback.format_exc()}
            entry = {"calls": calls, "log": [(s, m[:300]) for s, m in f.messages()]}
            if not label.startswith("free"):
                entry.update(still_works(f))
            res[label] = entry

        case("doStep before initialization", lambda f: {"doStep": _call(f.slave.doStep, 0.0, STEP),
                                                          "init": enter_exit(f)})

        def in_init(f: Fmu) -> dict:
            out = {"setup+enter": [_call(f.slave.setupExperiment, None, 0.0),
                                   _call(f.slave.enterInitializationMode)]}
            out["doStep"] = _call(f.slave.doStep, 0.0, STEP)
            out["exit"] = _call(f.slave.exitInitializationMode)
            return out

        case("doStep in initialization mode", in_init)

        def after_terminate(f: Fmu) -> dict:
            out = {"init": enter_exit(f), "doStep": _call(f.slave.doStep, 0.0, STEP),
                   "terminate": _call(f.slave.terminate)}
            out["doStep after terminate"] = _call(f.slave.doStep, STEP, STEP)
            out["setReal input after terminate"] = (_call(f.slave.setReal, [f.vr[inputs[0]]], [0.1])
                                                    if inputs else None)
            out["getFMUstate after terminate"] = _call(f.slave.getFMUstate)
            out["terminate again"] = _call(f.slave.terminate)
            out["reset"] = _call(f.slave.reset)
            out["init after reset"] = enter_exit(f)
            return out

        case("doStep after terminate", after_terminate)

        def param_after_init(f: Fmu) -> dict:
            out = {"init": enter_exit(f)}
            before = f.slave.getReal([f.vr[param]])[0]
            out["setReal fixed parameter"] = _call(f.slave.setReal, [f.vr[param]], [before * 2 + 1.0])
            out["parameter unchanged"] = f.slave.getReal([f.vr[param]])[0] == before
            out["doStep"] = _call(f.slave.doStep, 0.0, STEP)
            f.t_next = STEP  # type: ignore[attr-defined]
            return out

        case("setReal fixed parameter after initialization", param_after_init)

        def param_in_init(f: Fmu) -> dict:
            out = {"setup+enter": [_call(f.slave.setupExperiment, None, 0.0),
                                   _call(f.slave.enterInitializationMode)]}
            before = f.slave.getReal([f.vr[param]])[0]
            out["setReal parameter in initialization"] = _call(f.slave.setReal, [f.vr[param]], [before])
            out["exit"] = _call(f.slave.exitInitializationMode)
            return out

        case("setReal parameter in initialization mode (allowed)", param_in_init)

        case("setReal on an output", lambda f: {"setReal output": _call(f.slave.setReal, [f.vr[output]], [1.0]),
                                                "init": enter_exit(f)})
        case("setInteger on a Real", lambda f: {"setInteger": _call(f.slave.setInteger, [f.vr[param]], [1]),
                                                "init": enter_exit(f)})
        case("getReal unknown value reference", lambda f: {"getReal": _call(f.slave.getReal, [987654]),
                                                           "init": enter_exit(f)})
        case("exitInitializationMode without enter",
             lambda f: {"exit": _call(f.slave.exitInitializationMode), "init": enter_exit(f)})
        case("enterInitializationMode twice",
             lambda f: {"setup+enter": [_call(f.slave.setupExperiment, None, 0.0),
                                        _call(f.slave.enterInitializationMode)],
                        "enter again": _call(f.slave.enterInitializationMode),
                        "exit": _call(f.slave.exitInitializationMode)})
        case("exitInitializationMode twice", lambda f: {"init": enter_exit(f),
                                                        "exit again": _call(f.slave.exitInitializationMode)})
        case("setupExperiment after initialization",
             lambda f: {"init": enter_exit(f), "setupExperiment": _call(f.slave.setupExperiment, None, 1.0)})
        case("terminate before initialization", lambda f: {"terminate": _call(f.slave.terminate),
                                                           "doStep": _call(f.slave.doStep, 0.0, STEP)})

        def state_weird(f: Fmu) -> dict:
            out: dict[str, Any] = {}
            s0 = f.slave.getFMUstate()  # right after instantiation
            out["getFMUstate after instantiate"] = "ok"
            out["serialize it"] = len(bytes(f.slave.serializeFMUstate(s0)))
            out["init"] = enter_exit(f)
            out["doStep"] = _call(f.slave.doStep, 0.0, STEP)
            out["setFMUstate (instantiated state) while stepping"] = _call(f.slave.setFMUstate, s0)
            out["doStep after restoring an instantiated state"] = _call(f.slave.doStep, STEP, STEP)
            out["init again"] = enter_exit(f)
            garbage = f.slave.deSerializeFMUstate(b"not a state")
            out["deSerialize garbage"] = "ok"
            out["setFMUstate garbage"] = _call(f.slave.setFMUstate, garbage)
            out["doStep after refused state"] = _call(f.slave.doStep, 0.0, STEP)
            f.t_next = STEP  # type: ignore[attr-defined]  # the FMU's time after that step
            f.slave.freeFMUstate(s0)
            f.slave.freeFMUstate(garbage)
            return out

        case("FMU state in odd modes", state_weird)

        def state_in_init(f: Fmu) -> dict:
            out: dict[str, Any] = {"setup+enter": [_call(f.slave.setupExperiment, None, 0.0),
                                                   _call(f.slave.enterInitializationMode)]}
            s1 = f.slave.getFMUstate()
            out["getFMUstate in initialization mode"] = "ok"
            if good_inputs:
                f.set(good_inputs)
            out["exit"] = _call(f.slave.exitInitializationMode)
            out["doStep"] = _call(f.slave.doStep, 0.0, STEP)
            out["setFMUstate (initialization state)"] = _call(f.slave.setFMUstate, s1)
            out["doStep in the restored initialization mode"] = _call(f.slave.doStep, 0.0, STEP)
            if good_inputs:
                f.set(good_inputs)
            out["exit again"] = _call(f.slave.exitInitializationMode)
            out["doStep again"] = _call(f.slave.doStep, 0.0, STEP)
            f.t_next = STEP  # type: ignore[attr-defined]  # the FMU's time after that step
            f.slave.freeFMUstate(s1)
            return out

        case("FMU state in initialization mode", state_in_init)

        def foreign_state(f: Fmu) -> dict:
            other_model = "RoseTrajectory" if model != "RoseTrajectory" else "RapmPlant"
            g = Fmu(str(Path(fmu_dir) / f"{other_model}.fmu"), f"{model}-other")
            g.instantiate()
            blob = bytes(g.slave.serializeFMUstate(g.slave.getFMUstate()))
            g.slave.freeInstance()
            st = f.slave.deSerializeFMUstate(blob)
            out = {"init": enter_exit(f), "setFMUstate of another model": _call(f.slave.setFMUstate, st)}
            f.slave.freeFMUstate(st)
            return out

        case("FMU state of another model", foreign_state)

        def free_early(f: Fmu) -> dict:
            return {"freeInstance right after instantiate": _call(f.slave.freeInstance)}

        case("free right after instantiate", free_early)

        def free_in_init(f: Fmu) -> dict:
            return {"setup+enter": [_call(f.slave.setupExperiment, None, 0.0),
                                    _call(f.slave.enterInitializationMode)],
                    "freeInstance in initialization mode": _call(f.slave.freeInstance)}

        case("free in initialization mode", free_in_init)

        def free_after_fatal(f: Fmu) -> dict:
            return {"exit": _call(f.slave.exitInitializationMode), "free": _call(f.slave.freeInstance)}

        case("free after a refused call", free_after_fatal)
        results[model] = res
    return {"results": results}


def cmd_versions(fmus: list[dict], allow_mixed: bool, together: bool = True) -> dict:
    """Instantiate and step FMUs one after the other in this process (``fmus``: dicts with
    path, name, inputs, outputs, n_steps); report which rapm_cosim each one ran. ``together``:
    every instance stays alive until the last one has run (they share their modules), else
    each is freed before the next one is instantiated."""
    if allow_mixed:
        os.environ["RAPM_COSIM_ALLOW_MIXED_VERSIONS"] = "1"
    out = {"rapm_cosim_importable": _importable("rapm_cosim"), "runs": []}
    alive: list[Fmu] = []
    for spec in fmus:
        f = Fmu(spec["path"], spec["name"])
        entry: dict[str, Any] = {"name": spec["name"], "unzip_dir": f.unzip_dir, "version": f.md.version}
        entry["instantiate"] = _call(f.instantiate)
        if entry["instantiate"] == "ok":
            f.slave.setupExperiment(startTime=0.0)
            f.slave.enterInitializationMode()
            f.set(spec.get("inputs", {}))
            f.slave.exitInitializationMode()
            for k in range(spec.get("n_steps", 10)):
                f.slave.doStep(k * STEP, STEP)
            entry["outputs"] = f.get(spec["outputs"])
            mod = sys.modules["rapm_cosim"]
            entry["rapm_cosim_file"] = mod.__file__
            entry["rapm_cosim_version"] = mod.__version__
            entry["marker"] = getattr(mod, "MARKER", None)
            if together:
                alive.append(f)
            else:
                f.free()
        entry["log"] = [(s, m[:2000]) for s, m in f.messages()]
        out["runs"].append(entry)
    for f in alive:
        f.free()
    return out


def main(argv: list[str]) -> int:
    command, args_file, out_file = argv[1:4]
    args = json.loads(Path(args_file).read_text(encoding="utf-8"))
    result = globals()[f"cmd_{command}"](**args)
    Path(out_file).write_text(json.dumps(result), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
