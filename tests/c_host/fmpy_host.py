"""The sequence of ``fmu_host.c`` driven through fmpy (``fmpy.fmi2.FMU2Slave``, the FMU in this
Python process), writing the same output format; an FMI 3.0 FMU (the sequence of ``fmu_host3.c``)
through ``fmpy.fmi3.FMU3Slave``. Usage::

    python fmpy_host.py UNZIPDIR SPEC OUT

Run as a subprocess by tests/test_c_host.py, so that a crash fails a test, not pytest.
"""

from __future__ import annotations

import sys
from pathlib import Path

from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave


def main(unzipdir: str, spec_path: str, out_path: str) -> int:
    words = Path(spec_path).read_text().split()
    it = iter(words)
    spec: dict[str, int | float] = {}
    for key in ("instances", "free", "threads", "state", "steps", "step"):
        assert next(it) == key
        spec[key] = float(next(it)) if key == "step" else int(next(it))
    assert next(it) == "inputs"
    vr_in = [int(next(it)) for _ in range(int(next(it)))]
    assert next(it) == "outputs"
    vr_out = [int(next(it)) for _ in range(int(next(it)))]
    steps, h = int(spec["steps"]), float(spec["step"])
    rows = [[float(next(it)) for _ in vr_in] for _ in range(steps)]
    md = read_model_description(unzipdir)
    fmi3 = md.fmiVersion == "3.0"
    if fmi3:
        from fmpy.fmi3 import FMU3Slave as Slave
    else:
        Slave = FMU2Slave
    lines = []
    slaves = []
    for i in range(int(spec["instances"])):
        s = Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=f"inst{i}")
        s.instantiate()
        if fmi3:
            s.enterInitializationMode(startTime=0.0)
        else:
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
        s.exitInitializationMode()
        slaves.append(s)
    # the calls that differ between the two versions only in their names
    get_state, set_state, free_state, serialize, deserialize, set_real, get_real = (
        ("getFMUState", "setFMUState", "freeFMUState", "serializeFMUState", "deserializeFMUState", "setFloat64",
         "getFloat64") if fmi3 else
        ("getFMUstate", "setFMUstate", "freeFMUstate", "serializeFMUstate", "deSerializeFMUstate", "setReal",
         "getReal"))
    for i, s in enumerate(slaves):
        for k in range(steps):
            if spec["state"] and k == steps // 2:
                st = getattr(s, get_state)()
                back = getattr(s, deserialize)(getattr(s, serialize)(st))
                getattr(s, set_state)(back)
                getattr(s, free_state)(back)
                getattr(s, free_state)(st)
            if vr_in:
                getattr(s, set_real)(vr_in, rows[k])
            y = getattr(s, get_real)(vr_out)
            lines.append(f"{i} {k} " + " ".join(f"{v:.17g}" for v in y))
            s.doStep(k * h, h)
    Path(out_path).write_text("\n".join(lines) + "\n")
    for s in slaves:
        s.terminate()
        if spec["free"]:
            s.freeInstance()
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:4]))
