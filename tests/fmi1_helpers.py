"""Building the hand-written FMI 1.0 C test FMUs (tests/fixtures/native1_*): compiled with the
build's compiler (``rapm_cosim.build.native.compile_shared``; the FMI 1.0 types are declared in
the C file itself), zipped with the binary in ``binaries/<fmpy.platform>/`` (linux64, as FMI
2.0) and checked with ``fmpy.validation.validate_fmu`` (the FMI 1.0 schema)."""

from __future__ import annotations

import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

FIXTURES = Path(__file__).parent / "fixtures"


def build_fmi1_fixture(out_dir: Path, src_dir: Path) -> Path:
    """``src_dir``'s modelDescription.xml and ``*.c`` as ``out_dir/<modelIdentifier>.fmu``."""
    import fmpy
    from fmpy.validation import validate_fmu

    from rapm_cosim.build.native import compile_shared

    root = ET.parse(src_dir / "modelDescription.xml").getroot()
    assert root.get("fmiVersion") == "1.0"
    ident = str(root.get("modelIdentifier"))
    guid = str(root.get("guid"))
    out_dir.mkdir(parents=True, exist_ok=True)
    fmu = out_dir / f"{ident}.fmu"
    sources = sorted(src_dir.glob("*.c"))
    with tempfile.TemporaryDirectory(prefix="rapm_fmi1_fixture_") as tmp:
        lib = Path(tmp) / f"{ident}{fmpy.sharedLibraryExtension}"
        compile_shared(sources, lib, [src_dir], defines={"FIXTURE_GUID": f'"{guid}"'})
        with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.write(src_dir / "modelDescription.xml", "modelDescription.xml")
            zf.write(lib, f"binaries/{fmpy.platform}/{lib.name}")
            for s in sources:
                zf.write(s, f"sources/{s.name}")
    problems = validate_fmu(str(fmu))
    assert not problems, problems
    return fmu
