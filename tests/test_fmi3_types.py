"""The whole FMI 3.0 type set through the master: Native3Types (tests/fixtures/native3_types,
hand-written C, an FMU "from another tool") has, for Float32, Int8 to UInt64, Boolean, String,
Binary and a 2 x 3 Float64 array, an input X_in and an output X_out computed from it (+ 1 in the
type's arithmetic, g32 X for Float32, negation, "!" appended, bytes reversed, 2 a + 3 i + j).
Each is connected, set (bindings), recorded and written to the CSV; the values are checked
against the C arithmetic and ``fmpy.simulate_fmu``.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from fmi3_helpers import FIXTURES, build_fmi3_fixture

from rapm_cosim.master import (
    Component,
    Connection,
    RunOptions,
    SystemDescription,
    SystemValidationError,
    run,
)

H = 0.1
PAIRS = ("f32", "i8", "u8", "i16", "u16", "i32", "u32", "i64", "u64", "b", "s", "bin", "a")
ARRAY = [f"a_out[{i}][{j}]" for i in (1, 2) for j in (1, 2, 3)]
pytestmark = pytest.mark.filterwarnings("ignore::rapm_cosim.master.CosimWarning")


@pytest.fixture(scope="module")
def types3_fmu(tmp_path_factory) -> Path:
    """Native3Types compiled (tests/fmi3_helpers.py)."""
    return build_fmi3_fixture(tmp_path_factory.mktemp("types3"), FIXTURES / "native3_types")


def _out(start: dict[str, object], g32: float = 2.0, off64: int = 1) -> dict[str, object]:
    """Native3Types' outputs for the inputs ``start`` (the C arithmetic, in Python)."""
    a = np.asarray(start["a"], dtype=float).reshape(2, 3)

    def signed(x: int, bits: int) -> int:  # two's complement wrap, as C's arithmetic does
        return (x + 2 ** (bits - 1)) % 2**bits - 2 ** (bits - 1)

    return {"f32": float(np.float32(g32) * np.float32(start["f32"])), "i8": signed(start["i8"] + 1, 8),
            "u8": (start["u8"] + 1) % 2**8, "i16": signed(start["i16"] + 1, 16), "u16": (start["u16"] + 1) % 2**16,
            "i32": signed(start["i32"] + 1, 32), "u32": (start["u32"] + 1) % 2**32,
            "i64": signed(start["i64"] + off64, 64), "u64": (start["u64"] + 1) % 2**64, "b": not start["b"], "s": f"{start['s']}!",
            "bin": bytes.fromhex(start["bin"])[::-1].hex(),
            "a": [2 * a[i, j] + 3 * i + j for i in range(2) for j in range(3)]}


START = {"f32": 1.5, "i8": -3, "u8": 254, "i16": -300, "u16": 65000, "i32": -70000, "u32": 4000000000,
         "i64": 2**53 + 1, "u64": 2**64 - 2, "b": False, "s": "abc", "bin": "0102ff", "a": [1, 2, 3, 4, 5, 6]}


def _check(r, name: str, expected: dict[str, object], rows: slice) -> None:
    for p in PAIRS:
        if p == "a":
            for col, value in zip(ARRAY, expected["a"], strict=True):  # type: ignore[arg-type]
                assert list(r[f"{name}.{col}"][rows]) == [value] * len(r.time[rows]), col
        else:
            got = list(r[f"{name}.{p}_out"][rows])
            want = expected[p]
            assert got == [float(want) if p == "b" else want] * len(got), (p, got, want)


