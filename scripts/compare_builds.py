"""Compare two folders written by ``rapm-cosim build`` (and ``build --fmi-version 3``), to show
a change of the build left its output as it was.

    python scripts/compare_builds.py BEFORE AFTER    # exit 1 on any difference

Compares the sets of ``.fmu`` and ``.ssd`` files, every ``.ssd`` byte for byte, and every FMU's
``modelDescription.xml`` byte for byte with only what differs between any two builds of the
same code blanked: ``generationDateAndTime``, and the ``guid`` / ``instantiationToken`` of the
pythonfmu FMUs (a uuid1 per build; the native FMUs' GUID hashes their sources and must stay).
"""

from __future__ import annotations

import re
import sys
import zipfile
from pathlib import Path

DATE = "generationDateAndTime"
TOKENS = ("guid", "instantiationToken")


def normalised(xml: bytes) -> bytes:
    """``xml`` with the attributes that differ between two builds of the same code blanked."""
    names = (DATE, *TOKENS) if b'generationTool="PythonFMU' in xml else (DATE,)
    for name in names:
        xml = re.sub(rb' %s="[^"]*"' % name.encode(), b' %s="*"' % name.encode(), xml)
    return xml


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    before, after = Path(argv[0]), Path(argv[1])
    differ = []
    for suffix in (".fmu", ".ssd"):
        a = {p.name for p in before.glob(f"*{suffix}")}
        b = {p.name for p in after.glob(f"*{suffix}")}
        differ += [f"only in {before}: {n}" for n in sorted(a - b)] + [f"only in {after}: {n}" for n in sorted(b - a)]
    ssds = sorted(p.name for p in before.glob("*.ssd") if (after / p.name).is_file())
    differ += [f"{n} differs" for n in ssds if (before / n).read_bytes() != (after / n).read_bytes()]
    fmus = sorted(p.name for p in before.glob("*.fmu") if (after / p.name).is_file())
    for n in fmus:
        xa, xb = (zipfile.ZipFile(d / n).read("modelDescription.xml") for d in (before, after))
        if normalised(xa) != normalised(xb):
            differ.append(f"{n}: modelDescription.xml differs")
    for line in differ:
        print(line)
    print(f"{len(ssds)} .ssd files byte for byte, {len(fmus)} modelDescription.xml byte for byte but "
          f"{DATE} and pythonfmu's {'/'.join(TOKENS)}: {len(differ)} difference(s)")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
