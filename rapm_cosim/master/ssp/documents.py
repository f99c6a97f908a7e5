"""XML documents of SSP 1.0 and the report of their problems: a file read through the bounded
reader (:func:`~rapm_cosim.common.reading.read_bounded`), parsed in chunks (a signal's
handler runs between them), with the SSP prefixes declared where a document uses them
undeclared; the element helpers every part of the reader uses; and :class:`SspProblems`,
every problem found in one report.
"""

from __future__ import annotations

import re
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

from rapm_cosim.common.reading import read_bounded
from rapm_cosim.master.errors import CosimWarning, SspError
from rapm_cosim.master.ssp.model import OSP, SSB, SSC, SSD, SSM, SSV

__all__ = ["SspProblems", "raise_problems"]


_PREFIX = {SSD: "ssd", SSC: "ssc", SSV: "ssv", SSM: "ssm", SSB: "ssb", OSP: "osp"}


class SspProblems(SspError):
    """Every problem of a system description that cannot be read (``problems``, each an
    :class:`SspError` naming its file and element), in one report."""

    def __init__(self, file: str, problems: list[SspError]) -> None:
        self.problems = list(problems)
        lines = "\n".join(f"  {i}. {p}" for i, p in enumerate(self.problems, 1))
        super().__init__(file, "the system description", f"{len(self.problems)} problems:\n{lines}")


class _Report:
    """The problems found while reading, raised together by :meth:`check`."""

    def __init__(self, file: str) -> None:
        self.file = file
        self.problems: list[SspError] = []

    def add(self, problem: SspError) -> None:
        self.problems.append(problem)

    def check(self) -> None:
        raise_problems(self.file, self.problems)


def raise_problems(file: str, problems: list[SspError]) -> None:
    """Raise ``problems`` (one :class:`SspError`, or :class:`SspProblems` for several), if any."""
    if len(problems) == 1:
        raise problems[0]
    if problems:
        raise SspProblems(file, problems)


def _read_file(path: Path, what: str) -> bytes:
    """The bytes of ``path`` through the bounded reader (:class:`SspError` if unreadable)."""
    try:
        return read_bounded(path, what=what)
    except OSError as exc:
        raise SspError(str(path), "file", f"cannot be read: {exc.strerror or exc}") from exc


#: bytes of XML parsed between two chances for a signal's handler to run
_PARSE_CHUNK = 1 << 20


def _xml(data: bytes, file: str, retried: bool = False) -> ET.Element:
    """The root element of ``data`` (:class:`SspError` naming ``file`` if not well-formed).

    A document that uses the SSP prefixes (``ssd``, ``ssc``, ``ssv``, ``ssm``, ``ssb``)
    without declaring them (Ecos's quarter_truck ``.ssv`` files) is read as if its root
    declared them, with a :class:`~rapm_cosim.master.errors.CosimWarning` naming the file."""
    # fed in chunks: a signal's handler runs between them (a large file parses for seconds
    # inside expat, where Python cannot raise the KeyboardInterrupt or Interrupted)
    parser = ET.XMLParser()
    try:
        view = memoryview(data)
        for start in range(0, len(view), _PARSE_CHUNK):
            parser.feed(view[start:start + _PARSE_CHUNK])
        return parser.close()
    except ET.ParseError as exc:
        declared = None if retried or "unbound prefix" not in str(exc) else _declare_prefixes(data)
        if declared is not None:
            try:
                root = _xml(declared, file, retried=True)
            except SspError:
                pass
            else:
                warnings.warn(f"{file}: uses the SSP namespace prefixes without declaring them: read with the "
                              "SSP 1.0 namespaces", CosimWarning, stacklevel=2)
                return root
        raise SspError(file, "XML", f"is not well-formed: {exc}") from None


#: the root element's start tag (after the XML declaration, comments and a doctype)
_ROOT_TAG = re.compile(rb"<(?![?!])([^\s/>]+)([^>]*)>")


def _declare_prefixes(data: bytes) -> bytes | None:
    """``data`` with the SSP prefixes it does not declare declared on its root element, or None."""
    m = _ROOT_TAG.search(data)
    if m is None:
        return None
    missing = [f' xmlns:{prefix}="{ns}"'.encode() for ns, prefix in _PREFIX.items()
               if prefix != "osp" and f"xmlns:{prefix}=".encode() not in m.group(2)]
    if not missing:
        return None
    return data[:m.end(1)] + b"".join(missing) + data[m.end(1):]


def _parameter_set_document(data: bytes, file: str) -> ET.Element:
    """The ``ssv:ParameterSet`` root element of the ``.ssv`` document ``data``."""
    return _check_parameter_set(_xml(data, file), file)


def _check_parameter_set(set_el: ET.Element, file: str) -> ET.Element:
    if set_el.tag != _qn(SSV, "ParameterSet"):
        raise SspError(
            file, f"<{_short(set_el.tag)}>", f"expected ssv:ParameterSet (namespace {SSV})"
        )
    return set_el


def _qn(ns: str, tag: str) -> str:
    return f"{{{ns}}}{tag}"


def _short(tag: str) -> str:
    if tag.startswith("{"):
        ns, local = tag[1:].split("}", 1)
        prefix = _PREFIX.get(ns)
        return f"{prefix}:{local}" if prefix else local
    return tag


def _describe(el: ET.Element) -> str:
    """``<ssd:Connection startElement="a" ...>`` with the attributes that identify it."""
    keys = ("name", "startElement", "startConnector", "endElement", "endConnector", "source")
    attrs = " ".join(f'{k}="{el.get(k)}"' for k in keys if el.get(k) is not None)
    return f"<{_short(el.tag)}{' ' + attrs if attrs else ''}>"


def _required(el: ET.Element, attr: str, file: str) -> str:
    value = el.get(attr)
    if value is None or value == "":
        raise SspError(file, _describe(el), f"attribute {attr!r} is missing")
    return value


def _float(el: ET.Element, attr: str, file: str, default: float | None = None) -> float | None:
    value = el.get(attr)
    if value is None:
        return default
    try:
        return float(value)
    except ValueError:
        raise SspError(
            file, _describe(el), f"attribute {attr}={value!r} is not a number"
        ) from None


def _boolean_attr(el: ET.Element, attr: str) -> bool:
    return el.get(attr, "false").strip() in ("true", "1")
