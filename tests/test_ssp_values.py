"""The master's SSP values: the one coercion, the one type inference, ``.ssv`` read and write.

No FMU is built: these are the functions of :mod:`rapm_cosim.master.ssp.values`, the
``.ssv`` reader (bounded: regular files only, ``max_xml_bytes``) and the atomic writer.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rapm_cosim.common.errors import LimitError, RapmError
from rapm_cosim.master.errors import SspError
from rapm_cosim.master.ssp import (
    SSV,
    Parameter,
    ParameterBinding,
    ValueCoercionError,
    coerce_value,
    read_parameter_values,
    ssp_type,
    write_parameter_values,
)

# ------------------------------------------------------------------------------ coercion


@pytest.mark.parametrize(
    ("value", "vtype", "expected"),
    [
        (1.5, "Real", 1.5),
        (2, "Real", 2.0),
        ("1", "Real", 1.0),
        (" -2.5e-3 ", "Real", -2.5e-3),
        ("inf", "Real", math.inf),
        (np.float64(0.1), "Real", 0.1),
        (3, "Integer", 3),
        (4.0, "Integer", 4),
        ("1", "Integer", 1),
        (" -7 ", "Integer", -7),
        (np.int64(5), "Integer", 5),
        (2, "Enumeration", 2),
        ("3", "Enumeration", 3),
        (True, "Boolean", True),
        (0, "Boolean", False),
        (1, "Boolean", True),
        ("true", "Boolean", True),
        (" TRUE ", "Boolean", True),
        ("1", "Boolean", True),
        ("false", "Boolean", False),
        ("0", "Boolean", False),
        ("x<y", "String", "x<y"),
        ("1", "String", "1"),
    ],
)
def test_coerce_value_accepts(value: object, vtype: str, expected: object) -> None:
    got = coerce_value(value, vtype)
    assert got == expected
    assert type(got) is type(expected)


@pytest.mark.parametrize(
    ("value", "vtype", "reason"),
    [
        (True, "Real", "a Boolean is not a Real"),
        ("abc", "Real", "could not convert string to float"),
        (None, "Real", "must be a string or a real number"),
        (False, "Integer", "a Boolean is not an Integer"),
        (2.5, "Integer", "2.5 is not an integer"),
        (math.nan, "Integer", "nan is not an integer"),
        ("2.0", "Integer", "invalid literal for int()"),
        ("Fast", "Enumeration", "invalid literal for int()"),
        (2, "Boolean", "2 is not a Boolean"),
        (1.0, "Boolean", "1.0 is not a Boolean"),
        ("maybe", "Boolean", "'maybe' is not a Boolean"),
        ("yes", "Boolean", "'yes' is not a Boolean"),
        (1, "String", "1 is not a String"),
        (1.0, "Binary", "type Binary is not supported"),
    ],
)
def test_coerce_value_refuses_naming_the_value_and_the_type(value: object, vtype: str, reason: str) -> None:
    with pytest.raises(ValueCoercionError) as info:
        coerce_value(value, vtype)
    err = info.value
    assert isinstance(err, ValueError) and isinstance(err, RapmError)
    assert err.value is value and err.type == vtype
    assert reason in err.reason
    assert str(err).startswith(f"{value!r} is not a valid {vtype} value (")


# ------------------------------------------------------------------------------ inference


@pytest.mark.parametrize(
    ("value", "expected"),
    [(True, "Boolean"), (False, "Boolean"), (0, "Integer"), (np.int32(3), "Integer"),
     (1.0, "Real"), (np.float64(2.5), "Real"), (math.inf, "Real"), ("x", "String")],
)
def test_ssp_type(value: object, expected: str) -> None:
    assert ssp_type(value) == expected


@pytest.mark.parametrize("value", [None, [1.0], 1j, b"1"])
def test_ssp_type_refuses_values_without_an_ssp_type(value: object) -> None:
    with pytest.raises(ValueCoercionError, match="has no SSP type"):
        ssp_type(value)


def test_binding_from_values_infers_and_coerces() -> None:
    binding = ParameterBinding.from_values(
        {"k": np.float64(0.5), "n": np.int64(2), "on": True, "label": "a", "g": 3.0}, prefix="c.", name="set"
    )
    assert binding.parameters == (Parameter("k", "Real", 0.5), Parameter("n", "Integer", 2),
                                  Parameter("on", "Boolean", True), Parameter("label", "String", "a"),
                                  Parameter("g", "Real", 3.0))
    assert [type(p.value) for p in binding.parameters] == [float, int, bool, str, float]
    assert (binding.prefix, binding.name, binding.source) == ("c.", "set", None)


# ------------------------------------------------------------------------------ .ssv files


def test_ssv_round_trip(tmp_path: Path) -> None:
    values = {"controller.kp_x": 1234.5, "controller.tiny": 1e-17, "controller.third": 1 / 3,
              "controller.n": 3, "controller.neg": -1, "controller.on": True, "controller.off": False,
              "controller.label": "x<y & \"z\"", "controller.np": np.float64(0.1)}
    path = write_parameter_values(values, tmp_path / "p.ssv", name="tuned")
    assert path == tmp_path / "p.ssv"
    back = read_parameter_values(path)
    assert back == {k: (float(v) if isinstance(v, np.floating) else v) for k, v in values.items()}
    assert list(back) == list(values)  # the order given
    assert [type(v) for v in back.values()] == [float, float, float, int, int, bool, bool, str, float]
    text = path.read_text(encoding="utf-8")
    assert text.startswith("<?xml version='1.0' encoding='UTF-8'?>\n<ssv:ParameterSet")
    assert f'xmlns:ssv="{SSV}"' in text and 'name="tuned"' in text
    assert '<ssv:Real value="0.3333333333333333" />' in text
    assert [p.name for p in tmp_path.iterdir()] == ["p.ssv"]  # no temporary file left


def test_ssv_write_is_atomic(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import rapm_cosim.common.atomic as atomic

    target = tmp_path / "p.ssv"
    target.write_text("previous")

    def failing_replace(src: str, dst: str) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(atomic.os, "replace", failing_replace)
    with pytest.raises(OSError, match="disk full"):
        write_parameter_values({"a.b": 1.0}, target)
    assert target.read_text() == "previous"
    assert [p.name for p in tmp_path.iterdir()] == ["p.ssv"]


def test_ssv_write_refuses_a_value_without_an_ssp_type(tmp_path: Path) -> None:
    with pytest.raises(ValueCoercionError, match="None"):
        write_parameter_values({"a.b": None}, tmp_path / "p.ssv")
    assert not (tmp_path / "p.ssv").exists()


def test_ssv_read_keeps_each_files_type(tmp_path: Path) -> None:
    path = tmp_path / "p.ssv"
    path.write_text(
        f'<ssv:ParameterSet xmlns:ssv="{SSV}" version="1.0" name="n"><ssv:Parameters>'
        '<ssv:Parameter name="r"><ssv:Real value=" 2 "/></ssv:Parameter>'
        '<ssv:Parameter name="i"><ssv:Integer value="-4"/></ssv:Parameter>'
        '<ssv:Parameter name="b"><ssv:Boolean value="1"/></ssv:Parameter>'
        '<ssv:Parameter name="s"><ssv:String value="3"/></ssv:Parameter>'
        '<ssv:Parameter name="e"><ssv:Enumeration value="Fast"/></ssv:Parameter>'
        "</ssv:Parameters></ssv:ParameterSet>"
    )
    assert read_parameter_values(path) == {"r": 2.0, "i": -4, "b": True, "s": "3", "e": "Fast"}


@pytest.mark.parametrize(
    ("text", "element", "reason"),
    [
        ("<ssv:ParameterSet", "XML", "is not well-formed"),
        ("", "XML", "is not well-formed"),
        ('<ParameterSet version="1.0"/>', "<ParameterSet>", "expected ssv:ParameterSet"),
        ('<S><ssv:Parameter name="a"><ssv:Real value="abc"/></ssv:Parameter></S>',
         '<ssv:Parameter name="a">', "value 'abc' is not a valid Real"),
        ('<S><ssv:Parameter name="a"><ssv:Integer value="1.5"/></ssv:Parameter></S>',
         '<ssv:Parameter name="a">', "value '1.5' is not a valid Integer"),
        ('<S><ssv:Parameter name="a"><ssv:Boolean value="maybe"/></ssv:Parameter></S>',
         '<ssv:Parameter name="a">', "value 'maybe' is not a valid Boolean"),
        ('<S><ssv:Parameter name="a"/></S>', '<ssv:Parameter name="a">', "exactly one typed value"),
        ('<S><ssv:Parameter name="a"><ssv:Real/></ssv:Parameter></S>', '<ssv:Parameter name="a">',
         "has no 'value' attribute"),
        ('<S><ssv:Parameter><ssv:Real value="1"/></ssv:Parameter></S>', "<ssv:Parameter>",
         "'name' is missing"),
        ('<S><ssv:Parameter name="a"><ssv:Binary value="00"/></ssv:Parameter></S>',
         '<ssv:Parameter name="a">', "type ssv:Binary is not supported"),
    ],
)
def test_malformed_ssv_is_an_ssp_error_naming_the_file(tmp_path: Path, text: str, element: str,
                                                        reason: str) -> None:
    text = text.replace("<S>", f'<ssv:ParameterSet xmlns:ssv="{SSV}" version="1.0"><ssv:Parameters>')
    text = text.replace("</S>", "</ssv:Parameters></ssv:ParameterSet>")
    path = tmp_path / "bad.ssv"
    path.write_text(text)
    with pytest.raises(SspError) as info:
        read_parameter_values(path)
    assert info.value.file == str(path)
    assert info.value.element == element
    assert reason in info.value.reason
    assert str(info.value).startswith(f"{path}: ")


def test_missing_ssv_is_an_ssp_error_naming_the_file(tmp_path: Path) -> None:
    with pytest.raises(SspError, match=r"nope\.ssv: file: cannot be read: No such file"):
        read_parameter_values(tmp_path / "nope.ssv")


def test_oversize_ssv_is_refused_before_it_is_parsed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = write_parameter_values({f"c.p{i}": float(i) for i in range(100)}, tmp_path / "big.ssv")
    monkeypatch.setenv("RAPM_COSIM_MAX_XML_BYTES", "1000")
    with pytest.raises(LimitError, match=r"big\.ssv.*exceeds the limit max_xml_bytes = 1000"):
        read_parameter_values(path)


@pytest.mark.parametrize("kind", ["directory", "fifo", "device"])
def test_non_regular_ssv_is_refused(tmp_path: Path, kind: str) -> None:
    if kind == "directory":
        path = tmp_path / "dir.ssv"
        path.mkdir()
    elif kind == "fifo":
        path = tmp_path / "fifo.ssv"
        os.mkfifo(path)
    else:
        path = Path("/dev/zero")
    with pytest.raises(LimitError, match="only regular files are read") as info:
        read_parameter_values(path)
    assert info.value.limit == "regular_file"
    assert str(path) in str(info.value)


# ------------------------------------------------------------------------------ --parameter-set


def test_cli_parameter_set_is_read_through_the_bounded_reader(tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    from rapm_cosim.app.cli import main

    bad = tmp_path / "bad.ssv"
    bad.write_text("<ssv:ParameterSet")
    for command in (["run", "rose-ctc", "--out", str(tmp_path / "out")], ["export", "rose-ctc", "--out",
                                                                            str(tmp_path / "s.ssp")]):
        assert main([*command, "--parameter-set", str(bad)]) == 2
        assert f"error: {bad}: XML: is not well-formed" in capsys.readouterr().err
        assert main([*command, "--parameter-set", "/dev/zero"]) == 2
        assert "only regular files are read" in capsys.readouterr().err
    assert not (tmp_path / "out").exists() and not (tmp_path / "s.ssp").exists()


# ------------------------------------------------------------------------------ issue 17
@pytest.mark.parametrize(("value", "vtype"), [
    ("1_0", "Real"), ("1_000.5", "Real"), ("1_0", "Integer"), (" 2_147 ", "Integer"),
])
def test_underscores_python_accepts_in_numbers_are_refused(value: str, vtype: str) -> None:
    with pytest.raises(ValueCoercionError, match="'_' is not allowed"):
        coerce_value(value, vtype)


@pytest.mark.parametrize("value", [2**31, -(2**31) - 1, 4294967301, 2**70, str(2**70), "4294967301", 2.0**40])
def test_integers_outside_32_bits_are_refused_not_wrapped(value: object) -> None:
    with pytest.raises(ValueCoercionError, match="out of range: an FMI Integer is 32 bits"):
        coerce_value(value, "Integer")


def test_the_32_bit_bounds_themselves_are_integers() -> None:
    assert coerce_value(str(2**31 - 1), "Integer") == 2**31 - 1
    assert coerce_value(-(2**31), "Integer") == -(2**31)
    assert coerce_value("10", "Real") == 10.0


def test_a_signal_interrupts_the_parsing_of_a_large_xml_file_promptly(tmp_path: Path,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """XML is parsed in chunks, so a signal's handler runs during a long parse (SIGTERM on a
    400 MB parameter set must not wait until it is parsed). The kernel delivers SIGALRM 0.2 s
    into the reading of a parameter set that takes seconds to parse; the handler must run while
    the parser has data still to take (no wall-clock bound, which a loaded machine would break)."""
    import signal
    import time
    import xml.etree.ElementTree as ET

    import rapm_cosim

    class Stop(Exception):
        pass

    parsers: list[Any] = []

    class WatchedParser(ET.XMLParser):
        """The standard parser, counting what it was fed and whether the document was closed."""

        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            self.fed, self.closed = 0, False
            parsers.append(self)

        def feed(self, data: Any) -> None:
            self.fed += len(data)  # counted first: a signal is taken when the feed returns
            super().feed(data)

        def close(self) -> Any:
            self.closed = True
            return super().close()

    row = b'<ssv:Parameter name="plant.m_a1"><ssv:Real value="0.4"/></ssv:Parameter>\n'
    data = (b'<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">'
            + row * 600_000 + b"</ssv:ParameterSet>")
    big = tmp_path / "big.ssv"
    big.write_bytes(data)
    monkeypatch.setenv("RAPM_COSIM_MAX_XML_BYTES", str(2 * len(data)))
    monkeypatch.setattr(ET, "XMLParser", WatchedParser)
    package = Path(rapm_cosim.__file__).parent
    when: dict[str, object] = {}

    def handler(signum: int, frame: Any) -> None:
        ours = frame.f_code is WatchedParser.feed.__code__ or Path(frame.f_code.co_filename).is_relative_to(package)
        if not parsers or not ours:
            # the file still being read, or elsewhere, e.g. in a weakref callback that the parse's
            # garbage runs (an exception raised there is only printed, "Exception ignored in ..."):
            # ask again a millisecond later
            signal.setitimer(signal.ITIMER_REAL, 0.001)
            return
        when.update(parsers=len(parsers), fed=parsers[-1].fed if parsers else None,
                    closed=parsers[-1].closed if parsers else None)
        raise Stop

    old = signal.signal(signal.SIGALRM, handler)
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.2)
        with pytest.raises(Stop):
            read_parameter_values(big)
            time.sleep(10)  # pragma: no cover  (read before the signal: the handler runs here)
        # the handler ran between two chunks of the parse with data still to feed, not after it
        assert when["parsers"] == 1 and when["closed"] is False, when
        assert isinstance(when["fed"], int) and 0 < when["fed"] < len(data), when
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