def test_every_type_is_recorded_and_matches_fmpy(types3_fmu: Path, tmp_path: Path) -> None:
    path = tmp_path / "alone.csv"
    r = run(SystemDescription("alone", (Component("t", str(types3_fmu)),)), RunOptions(step_size=H, stop_time=0.3),
            csv_path=path)
    expected = _out(START)
    # discrete outputs with direct feedthrough: row t_k holds the value after the step from t_k (Gauss-Seidel)
    _check(r, "t", expected, slice(0, -1))
    assert r["t.i64_out"][0] == 2**53 + 2  # exact, where a double would round to 2^53 + 2 only by luck
    assert r["t.u64_out"][0] == 2**64 - 1
    from fmpy import simulate_fmu

    ref = simulate_fmu(str(types3_fmu), stop_time=0.3, output_interval=H)
    for p in PAIRS:
        if p in ("s", "bin"):
            continue  # fmpy records neither String nor Binary
        if p == "a":
            assert [r[f"t.{c}"][0] for c in ARRAY] == list(ref["a_out"][0].ravel())
        else:
            assert r[f"t.{p}_out"][0] == ref[f"{p}_out"][0], p
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    header = rows[0]
    assert header[-7:-1] == [f"t.{c}" for c in ARRAY]
    first = dict(zip(header, rows[1], strict=True))
    assert first["t.i64_out"] == str(2**53 + 2) and first["t.u64_out"] == str(2**64 - 1)
    assert first["t.bin_out"] == "ff0201" and first["t.s_out"] == "abc!" and first["t.f32_out"] == "3.0"
    assert first["t.u32_out"] == "4000000001" and first["t.b_out"] == "1"


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_every_type_connects_and_binds(types3_fmu: Path, algorithm: str) -> None:
    """a's outputs feed b's inputs, type by type and the array element by element; bindings
    set a's inputs and its Float32 and Int64 parameters."""
    fmu = str(types3_fmu)
    system = SystemDescription("chain", (Component("a", fmu), Component("b", fmu)),
                               tuple(Connection("a", f"{p}_out", "b", f"{p}_in") for p in PAIRS))
    given = {**START, "i8": 127, "u64": 2**64 - 1, "b": True, "s": "x,y", "bin": "abcd", "i64": -(2**62),
             "a": [0.5, -1, 2, 0, 1e300, -3]}
    params = {f"a.{p}_in": (" ".join(map(repr, v)) if p == "a" else v) for p, v in given.items()}
    r = run(system, RunOptions(step_size=H, stop_time=0.3, algorithm=algorithm,
                               parameters={**params, "a.g32": 0.5, "a.off64": 2**62 + 7}))
    first = _out(given, g32=0.5, off64=2**62 + 7)
    second = _out({**first, "a": first["a"]})
    rows = slice(0, -1) if algorithm == "gauss-seidel" else slice(1, None)
    _check(r, "a", first, rows)
    _check(r, "b", second, rows)
    assert r["a.i8_out"][0] == -128 and r["b.i8_out"][0] == -127  # 127 + 1 wraps in the FMU's Int8


def test_bindings_out_of_range_or_of_the_wrong_size_are_refused(types3_fmu: Path) -> None:
    system = SystemDescription("t", (Component("t", str(types3_fmu)),))
    with pytest.raises(SystemValidationError) as refused:
        run(system, RunOptions(step_size=H, stop_time=0.3, parameters={
            "t.i8_in": 128, "t.u64_in": -1, "t.a_in": "1 2 3", "t.bin_in": "abc", "t.f32_in": 1e39}))
    text = str(refused.value)
    assert "t.i8_in: 128 is not a valid Int8 value (out of range: Int8 is from -128 to 127)" in text
    assert "t.u64_in: -1 is not a valid UInt64 value" in text
    assert "a_in is an array of 6 values (dimensions [2, 3]); 3 given" in text
    assert "'abc' is not hexadecimal text" in text and "a Float32 is at most" in text
    with pytest.raises(SystemValidationError, match="a_in is an array .dimensions .2, 3..: give every element"):
        run(system, RunOptions(step_size=H, stop_time=0.3, parameters={"t.a_in": 2.0}))


def test_a_type_or_shape_mismatch_is_refused(types3_fmu: Path) -> None:
    fmu = str(types3_fmu)
    system = SystemDescription("bad", (Component("a", fmu), Component("b", fmu)),
                               (Connection("a", "i8_out", "b", "u8_in"), Connection("a", "a_out", "b", "f32_in")))
    with pytest.raises(SystemValidationError) as refused:
        run(system, RunOptions(step_size=H, stop_time=0.3))
    text = str(refused.value)
    assert "a.i8_out is Int8 but b.u8_in is UInt8" in text
    assert "a.a_out has the shape [2, 3] but b.f32_in []" in text
