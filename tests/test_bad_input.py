"""The bad-input corpus (issue 10, item 11): table-driven probes of the CLI, the SSP reader,
the parameters, the output folders and the FMUs' FMI calls.

Each CLI probe runs ``rapm_cosim.app.cli.main`` in process and asserts the exit code and a
fragment of what it printed (stderr + stdout), and that no traceback was printed. Each FMI
probe drives a slave class in process and asserts the outcome (``ok``, ``refused`` for an
exception out of the call, ``discard`` for a step returning False) and a fragment of the
message. The probes that passed before the hardening (entity bombs, XXE, path traversal,
truncated FMUs, ...) are here so that they keep passing.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import signal
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from rapm_cosim.app.cli import main
from rapm_cosim.common.locks import DirLock

SSD_NS = ('xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
          'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
          'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"')
SSV_NS = 'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'

BOMB = ('<?xml version="1.0"?><!DOCTYPE l [<!ENTITY a "aaaaaaaaaa">'
        + "".join(f'<!ENTITY {c} "{("&" + p + ";") * 10}">' for p, c in zip("abcdefg", "bcdefgh", strict=True))
        + ']><l>&h;</l>')
XXE = '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]><r>&x;</r>'


def _ssd_with_system_binding(shipped: str, source: str) -> str:
    binding = f'<ssd:ParameterBindings><ssd:ParameterBinding source="{source}"/></ssd:ParameterBindings>'
    return shipped.replace("</ssd:System>", binding + "</ssd:System>", 1)


def _ssv(params: str) -> str:
    return f'<?xml version="1.0"?><ssv:ParameterSet {SSV_NS} version="1.0" name="p"><ssv:Parameters>{params}' \
           '</ssv:Parameters></ssv:ParameterSet>'


def _zip(path: Path, members: dict[str, bytes | Path], compression: int = zipfile.ZIP_DEFLATED) -> Path:
    with zipfile.ZipFile(path, "w", compression=compression) as zf:
        for name, data in members.items():
            if isinstance(data, Path):
                zf.write(data, name)
            else:
                zf.writestr(name, data)
    return path


@pytest.fixture(scope="module")
def data(fmu_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The corpus files: broken, hostile and over-limit system descriptions and archives."""
    from rapm_cosim.app.systems import write_shipped_ssd

    d = tmp_path_factory.mktemp("bad_input")
    for fmu in fmu_dir.glob("*.fmu"):  # inside the .ssd's folder: a link to them would be refused
        try:
            os.link(fmu, d / fmu.name)
        except OSError:
            shutil.copyfile(fmu, d / fmu.name)
    os.symlink(fmu_dir / "RapmPlant.fmu", d / "LinkedPlant.fmu")  # a link inside, to a file outside
    shipped = write_shipped_ssd("rose-ctc", d).read_text()
    w = {
        "not_xml.ssd": "this is not XML",
        "truncated.ssd": shipped[: len(shipped) // 2],
        "bomb.ssd": BOMB,
        "xxe.ssd": XXE,
        "wrong_root.ssd": f'<?xml version="1.0"?><ssd:Other {SSD_NS}/>',
        "two_systems.ssd": f'<?xml version="1.0"?><ssd:SystemStructureDescription {SSD_NS} name="x" '
                           'version="1.0"></ssd:SystemStructureDescription>',
        "dev_zero_ssv.ssd": _ssd_with_system_binding(shipped, "/dev/zero"),
        "dir_ssv.ssd": _ssd_with_system_binding(shipped, "."),
        "fifo_ssv.ssd": _ssd_with_system_binding(shipped, "fifo.fmu"),
        "missing_ssv.ssd": _ssd_with_system_binding(shipped, "nope.ssv"),
        "bomb_ssv.ssd": _ssd_with_system_binding(shipped, "bomb.ssv"),
        "xxe_ssv.ssd": _ssd_with_system_binding(shipped, "xxe.ssv"),
        "bad_real_ssv.ssd": _ssd_with_system_binding(shipped, "bad_real.ssv"),
        "bad_bool_ssv.ssd": _ssd_with_system_binding(shipped, "bad_bool.ssv"),
        "untyped_ssv.ssd": _ssd_with_system_binding(shipped, "untyped.ssv"),
        "http_ssv.ssd": _ssd_with_system_binding(shipped, "http://example.com/p.ssv"),
        "fragment_ssv.ssd": _ssd_with_system_binding(shipped, "p.ssv#x"),
        "bomb.ssv": BOMB,
        "xxe.ssv": XXE,
        "bad_real.ssv": _ssv('<ssv:Parameter name="plant.m_a1"><ssv:Real value="abc"/></ssv:Parameter>'),
        "bad_bool.ssv": _ssv('<ssv:Parameter name="plant.m_a1"><ssv:Boolean value="maybe"/></ssv:Parameter>'),
        "untyped.ssv": _ssv('<ssv:Parameter name="plant.m_a1"/>'),
        "neg_mass.ssv": _ssv('<ssv:Parameter name="plant.m_a1"><ssv:Real value="-1"/></ssv:Parameter>'),
        "neg_mass_ssv.ssd": _ssd_with_system_binding(shipped, "neg_mass.ssv"),
        "missing_fmu.ssd": shipped.replace('source="RapmPlant.fmu"', 'source="Nope.fmu"'),
        "dir_fmu.ssd": shipped.replace('source="RapmPlant.fmu"', 'source="."'),
        "devzero_fmu.ssd": shipped.replace('source="RapmPlant.fmu"', 'source="/dev/zero"'),
        "text_fmu.ssd": shipped.replace('source="RapmPlant.fmu"', 'source="text.fmu"'),
        "truncated_fmu.ssd": shipped.replace('source="RapmPlant.fmu"', 'source="truncated.fmu"'),
        "bomb_fmu.ssd": shipped.replace('source="RapmPlant.fmu"', 'source="bomb.fmu"'),
        "ftp_fmu.ssd": shipped.replace('source="RapmPlant.fmu"', 'source="ftp://example.com/x.fmu"'),
        "parent_fmu.ssd": shipped.replace('source="RapmPlant.fmu"', f'source="../{fmu_dir.name}/RapmPlant.fmu"'),
        "absolute_fmu.ssd": shipped.replace('source="RapmPlant.fmu"', f'source="{fmu_dir / "RapmPlant.fmu"}"'),
        "symlink_fmu.ssd": shipped.replace('source="RapmPlant.fmu"', 'source="LinkedPlant.fmu"'),
        "parent_ssv.ssd": _ssd_with_system_binding(shipped, "../outside.ssv"),
        "unknown_param.ssd": shipped.replace('<ssv:Parameter name="m_a1"', '<ssv:Parameter name="no_such_parameter"', 1),
        "text.fmu": "not a zip",
    }
    for name, text in w.items():
        (d / name).write_text(text)
    (d / "big.ssd").write_text(shipped + " " * 4096)  # over a lowered max_xml_bytes
    plant = (fmu_dir / "RapmPlant.fmu").read_bytes()
    (d / "truncated.fmu").write_bytes(plant[: len(plant) // 2])
    zeros = b"\0" * (20 << 20)
    _zip(d / "bomb.fmu", {"modelDescription.xml": zeros})
    (d / "a_dir.fmu").mkdir()
    # .ssp archives
    in_ssp = shipped.replace('source="', 'source="resources/')
    fmus = {f"resources/{f.name}": f for f in fmu_dir.glob("*.fmu")}
    _zip(d / "good.ssp", {"SystemStructure.ssd": in_ssp.encode(), **fmus}, zipfile.ZIP_STORED)
    _zip(d / "no_ssd.ssp", {"other.txt": b"x"})
    _zip(d / "traversal.ssp", {"SystemStructure.ssd": shipped.replace('source="RapmPlant.fmu"',
                                                                     'source="../../RapmPlant.fmu"').encode()})
    _zip(d / "traversal_ssv.ssp", {"SystemStructure.ssd": _ssd_with_system_binding(shipped, "../../p.ssv").encode()})
    _zip(d / "bomb_ssv.ssp", {"SystemStructure.ssd": _ssd_with_system_binding(shipped, "p.ssv").encode(),
                              "p.ssv": zeros})
    _zip(d / "bomb_fmu.ssp", {"SystemStructure.ssd": in_ssp.encode(), **fmus, "resources/RapmPlant.fmu": zeros})
    _zip(d / "entity_bomb.ssp", {"SystemStructure.ssd": BOMB.encode()})
    _zip(d / "xxe.ssp", {"SystemStructure.ssd": XXE.encode()})
    _zip(d / "many.ssp", {"SystemStructure.ssd": in_ssp.encode(), **{f"m{i}": b"" for i in range(50)}})
    _zip(d / "missing_member.ssp", {"SystemStructure.ssd": in_ssp.replace("RapmPlant.fmu", "Gone.fmu").encode(),
                                    **fmus})
    (d / "not_a_zip.ssp").write_text("no")
    (d / "truncated.ssp").write_bytes((d / "good.ssp").read_bytes()[:5000])
    (d / "a_file").write_text("x")
    (d / "csv_is_dir" / "results.csv").mkdir(parents=True)
    _damaged_fmus(d, fmu_dir)
    _zip(d / "many_mib.ssp", {"SystemStructure.ssd": in_ssp.encode(), **fmus,
                              "resources/RapmPlant.fmu": d / "many_mib.fmu"}, zipfile.ZIP_STORED)
    (d / "passwd_fmu.ssd").write_text(shipped.replace('source="RapmPlant.fmu"', 'source="../../../../etc/passwd"'))
    (d / "uri_fmu.ssd").write_text(shipped.replace('source="RapmPlant.fmu"',
                                                   f'source="{(fmu_dir / "RapmPlant.fmu").as_uri()}"'))
    (d / "malformed.ssv").write_text("<ssv:ParameterSet")
    _zip(d / "uri_fmu.ssp", {"SystemStructure.ssd": in_ssp.replace(
        'source="resources/RapmPlant.fmu"', f'source="{(fmu_dir / "RapmPlant.fmu").as_uri()}"').encode(), **fmus},
        zipfile.ZIP_STORED)
    os.mkfifo(d / "fifo.fmu")
    return d


def _lie(xml: bytes) -> bytes:
    """Every value reference moved by 1000 (consistent within the model description, wrong for the binary)."""
    return re.sub(rb'valueReference="(\d+)"', lambda m: b'valueReference="%d"' % (int(m.group(1)) + 1000), xml)


def _damaged_fmus(d: Path, fmu_dir: Path) -> None:
    """Damaged copies of the shipped FMUs (issue 17): each must be refused with exit 2, no crash."""
    def copy(name: str, source: str, keep: Callable[[str], bool], md: Callable[[bytes], bytes] = lambda b: b) -> None:
        with zipfile.ZipFile(fmu_dir / source) as src, zipfile.ZipFile(d / name, "w", zipfile.ZIP_DEFLATED) as out:
            for info in src.infolist():
                if keep(info.filename):
                    data = src.read(info)
                    out.writestr(info.filename, md(data) if info.filename == "modelDescription.xml" else data)

    copy("no_resources.fmu", "RapmPlant.fmu", lambda n: not n.startswith("resources/"))
    copy("no_slavemodule.fmu", "RapmPlant.fmu", lambda n: n != "resources/slavemodule.txt")
    copy("no_slave.fmu", "RapmPlant.fmu", lambda n: n != "resources/rapm_plant_fmu.py")
    copy("no_binary.fmu", "RapmPlant.fmu", lambda n: not n.startswith("binaries/"))
    copy("other_platform.fmu", "RapmPlant.fmu", lambda n: not n.startswith("binaries/linux64/"))
    copy("native_no_binary.fmu", "RapmPlantNative.fmu", lambda n: not n.startswith("binaries/"))
    copy("lying_vr.fmu", "RapmPlant.fmu", lambda n: True, _lie)
    copy("native_lying_vr.fmu", "RapmPlantNative.fmu", lambda n: True, _lie)
    with zipfile.ZipFile(fmu_dir / "RapmPlant.fmu") as src, zipfile.ZipFile(d / "bad_binary.fmu", "w") as out:
        for info in src.infolist():
            bad = info.filename == "binaries/linux64/RapmPlant.so"
            out.writestr(info.filename, b"not an ELF file" * 100 if bad else src.read(info))
    zipfile.ZipFile(d / "empty.fmu", "w").close()
    (d / "zero.fmu").write_bytes(b"")
    # many members of 1 MiB each: every member under the per-member ratio check
    with zipfile.ZipFile(d / "many_mib.fmu", "w", zipfile.ZIP_DEFLATED) as z:
        for info in zipfile.ZipFile(fmu_dir / "RapmPlant.fmu").infolist():
            z.writestr(info.filename, zipfile.ZipFile(fmu_dir / "RapmPlant.fmu").read(info))
        for i in range(400):
            z.writestr(f"resources/pad{i}.bin", b"\0" * (1 << 20))
    with zipfile.ZipFile(d / "link_member.fmu", "w") as z:
        for info in zipfile.ZipFile(fmu_dir / "RapmPlant.fmu").infolist():
            z.writestr(info.filename, zipfile.ZipFile(fmu_dir / "RapmPlant.fmu").read(info))
        link = zipfile.ZipInfo("resources/passwd")
        link.create_system = 3
        link.external_attr = (0o120777 << 16)
        z.writestr(link, "/etc/passwd")


def _lowered(limit: str, value: str) -> dict[str, str]:
    return {f"RAPM_COSIM_{limit.upper()}": value}


RUN = ["run", "rose-ctc", "--fmu-dir", "{fmu}", "--out", "{out}"]
RUN_R = ["run", "rose-rafsmsc", "--fmu-dir", "{fmu}", "--out", "{out}"]
SIM = ["simulate", "--out", "{out}"]


def _p(*pairs: str) -> list[str]:
    out: list[str] = []
    for p in pairs:
        out += ["--param", p]
    return out


#: (id, argv, exit code, fragment of the message, environment)
CLI_PROBES: list[tuple[str, list[str], int, str, dict[str, str]]] = [
    # ---- the command line itself
    ("no-command", [], 2, "required", {}),
    ("unknown-command", ["frobnicate"], 2, "invalid choice", {}),
    ("run-no-out", ["run", "rose-ctc"], 2, "--out", {}),
    ("stop-time-zero", [*RUN, "--stop-time", "0"], 2, "must be a finite number > 0", {}),
    ("stop-time-neg", [*RUN, "--stop-time", "-1"], 2, "must be a finite number > 0", {}),
    ("stop-time-nan", [*RUN, "--stop-time", "nan"], 2, "must be a finite number > 0", {}),
    ("stop-time-inf", [*RUN, "--stop-time", "inf"], 2, "must be a finite number > 0", {}),
    ("stop-time-text", [*RUN, "--stop-time", "abc"], 2, "is not a number", {}),
    ("step-zero", [*RUN, "--step", "0"], 2, "must be a finite number > 0", {}),
    ("step-text", [*RUN, "--step", "1ms"], 2, "is not a number", {}),
    ("bad-algorithm", [*RUN, "--algorithm", "newton"], 2, "invalid choice", {}),
    ("bad-scenario", [*RUN, "--scenario", "storm"], 2, "invalid choice", {}),
    ("param-no-equals", [*RUN, "--param", "plant.m_a1"], 2, "NAME=VALUE", {}),
    ("param-no-name", [*RUN, "--param", "=5"], 2, "NAME=VALUE", {}),
    ("param-no-value", [*RUN, "--param", "plant.m_a1="], 2, "NAME=VALUE", {}),
    ("fmu-no-equals", [*RUN, "--fmu", "controller"], 2, "NAME=VALUE", {}),
    ("unknown-system", ["run", "nope", "--out", "{out}"], 2, "a shipped system", {}),
    ("sim-bad-controller", [*SIM, "--controller", "pid"], 2, "invalid choice", {}),
    ("sim-bad-scenario", [*SIM, "--scenario", "storm"], 2, "invalid choice", {}),
    ("sim-substeps-zero", [*SIM, "--substeps", "0"], 2, "substeps", {}),
    ("sim-substeps-huge", [*SIM, "--substeps", "2000000000"], 2, "MAX_SUBSTEPS = 10000", {}),
    ("sim-substeps-text", [*SIM, "--substeps", "many"], 2, "invalid int value", {}),
    ("sim-one-step", [*SIM, "--stop-time", "0.1", "--step", "1"], 2, "at least 2 steps", {}),
    ("sim-stop-nan", [*SIM, "--stop-time", "nan"], 2, "must be a finite number > 0", {}),
    ("export-bad-system", ["export", "nope", "--out", "{out}.ssp", "--fmu-dir", "{fmu}"], 2, "nope", {}),
    ("check-swap-missing", ["check-swap", "{d}/none_a.fmu", "{d}/none_b.fmu"], 2, "none_a.fmu", {}),
    ("fuzzy-table-no-action", ["fuzzy-table"], 2, "required", {}),
    # ---- parameters: the name typed, the component, the value; refused before the start
    ("m_a1-negative", [*RUN, *_p("plant.m_a1=-1")], 2, "plant.m_a1 = -1.0", {}),
    ("m_a1-zero", [*RUN, *_p("plant.m_a1=0")], 2, "plant.m_a1 = 0.0", {}),
    ("m_a1-nan", [*RUN, *_p("plant.m_a1=nan")], 2, "plant.m_a1 = nan", {}),
    ("m_a1-inf", [*RUN, *_p("plant.m_a1=inf")], 2, "plant.m_a1 = inf", {}),
    ("m_a1-huge", [*RUN, *_p("plant.m_a1=1e308")], 2, "plant.m_a1 = 1e+308", {}),
    ("l_a1-negative", [*RUN, *_p("plant.l_a1=-0.1")], 2, "plant.l_a1", {}),
    ("I_b2-negative", [*RUN, *_p("plant.I_b2=-1")], 2, "plant.I_b2", {}),
    ("m_payload-nan", [*RUN, *_p("plant.m_payload=nan")], 2, "plant.m_payload", {}),
    ("x0-outside", [*RUN, *_p("plant.x0=5")], 2, "plant.x0 = 5.0", {}),
    ("x0-nan", [*RUN, *_p("plant.x0=nan")], 2, "plant.x0", {}),
    ("substeps-zero", [*RUN, *_p("plant.substeps=0")], 2, "plant.substeps = 0", {}),
    ("substeps-huge", [*RUN, *_p("plant.substeps=2000000000")], 2, "MAX_SUBSTEPS = 10000", {}),
    ("substeps-text", [*RUN, *_p("plant.substeps=many")], 2, "many", {}),
    ("kd_x-negative", [*RUN, *_p("controller.kd_x=-150")], 2, "controller.kd_x = -150.0", {}),
    ("kp_y-negative", [*RUN, *_p("controller.kp_y=-1")], 2, "controller.kp_y = -1.0", {}),
    ("noise_pos-negative", [*RUN, *_p("controller.noise_pos=-1")], 2, "controller.noise_pos = -1.0", {}),
    ("noise_vel-nan", [*RUN, *_p("controller.noise_vel=nan")], 2, "controller.noise_vel", {}),
    ("tau_max-zero", [*RUN, *_p("controller.tau_max=0")], 2, "controller.tau_max", {}),
    ("h-zero", [*RUN, *_p("controller.h=0")], 2, "controller.h = 0.0", {}),
    ("h-negative", [*RUN, *_p("controller.h=-0.001")], 2, "controller.h", {}),
    ("ctrl-m_a1-negative", [*RUN, *_p("controller.m_a1=-1")], 2, "controller.m_a1", {}),
    ("omega-huge", [*RUN, *_p("trajectory.omega=1e308")], 2, "trajectory.omega = 1e+308", {}),
    ("omega-inf", [*RUN, *_p("trajectory.omega=inf")], 2, "trajectory.omega", {}),
    ("amplitude-nan", [*RUN, *_p("trajectory.amplitude=nan")], 2, "trajectory.amplitude", {}),
    ("center-nan", [*RUN, *_p("trajectory.center_x=nan")], 2, "trajectory.center_x", {}),
    ("unknown-parameter", [*RUN, *_p("plant.no_such=1")], 2, "no_such", {}),
    ("unknown-component", [*RUN, *_p("gearbox.ratio=1")], 2, "gearbox", {}),
    ("real-not-number", [*RUN, *_p("plant.m_a1=heavy")], 2, "heavy", {}),
    ("rafsmsc-gamma-negative", [*RUN_R, *_p("controller.gamma=-1")], 2, "controller.gamma", {}),
    ("rafsmsc-rho-nan", [*RUN_R, *_p("controller.rho=nan")], 2, "controller.rho", {}),
    ("rafsmsc-noise-negative", [*RUN_R, *_p("controller.noise_pos=-1")], 2, "controller.noise_pos", {}),
    ("step-vs-h", [*RUN, "--step", "0.002"], 2, "--param controller.h=0.002", {}),
    ("step-vs-h-rafsmsc", [*RUN_R, "--step", "0.0005"], 2, "--param controller.h=0.0005", {}),
    ("ssv-negative-mass", ["run", "{d}/neg_mass_ssv.ssd", "--out", "{out}"], 2, "plant.m_a1 = -1.0", {}),
    # ---- the SSP reader: files
    ("ssd-missing", ["run", "{d}/nope.ssd", "--out", "{out}"], 2, "a shipped system", {}),
    ("ssd-not-xml", ["run", "{d}/not_xml.ssd", "--out", "{out}"], 2, "not well-formed", {}),
    ("ssd-truncated", ["run", "{d}/truncated.ssd", "--out", "{out}"], 2, "not well-formed", {}),
    ("ssd-entity-bomb", ["run", "{d}/bomb.ssd", "--out", "{out}"], 2, "amplification", {}),
    ("ssd-xxe", ["run", "{d}/xxe.ssd", "--out", "{out}"], 2, "undefined entity", {}),
    ("ssd-wrong-root", ["run", "{d}/wrong_root.ssd", "--out", "{out}"], 2, "root element", {}),
    ("ssd-no-system", ["run", "{d}/two_systems.ssd", "--out", "{out}"], 2, "System", {}),
    ("ssd-over-xml-limit", ["run", "{d}/big.ssd", "--out", "{out}"], 2, "max_xml_bytes",
     _lowered("max_xml_bytes", "4096")),
    ("limit-env-not-number", ["run", "{d}/big.ssd", "--out", "{out}"], 2, "is not a number",
     _lowered("max_xml_bytes", "lots")),
    ("limit-env-negative", ["run", "{d}/big.ssd", "--out", "{out}"], 2, "must be > 0",
     _lowered("max_xml_bytes", "-1")),
    ("ssd-dev-zero", ["run", "/dev/zero", "--out", "{out}"], 2, "device file", {}),
    ("ssv-dev-zero", ["run", "{d}/dev_zero_ssv.ssd", "--out", "{out}"], 2, "'/dev/zero' is an absolute path", {}),
    ("ssv-fifo", ["run", "{d}/fifo_ssv.ssd", "--out", "{out}"], 2, "not a regular file", {}),
    ("ssv-directory", ["run", "{d}/dir_ssv.ssd", "--out", "{out}"], 2, "directory", {}),
    ("ssv-missing", ["run", "{d}/missing_ssv.ssd", "--out", "{out}"], 2, "cannot be read", {}),
    ("ssv-entity-bomb", ["run", "{d}/bomb_ssv.ssd", "--out", "{out}"], 2, "amplification", {}),
    ("ssv-xxe", ["run", "{d}/xxe_ssv.ssd", "--out", "{out}"], 2, "undefined entity", {}),
    ("ssv-bad-real", ["run", "{d}/bad_real_ssv.ssd", "--out", "{out}"], 2, "not a valid Real", {}),
    ("ssv-bad-bool", ["run", "{d}/bad_bool_ssv.ssd", "--out", "{out}"], 2, "not a valid Boolean", {}),
    ("ssv-untyped", ["run", "{d}/untyped_ssv.ssd", "--out", "{out}"], 2, "exactly one typed value", {}),
    ("ssv-http", ["run", "{d}/http_ssv.ssd", "--out", "{out}"], 2, "not supported", {}),
    ("ssv-fragment", ["run", "{d}/fragment_ssv.ssd", "--out", "{out}"], 2, "fragments", {}),
    ("fmu-source-missing", ["run", "{d}/missing_fmu.ssd", "--out", "{out}"], 2, "does not exist", {}),
    ("fmu-source-directory", ["run", "{d}/dir_fmu.ssd", "--out", "{out}"], 2, "is a directory", {}),
    ("fmu-source-device", ["run", "{d}/devzero_fmu.ssd", "--out", "{out}"], 2, "dev/zero", {}),
    ("fmu-source-text", ["run", "{d}/text_fmu.ssd", "--out", "{out}"], 2, "cannot read the FMU", {}),
    ("fmu-source-truncated", ["run", "{d}/truncated_fmu.ssd", "--out", "{out}"], 2, "cannot read the FMU", {}),
    ("fmu-source-bomb", ["run", "{d}/bomb_fmu.ssd", "--out", "{out}"], 2, "max_compression_ratio", {}),
    ("fmu-source-ftp", ["run", "{d}/ftp_fmu.ssd", "--out", "{out}"], 2, "not supported", {}),
    ("ssd-unknown-parameter", ["run", "{d}/unknown_param.ssd", "--out", "{out}"], 2, "no_such_parameter", {}),
    ("ssp-not-zip", ["run", "{d}/not_a_zip.ssp", "--out", "{out}"], 2, "not a readable zip", {}),
    ("ssp-truncated", ["run", "{d}/truncated.ssp", "--out", "{out}"], 2, "not a readable zip", {}),
    ("ssp-no-ssd", ["run", "{d}/no_ssd.ssp", "--out", "{out}"], 2, "not in the archive", {}),
    ("ssp-traversal-fmu", ["run", "{d}/traversal.ssp", "--out", "{out}"], 2, "outside the archive", {}),
    ("ssp-traversal-ssv", ["run", "{d}/traversal_ssv.ssp", "--out", "{out}"], 2, "outside the archive", {}),
    ("ssp-ssv-zip-bomb", ["run", "{d}/bomb_ssv.ssp", "--out", "{out}"], 2, "max_compression_ratio", {}),
    ("ssp-fmu-bomb", ["run", "{d}/bomb_fmu.ssp", "--out", "{out}"], 2, "max_compression_ratio", {}),
    ("ssp-entity-bomb", ["run", "{d}/entity_bomb.ssp", "--out", "{out}"], 2, "amplification", {}),
    ("ssp-xxe", ["run", "{d}/xxe.ssp", "--out", "{out}"], 2, "undefined entity", {}),
    ("ssp-too-many-members", ["run", "{d}/many.ssp", "--out", "{out}"], 2, "max_archive_members",
     _lowered("max_archive_members", "20")),
    ("ssp-too-big", ["run", "{d}/good.ssp", "--out", "{out}"], 2, "max_archive_bytes",
     _lowered("max_archive_bytes", "100000")),
    ("ssp-ratio-lowered", ["run", "{d}/bomb_ssv.ssp", "--out", "{out}"], 2, "RAPM_COSIM_MAX_COMPRESSION_RATIO", {}),
    ("ssp-member-missing", ["run", "{d}/missing_member.ssp", "--out", "{out}"], 2, "not in the archive", {}),
    ("fmu-swap-directory", [*RUN, "--fmu", "controller={d}/a_dir.fmu"], 2, "is a directory", {}),
    ("fmu-swap-missing", [*RUN, "--fmu", "controller={d}/none.fmu"], 2, "does not exist", {}),
    ("fmu-swap-device", [*RUN, "--fmu", "controller=/dev/zero"], 2, "not a regular file", {}),
    ("fmu-swap-text", [*RUN, "--fmu", "controller={d}/text.fmu"], 2, "cannot read the FMU", {}),
    ("fmu-swap-bomb", [*RUN, "--fmu", "controller={d}/bomb.fmu"], 2, "max_compression_ratio", {}),
    ("fmu-swap-unknown-component", [*RUN, "--fmu", "gearbox={d}/text.fmu"], 2, "gearbox", {}),
    # ---- output folders
    ("run-out-is-file", ["run", "rose-ctc", "--fmu-dir", "{fmu}", "--out", "{d}/a_file"], 2,
     "exists and is not a directory", {}),
    ("run-out-proc", ["run", "rose-ctc", "--fmu-dir", "{fmu}", "--out", "/proc/x"], 2, "/proc/x", {}),
    ("run-csv-is-dir", ["run", "rose-ctc", "--fmu-dir", "{fmu}", "--out", "{d}/csv_is_dir"], 2,
     "results.csv: exists and is not a regular file", {}),
    ("sim-out-is-file", ["simulate", "--out", "{d}/a_file"], 2, "exists and is not a directory", {}),
    ("sim-out-proc", ["simulate", "--out", "/proc/x"], 2, "/proc/x", {}),
    ("sim-csv-is-dir", ["simulate", "--out", "{d}/csv_is_dir"], 2, "not a regular file", {}),
    ("build-out-is-file", ["build", "--out", "{d}/a_file"], 2, "a_file", {}),
    ("build-out-proc", ["build", "--out", "/proc/x"], 2, "/proc/x", {}),
    ("export-out-proc", ["export", "rose-ctc", "--fmu-dir", "{fmu}", "--out", "/proc/x/s.ssp"], 2, "/proc/x", {}),
    ("compare-out-is-file", ["compare", "--out", "{d}/a_file"], 2, "exists and is not a directory", {}),
    ("paper-out-is-file", ["paper", "--out", "{d}/a_file", "--fmu-dir", "{fmu}"], 2,
     "exists and is not a directory", {}),
    ("run-locked", ["run", "rose-ctc", "--fmu-dir", "{fmu}", "--out", "{locked}"], 2, "is in use by another", {}),
    ("sim-locked", ["simulate", "--out", "{locked}"], 2, "is in use by another", {}),
    ("compare-locked", ["compare", "--out", "{locked}"], 2, "is in use by another", {}),
    ("run-earlier-result", ["run", "rose-ctc", "--fmu-dir", "{fmu}", "--out", "{done}"], 2, "--overwrite", {}),
    ("sim-earlier-result", ["simulate", "--out", "{done}"], 2, "--overwrite", {}),
    ("compare-earlier-result", ["compare", "--out", "{done_cmp}"], 2, "--overwrite", {}),
    ("paper-earlier-result", ["paper", "--out", "{done_cmp}", "--fmu-dir", "{fmu}"], 2, "--overwrite", {}),
    # ---- issue 17: damaged or hostile FMUs swapped in: exit 2, a message, nothing left behind
    ("fmu-no-resources", [*RUN, "--fmu", "plant={d}/no_resources.fmu"], 2, "has no resources folder", {}),
    ("fmu-no-slavemodule", [*RUN, "--fmu", "plant={d}/no_slavemodule.fmu"], 2, "resources/slavemodule.txt", {}),
    ("fmu-no-slave", [*RUN, "--fmu", "plant={d}/no_slave.fmu"], 2, "no resources/rapm_plant_fmu.py", {}),
    ("fmu-no-binary", [*RUN, "--fmu", "plant={d}/no_binary.fmu"], 2, "it has no binaries", {}),
    ("fmu-other-platform", [*RUN, "--fmu", "plant={d}/other_platform.fmu"], 2, "it has binaries for win64", {}),
    ("native-no-binary", [*RUN, "--fmu", "plant={d}/native_no_binary.fmu"], 2, "no binary for this platform", {}),
    ("fmu-empty-archive", [*RUN, "--fmu", "plant={d}/empty.fmu"], 2, "modelDescription.xml", {}),
    ("fmu-zero-bytes", [*RUN, "--fmu", "plant={d}/zero.fmu"], 2, "not a zip file", {}),
    ("fmu-bad-binary", [*RUN, "--fmu", "plant={d}/bad_binary.fmu"], 2, "<FMU>/binaries/linux64/RapmPlant.so: invalid ELF",
     {}),
    ("fmu-lying-vr", [*RUN, "--fmu", "plant={d}/lying_vr.fmu"], 2, "no variable has value reference 1015", {}),
    ("native-lying-vr", [*RUN, "--fmu", "plant={d}/native_lying_vr.fmu"], 2, "value reference 1015", {}),
    ("fmu-fifo", [*RUN, "--fmu", "plant={d}/fifo.fmu"], 2, "not a regular file", {}),
    ("fmu-many-mib-members", [*RUN, "--fmu", "plant={d}/many_mib.fmu"], 2, "max_compression_ratio", {}),
    ("ssp-many-mib-member", ["run", "{d}/many_mib.ssp", "--out", "{out}"], 2,
     "many_mib.ssp!/resources/RapmPlant.fmu: ", {}),
    ("fmu-link-member", [*RUN, "--fmu", "plant={d}/link_member.fmu"], 2, "only regular files are extracted", {}),
    ("fmu-md-over-xml-limit", [*RUN, "--fmu", "plant={fmu}/RapmPlant.fmu"], 2, "modelDescription.xml: ",
     _lowered("max_xml_bytes", "10000")),
    ("run-over-extraction-budget", RUN, 2, "extracted by this run in all", _lowered("max_archive_bytes", "3000000")),
    ("limit-no-exponent", [*RUN, "--fmu", "plant={fmu}/RapmPlant.fmu"], 2, "max_xml_bytes = 10000 ",
     _lowered("max_xml_bytes", "10000")),
    ("native-substeps-huge", [*RUN, "--fmu", "plant={fmu}/RapmPlantNative.fmu", *_p("plant.substeps=2000000000")],
     2, "MAX_SUBSTEPS = 10000", {}),
    ("native-substeps-zero", [*RUN, "--fmu", "plant={fmu}/RapmPlantNative.fmu", *_p("plant.substeps=0")],
     2, "plant.substeps = 0", {}),
    ("native-m_a1-negative", [*RUN, "--fmu", "plant={fmu}/RapmPlantNative.fmu", *_p("plant.m_a1=-1")],
     2, "plant.m_a1 = -1.0", {}),
    ("check-swap-dev-zero", ["check-swap", "{fmu}/RapmPlant.fmu", "/dev/zero"], 2, "not a regular file", {}),
    ("check-swap-fifo", ["check-swap", "{fmu}/RapmPlant.fmu", "{d}/fifo.fmu"], 2, "not a regular file", {}),
    ("check-swap-many-mib", ["check-swap", "{fmu}/RapmPlant.fmu", "{d}/many_mib.fmu"], 2, "max_compression_ratio",
     {}),
    ("check-swap-md-limit", ["check-swap", "{fmu}/RapmPlant.fmu", "{fmu}/CtcController.fmu"], 2,
     "modelDescription.xml", _lowered("max_xml_bytes", "10000")),
    ("out-empty", ["run", "rose-ctc", "--fmu-dir", "{fmu}", "--out", ""], 2, "--out '': an empty path", {}),
    ("out-empty-eq", ["run", "rose-ctc", "--fmu-dir", "{fmu}", "--out="], 2, "--out '': an empty path", {}),
    ("substeps-2-70", [*RUN, *_p(f"plant.substeps={2**70}")], 2, "out of range: an FMI Integer is 32 bits", {}),
    ("noise-seed-wraps", [*RUN, *_p("controller.noise_seed=4294967301")], 2, "out of range", {}),
    ("m_a1-underscore", [*RUN, *_p("plant.m_a1=1_0")], 2, "'_' is not allowed in a number", {}),
    # export packs every FMU a system names (../ and links included: tests/test_export.py), FMUs only
    ("export-ssd-outside", ["export", "{d}/passwd_fmu.ssd", "--out", "{out}.ssp"], 2,
     "/etc/passwd is not an FMU", {}),
    ("export-ssd-text", ["export", "{d}/text_fmu.ssd", "--out", "{out}.ssp"], 2, "text.fmu is not an FMU", {}),
    ("export-ssd-uri", ["export", "{d}/uri_fmu.ssd", "--out", "{out}.ssp"], 2, "a URI (scheme 'file') is not supported",
     {}),
    # the master reads a system on disk relative to it as written (../ and links: SSP's relative
    # URIs), never an absolute path
    ("run-ssd-parent", ["run", "{d}/parent_fmu.ssd", "--out", "{out}", "--stop-time", "0.01"], 0, "", {}),
    ("run-ssd-absolute", ["run", "{d}/absolute_fmu.ssd", "--out", "{out}"], 2, "is an absolute path", {}),
    ("run-ssd-symlink", ["run", "{d}/symlink_fmu.ssd", "--out", "{out}", "--stop-time", "0.01"], 0, "", {}),
    ("run-ssd-parent-ssv", ["run", "{d}/parent_ssv.ssd", "--out", "{out}"], 2, "outside.ssv: file: cannot be read", {}),
    ("run-ssd-uri", ["run", "{d}/uri_fmu.ssd", "--out", "{out}"], 2, "a URI (scheme 'file') is not supported", {}),
    ("run-ssp-file-uri", ["run", "{d}/uri_fmu.ssp", "--out", "{out}"], 2, "a URI (scheme 'file') is not supported",
     {}),
    ("param-set-malformed", [*RUN, "--parameter-set", "{d}/malformed.ssv"], 2, "is not well-formed", {}),
    ("param-set-dev-zero", [*RUN, "--parameter-set", "/dev/zero"], 2, "a device file", {}),
    ("param-set-fifo", [*RUN, "--parameter-set", "{d}/fifo.fmu"], 2, "not a regular file", {}),
    ("param-set-over-limit", [*RUN, "--parameter-set", "{d}/big.ssd"], 2, "max_xml_bytes = 4096 ",
     _lowered("max_xml_bytes", "4096")),
    # ---- runs that start and fail (exit 1): the component, the time and the reason
    ("plant-leaves-workspace", [*RUN, "--stop-time", "0.03",
                                *_p("plant.dist_pulse_fx=1e7", "plant.dist_pulse_duration=1",
                                    "plant.dist_pulse_start=0.01")], 1, "cannot reach", {}),
    ("ssp-runs", ["run", "{d}/good.ssp", "--out", "{out}", "--stop-time", "0.01"], 0, "RMS tracking error", {}),
]


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str]) -> Iterator[Callable[[list[str], dict[str, str]], tuple[int, str]]]:
    """main(argv) in process with an environment; (exit code, stdout + stderr). Restores the
    signal handlers main() installs."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

    def call(argv: list[str], env: dict[str, str]) -> tuple[int, str]:
        old = {k: os.environ.get(k) for k in env}
        os.environ.update(env)
        try:
            code = main(argv)
        finally:
            for k, v in old.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        captured = capsys.readouterr()
        return code, captured.err + captured.out

    yield call
    for s, h in saved.items():
        signal.signal(s, h)


@pytest.fixture(scope="module")
def places(data: Path, fmu_dir: Path) -> Iterator[dict[str, str]]:
    """Folders in a given state: one locked by another holder, ones holding earlier results."""
    locked = data / "locked"
    done = data / "done"
    done.mkdir()
    (done / "results.csv").write_text("time\n0.0\n")
    (done / "metrics.json").write_text('{"status": "completed"}\n')
    done_cmp = data / "done_cmp"
    done_cmp.mkdir()
    (done_cmp / "comparison.md").write_text("# earlier\n")
    lock = DirLock(locked, "run").acquire()
    yield {"locked": str(locked), "done": str(done), "done_cmp": str(done_cmp)}
    lock.release()


@pytest.mark.parametrize(("argv", "code", "fragment", "env"), [p[1:] for p in CLI_PROBES],
                         ids=[p[0] for p in CLI_PROBES])
def test_cli_probe(cli: Any, data: Path, fmu_dir: Path, places: dict[str, str], tmp_path: Path,
                   argv: list[str], code: int, fragment: str, env: dict[str, str]) -> None:
    out = tmp_path / "out"
    subs = {"fmu": str(fmu_dir), "d": str(data), "out": str(out), **places}
    args = [a.format(**subs) for a in argv]
    got, text = cli(args, env)
    assert "Traceback" not in text, text
    assert got == code, text
    assert fragment in text, text
    if code == 2 and "{out}" in " ".join(argv):
        assert not out.exists(), f"{out} created by a refused run"


def test_the_corpus_has_at_least_100_probes() -> None:
    assert len(CLI_PROBES) + len(FMI_PROBES) >= 100


def test_earlier_results_are_untouched_by_refusals(cli: Any, places: dict[str, str], fmu_dir: Path) -> None:
    before = (Path(places["done"]) / "results.csv").read_text()
    cli(["run", "rose-ctc", "--fmu-dir", str(fmu_dir), "--out", places["done"], "--param", "plant.m_a1=-1"], {})
    assert (Path(places["done"]) / "results.csv").read_text() == before


# ------------------------------------------------------------------------------ FMI calls
def _slave(model: str) -> Any:
    from rapm_cosim.fmu.components import COMPONENTS
    from rapm_cosim.fmu.slave import ComponentSlave

    cls = type(model, (ComponentSlave,), {"component_class": COMPONENTS[model]})
    return cls(instance_name="probe")


def _vr(slave: Any, name: str) -> int:
    """The value reference of ``name``: the one the slave registered it under (pythonfmu's
    ``vars``, what its modelDescription.xml declares)."""
    return next(vr for vr, v in slave.vars.items() if v.name == name)


def _ready(model: str = "RapmPlant") -> Any:
    s = _slave(model)
    s.setup_experiment(0.0, None, None)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    return s


def _fmi_outcome(fn: Callable[[], Any]) -> tuple[str, str]:
    from rapm_cosim.fmu.slave import FmiCallRefused

    try:
        result = fn()
    except FmiCallRefused as exc:
        return "refused", str(exc)
    if result is False:
        return "discard", ""
    return "ok", ""


def _step_log(slave: Any, t: float, h: float) -> tuple[str, str]:
    ok = slave.do_step(t, h)
    text = " ".join(str(m) for m in getattr(slave, "log_queue", []))
    return ("ok" if ok else "discard"), text


FMI_PROBES: list[tuple[str, Callable[[], tuple[str, str]], str, str]] = [
    ("step-before-init", lambda: _step_log(_slave("RapmPlant"), 0.0, 1e-3), "discard", "called in instantiated mode"),
    ("setup-after-init", lambda: _fmi_outcome(lambda: _ready().setup_experiment(0.0, None, None)), "refused",
     "fmi2SetupExperiment called in stepping mode"),
    ("setup-nan-start", lambda: _fmi_outcome(lambda: _slave("RapmPlant").setup_experiment(math.nan, None, None)),
     "refused", "is not finite"),
    ("exit-before-enter", lambda: _fmi_outcome(lambda: _slave("RapmPlant").exit_initialization_mode()), "refused",
     "fmi2ExitInitializationMode called in instantiated mode"),
    ("enter-twice", lambda: _fmi_outcome(lambda: (s := _slave("RoseTrajectory"), s.enter_initialization_mode(),
                                                  s.enter_initialization_mode())), "refused",
     "fmi2EnterInitializationMode called in initialization mode"),
    ("set-output", lambda: _fmi_outcome(lambda: (s := _slave("RapmPlant"), s.set_real([_vr(s, "x")], [1.0]))),
     "refused", "x is an output"),
    ("unknown-value-reference", lambda: _fmi_outcome(lambda: _slave("RapmPlant").set_real([999999], [1.0])),
     "refused", "no variable has value reference 999999"),
    ("wrong-type", lambda: _fmi_outcome(lambda: (s := _slave("RapmPlant"),
                                                 s.set_real([_vr(s, "substeps")], [1.0]))), "refused", "not a Real"),
    ("get-unknown-vr", lambda: _fmi_outcome(lambda: _slave("RoseTrajectory").get_real([424242])), "refused",
     "424242"),
    ("bad-parameter-at-init", lambda: _fmi_outcome(lambda: (s := _slave("RapmPlant"),
                                                            s.set_real([_vr(s, "m_a1")], [-1.0]),
                                                            s.setup_experiment(0.0, None, None),
                                                            s.enter_initialization_mode())), "refused", "m_a1"),
    ("step-h-mismatch", lambda: _step_log(_ready("CtcController"), 0.0, 1.5e-3), "discard",
     "an integer multiple of the controller's sample period"),
    ("state-garbage", lambda: _fmi_outcome(lambda: _ready()._set_fmu_state(b"garbage")), "refused",
     "not an FMU state"),
    ("state-other-model", lambda: _fmi_outcome(lambda: _ready()._set_fmu_state(_ready("RoseTrajectory")
                                                                               ._get_fmu_state())), "refused",
     "a state of RoseTrajectory"),
    ("set-after-terminate", lambda: _fmi_outcome(lambda: (s := _ready(), s.terminate(),
                                                          s.set_real([_vr(s, "tau_a1")], [1.0]))), "refused",
     "after fmi2Terminate"),
    ("step-after-terminate", lambda: _step_log((s := _ready(), s.terminate())[0], 0.0, 1e-3), "discard",
     "terminated mode"),
    ("nan-torque-step", lambda: _step_log((s := _ready(), s.set_real([_vr(s, "tau_a1")], [math.nan]))[0], 0.0,
                                          1e-3), "discard", "RapmPlant at t = 0.0 s"),
    ("fixed-parameter-after-init", lambda: _fmi_outcome(lambda: (s := _ready(),
                                                                 s.set_integer([_vr(s, "substeps")], [2]))),
     "refused", "substeps"),
    ("good-step", lambda: _step_log(_ready(), 0.0, 1e-3), "ok", ""),
]


@pytest.mark.parametrize(("probe", "outcome", "fragment"), [p[1:] for p in FMI_PROBES],
                         ids=[p[0] for p in FMI_PROBES])
def test_fmi_probe(probe: Callable[[], tuple[str, str]], outcome: str, fragment: str) -> None:
    got, text = probe()
    assert got == outcome, text
    assert fragment in text, text



# ------------------------------------------------------------------------------ issue 17: messages
@pytest.mark.parametrize(("command", "argv", "kept"), [
    ("_cmd_build", ["build", "--out", "{tmp}/fmus"], False),
    ("_cmd_check_swap", ["check-swap", "a.fmu", "b.fmu"], False),
    ("_cmd_export", ["export", "rose-ctc", "--out", "{tmp}/x.ssp"], False),
    ("_cmd_run", ["run", "rose-ctc", "--out", "{tmp}/o"], True),
])
def test_an_interrupted_command_says_rows_are_kept_only_if_it_writes_rows(cli: Any, monkeypatch: pytest.MonkeyPatch,
                                                                        tmp_path: Path, command: str,
                                                                        argv: list[str], kept: bool) -> None:
    import rapm_cosim.app.cli as cli_module
    from rapm_cosim.common.errors import Interrupted

    def interrupted(args: Any) -> int:
        raise Interrupted(signal.SIGTERM)

    monkeypatch.setattr(cli_module, command, interrupted)
    code, text = cli([a.format(tmp=tmp_path) for a in argv], {})
    assert code == 143, text
    assert "interrupted (SIGTERM)" in text
    assert ("the rows so far are kept" in text) is kept, text


def test_a_run_that_never_started_does_not_say_partial_results_are_kept(cli: Any, data: Path, fmu_dir: Path,
                                                                        tmp_path: Path) -> None:
    for fmu in ("bad_binary.fmu", "no_resources.fmu", "no_binary.fmu"):
        out = tmp_path / fmu
        code, text = cli(["run", "rose-ctc", "--fmu-dir", str(fmu_dir), "--fmu", f"plant={data / fmu}",
                          "--out", str(out)], {})
        assert code == 2, text
        assert "partial results kept" not in text, text
        assert "rapm_cosim_fmus_" not in text and "/tmp/" not in text.replace(str(tmp_path), ""), text
        assert not out.exists(), f"{out}: a run that never started left files behind"
