"""Building the hand-written FMI 3.0 C test FMUs (tests/fixtures/native3_*): compiled with
the build's compiler (``rapm_cosim.build.native.compile_shared``) against fmpy's FMI 3.0
headers, zipped with the binary in ``binaries/<fmpy.platform_tuple>/`` (x86_64-linux) and
checked with ``fmpy.validation.validate_fmu`` (the FMI 3.0 schema)."""

from __future__ import annotations

import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

FIXTURES = Path(__file__).parent / "fixtures"


def build_fmi3_fixture(out_dir: Path, src_dir: Path) -> Path:
    """``src_dir``'s modelDescription.xml and ``*.c`` as ``out_dir/<modelIdentifier>.fmu``."""
    import fmpy
    from fmpy.validation import validate_fmu

    from rapm_cosim.build.native import compile_shared, fmi_headers

    root = ET.parse(src_dir / "modelDescription.xml").getroot()
    assert root.get("fmiVersion") == "3.0"
    interfaces = [e for e in (root.find("CoSimulation"), root.find("ModelExchange")) if e is not None]
    assert len(interfaces) == 1, "a fixture declares one interface"
    ident = str(interfaces[0].get("modelIdentifier"))
    out_dir.mkdir(parents=True, exist_ok=True)
    fmu = out_dir / f"{ident}.fmu"
    own = sorted(src_dir.glob("*.c"))
    # a fixture with its own stubs (stubs3.c: it implements functions the shared stubs stub)
    sources = own if any(s.name == "stubs3.c" for s in own) else [*own, FIXTURES / "native_common" / "fmi3_stubs.c"]
    with tempfile.TemporaryDirectory(prefix="rapm_fmi3_fixture_") as tmp:
        lib = Path(tmp) / f"{ident}{fmpy.sharedLibraryExtension}"
        compile_shared(sources, lib, [src_dir, FIXTURES / "native_common", fmi_headers()])
        with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.write(src_dir / "modelDescription.xml", "modelDescription.xml")
            zf.write(lib, f"binaries/{fmpy.platform_tuple}/{lib.name}")
            for s in sources:
                zf.write(s, f"sources/{s.name}")
    problems = validate_fmu(str(fmu))
    assert not problems, problems
    return fmu


def build_through_adapter(out: Path, source: Path, md: Path, time_vr: int) -> Path:
    """The hand-written FMI 2.0 C FMU ``source`` (unchanged) built as FMI 3.0 through the adapter,
    with the hand-written FMI 3.0 modelDescription ``md``, as ``out/<modelIdentifier>-fmi3.fmu``."""
    import fmpy
    from fmpy.validation import validate_fmu

    from rapm_cosim.build.native import compile_shared, fmi_headers
    from rapm_cosim.build.native_fmi3 import adapter_source, fmi3_unit

    root = ET.parse(md).getroot()
    token = str(root.get("instantiationToken"))
    ident = str(root.find("CoSimulation").get("modelIdentifier"))  # type: ignore[union-attr]
    out.mkdir(parents=True, exist_ok=True)
    fmu = out / f"{ident}-fmi3.fmu"
    with tempfile.TemporaryDirectory() as tmp:
        unit = Path(tmp) / f"{ident}_fmi3.c"
        text = fmi3_unit(ident, time_vr, [str(source)], {"FIXTURE_GUID": f'"{token}"',
                                                         "FIXTURE_IDENTIFIER": f'"{ident}"'})
        unit.write_text(text.replace('#include "fmi3_over_fmi2.c"', f'#include "{adapter_source()}"'))
        lib = Path(tmp) / f"{ident}{fmpy.sharedLibraryExtension}"
        compile_shared([unit], lib, [fmi_headers()])
        with zipfile.ZipFile(fmu, "w") as zf:
            zf.write(md, "modelDescription.xml")
            zf.write(lib, f"binaries/{fmpy.platform_tuple}/{lib.name}")
    assert validate_fmu(str(fmu)) == []
    return fmu
