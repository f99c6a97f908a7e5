"""Fingerprint the results of every shipped run, to show a refactoring changed no number.

    python scripts/results_fingerprint.py record FILE.json   # before the change
    python scripts/results_fingerprint.py check FILE.json    # after: exit 1 on any difference

It runs ``rapm-cosim run`` for both shipped systems and ``rapm-cosim simulate``
for both controllers, in every scenario, through the command line (so it does
not depend on the package's internal layout), and records the SHA-256 of each
``results.csv``'s fields (header and values as text, parsed with the csv module, so
the line terminator does not count). Values are written with ``repr``, so equal
hashes mean bit-identical results.
"""

from __future__ import annotations

import csv
import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

SCENARIOS = ("nominal", "uncertain", "disturbance", "offset", "noise")
SYSTEMS = ("rose-ctc", "rose-rafsmsc")
CONTROLLERS = ("ctc", "rafsmsc")


def _cli(*args: str) -> None:
    cmd = [sys.executable, "-m", "rapm_cosim", *args]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} exited {done.returncode}:\n{done.stderr}")


def digest(path: Path) -> str:
    """SHA-256 of a CSV's fields: one line per row, fields joined by commas."""
    h = hashlib.sha256()
    with path.open(newline="") as f:
        for row in csv.reader(f):
            h.update((",".join(row) + "\n").encode())
    return h.hexdigest()


def fingerprints(work: Path, fmu_dir: Path) -> dict[str, str]:
    out: dict[str, str] = {}
    for scenario in SCENARIOS:
        for system in SYSTEMS:
            d = work / f"run-{system}-{scenario}"
            _cli("run", system, "--scenario", scenario, "--out", str(d), "--fmu-dir", str(fmu_dir))
            out[f"run {system} {scenario}"] = digest(d / "results.csv")
        for controller in CONTROLLERS:
            d = work / f"simulate-{controller}-{scenario}"
            _cli("simulate", "--controller", controller, "--scenario", scenario, "--out", str(d))
            out[f"simulate {controller} {scenario}"] = digest(d / "results.csv")
    return out


def main(argv: list[str]) -> int:
    if len(argv) != 2 or argv[0] not in ("record", "check"):
        print(__doc__, file=sys.stderr)
        return 2
    mode, file = argv[0], Path(argv[1])
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        _cli("build", "--out", str(work / "fmus"))
        now = fingerprints(work, work / "fmus")
    if mode == "record":
        file.write_text(json.dumps(now, indent=1, sort_keys=True) + "\n")
        print(f"recorded {len(now)} fingerprints in {file}")
        return 0
    before = json.loads(file.read_text())
    differ = sorted(k for k in before.keys() | now.keys() if before.get(k) != now.get(k))
    for k in differ:
        print(f"differs: {k}")
    print(f"{len(before) - len(differ)} of {len(before)} results bit-identical")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
