"""Issue 17's last gaps: what copies or packs a system's files takes only files inside its folder
(links resolved), the master reads a system on disk relative to it as written (issue 28); what an extraction writes is counted as it streams, whatever the archive's
headers declare."""

from __future__ import annotations

import io
import os
import struct
import zipfile
import zlib
from pathlib import Path

import pytest

from rapm_cosim.common.archives import extract_bounded
from rapm_cosim.common.errors import LimitError
from rapm_cosim.master.errors import SspError
from rapm_cosim.master.ssp import Component, SystemDescription, contained_source, read_ssd, relative_source, write_ssd
from rapm_cosim.master.ssp.writer import linked_fmu_dir

_MiB = 1 << 20


# ------------------------------------------------------------------------------ paths
@pytest.fixture
def tree(tmp_path: Path) -> dict[str, Path]:
    """sys/ (the .ssd's folder) with a file, a link to it and a link out; outside/ beside it."""
    sys_dir, outside = tmp_path / "sys", tmp_path / "outside"
    (sys_dir / "sub").mkdir(parents=True)
    outside.mkdir()
    (sys_dir / "sub" / "A.fmu").write_bytes(b"inside")
    (outside / "B.fmu").write_bytes(b"outside")
    os.symlink(sys_dir / "sub" / "A.fmu", sys_dir / "in_link.fmu")
    os.symlink(outside / "B.fmu", sys_dir / "out_link.fmu")
    os.symlink(outside, sys_dir / "out_dir")
    return {"sys": sys_dir, "outside": outside}


@pytest.mark.parametrize("source", ["sub/A.fmu", "./sub/../sub/A.fmu", "in_link.fmu"])
def test_a_source_inside_the_folder_is_taken(tree: dict[str, Path], source: str) -> None:
    got = contained_source(source, tree["sys"], "s.ssd", "<c>")
    assert got == (tree["sys"] / "sub" / "A.fmu").resolve() and got.read_bytes() == b"inside"


@pytest.mark.parametrize(("source", "says"), [
    ("../outside/B.fmu", "outside the .ssd's folder"),
    ("sub/../../outside/B.fmu", "outside the .ssd's folder"),
    ("out_link.fmu", "through a symbolic link, outside the .ssd's folder"),
    ("out_dir/B.fmu", "through a symbolic link, outside the .ssd's folder"),
    ("{outside}/B.fmu", "outside the .ssd's folder"),
    ("file:///etc/passwd", "a URI (scheme 'file') is not supported"),
    ("http://example.com/B.fmu", "a URI (scheme 'http') is not supported"),
])
def test_a_source_outside_the_folder_is_refused_naming_it(tree: dict[str, Path], source: str, says: str) -> None:
    source = source.format(outside=tree["outside"])
    with pytest.raises(SspError, match="^s.ssd: <ssd:Component name=\"c\">: ") as info:
        contained_source(source, tree["sys"], "s.ssd", '<ssd:Component name="c">')
    assert says in str(info.value)
    if "URI" not in says:
        assert str(tree["sys"].resolve()) in str(info.value) and "B.fmu" in str(info.value)


@pytest.mark.parametrize("source", ["../outside/B.fmu", "sub/../../outside/B.fmu", "out_link.fmu", "out_dir/B.fmu"])
def test_the_master_reads_a_system_on_disk_relative_as_written(tree: dict[str, Path], source: str) -> None:
    got = relative_source(source, tree["sys"], "s.ssd", "<c>")
    assert got == (tree["outside"] / "B.fmu").resolve() and got.read_bytes() == b"outside"


@pytest.mark.parametrize(("source", "says"), [
    ("{outside}/B.fmu", "is an absolute path: give the path relative to the .ssd's folder"),
    ("file:///etc/passwd", "a URI (scheme 'file') is not supported"),
])
def test_the_master_refuses_uris_and_absolute_paths(tree: dict[str, Path], source: str, says: str) -> None:
    with pytest.raises(SspError, match="^s.ssd: <c>: ") as info:
        relative_source(source.format(outside=tree["outside"]), tree["sys"], "s.ssd", "<c>")
    assert says in str(info.value)


def test_parameter_files_are_read_relative_as_written(tree: dict[str, Path]) -> None:
    (tree["outside"] / "p.ssv").write_text('<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/'
                                           'SystemStructureParameterValues" version="1.0" name="p"/>')
    ssd = tree["sys"] / "s.ssd"
    write_ssd(SystemDescription("s", (Component("a", "sub/A.fmu"),)), ssd)
    text = ssd.read_text().replace("<ssd:Elements>", '<ssd:ParameterBindings><ssd:ParameterBinding '
                                   'source="../outside/p.ssv"/></ssd:ParameterBindings><ssd:Elements>')
    ssd.write_text(text)
    assert read_ssd(ssd).parameter_bindings[0].source == "../outside/p.ssv"


def test_write_ssd_refuses_a_source_the_reader_would_refuse(tree: dict[str, Path]) -> None:
    for source in (str(tree["outside"] / "B.fmu"), "../outside/B.fmu", "out_link.fmu"):
        system = SystemDescription("s", (Component("b", source),))
        with pytest.raises(SspError, match=r"<ssd:Component name=\"b\" .*outside the folder of .*link_fmus=True"):
            write_ssd(system, tree["sys"] / "s.ssd")
    assert not (tree["sys"] / "s.ssd").exists()


def test_write_ssd_links_the_fmus_from_outside_beside_the_file(tree: dict[str, Path]) -> None:
    other = tree["outside"] / "other"
    other.mkdir()
    (other / "B.fmu").write_bytes(b"another B")  # the same name, another file
    system = SystemDescription("s", (Component("a", str(tree["sys"] / "sub" / "A.fmu")),
                                     Component("b", str(tree["outside"] / "B.fmu")),
                                     Component("b2", str(tree["outside"] / "B.fmu")),  # the same file: one link
                                     Component("c", str(other / "B.fmu")),
                                     Component("d", "out_link.fmu")))
    ssd = write_ssd(system, tree["sys"] / "s.ssd", link_fmus=True)
    back = read_ssd(ssd)
    sources = {c.name: c.source for c in back.components}
    assert sources == {"a": "sub/A.fmu", "b": "s_fmus/B.fmu", "b2": "s_fmus/B.fmu", "c": "s_fmus/c_B.fmu",
                       "d": "s_fmus/B.fmu"}
    linked = linked_fmu_dir(ssd)
    assert linked == tree["sys"] / "s_fmus" and not linked.is_symlink()
    assert (linked / "B.fmu").read_bytes() == b"outside" and (linked / "c_B.fmu").read_bytes() == b"another B"
    assert not (linked / "B.fmu").is_symlink()
    assert os.stat(linked / "B.fmu").st_ino == os.stat(tree["outside"] / "B.fmu").st_ino  # a hard link
    for c in back.components:  # every source now passes the reader's rule
        contained_source(c.source, tree["sys"], str(ssd), c.name)
    # written again: the links are replaced, not written through
    (tree["outside"] / "B.fmu").unlink()
    (tree["outside"] / "B.fmu").write_bytes(b"rebuilt")
    write_ssd(system, ssd, link_fmus=True)
    assert (linked / "B.fmu").read_bytes() == b"rebuilt"
    assert sorted(p.name for p in linked.iterdir()) == ["B.fmu", "c_B.fmu"]  # no temporary left


def test_a_link_in_place_of_the_fmu_folder_is_refused(tree: dict[str, Path]) -> None:
    os.symlink(tree["outside"], tree["sys"] / "s_fmus")
    system = SystemDescription("s", (Component("b", str(tree["outside"] / "B.fmu")),))
    with pytest.raises(SspError, match="is a symbolic link"):
        write_ssd(system, tree["sys"] / "s.ssd", link_fmus=True)


# ------------------------------------------------------------------------------ extraction
def _lying_zip(path: Path, members: dict[str, bytes], declared: int, *, fix_crc: bool = True,
               patch_local: bool = True, method: int = zipfile.ZIP_DEFLATED) -> Path:
    """A zip whose central directory (and, with ``patch_local``, local headers) declare each
    member ``declared`` bytes long, whatever its data; the CRC of the first ``declared``
    bytes (``fix_crc``) so that a reader that stops there finds no error."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=method) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    raw = bytearray(buf.getvalue())
    with zipfile.ZipFile(io.BytesIO(bytes(raw))) as zf:
        infos = zf.infolist()
    cd = raw.find(b"PK\x01\x02")
    for info, data in zip(infos, members.values(), strict=True):
        crc = zlib.crc32(data[:declared]) if fix_crc else zlib.crc32(data)
        assert raw[cd:cd + 4] == b"PK\x01\x02"
        struct.pack_into("<I", raw, cd + 16, crc)
        struct.pack_into("<I", raw, cd + 24, declared)
        if patch_local:
            off = info.header_offset
            struct.pack_into("<I", raw, off + 14, crc)
            struct.pack_into("<I", raw, off + 22, declared)
        n, m, k = struct.unpack_from("<HHH", raw, cd + 28)
        cd += 46 + n + m + k
    path.write_bytes(bytes(raw))
    return path


def _written(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


@pytest.mark.parametrize("variant", [
    {}, {"patch_local": False}, {"method": zipfile.ZIP_STORED}, {"fix_crc": False},
], ids=["both-headers", "central-directory-only", "stored", "crc-of-all"])
def test_data_longer_than_declared_never_reaches_the_disk(tmp_path: Path, variant: dict) -> None:
    real = os.urandom(4096) * 1024  # 4 MiB of data, each member declared 100 bytes
    archive = _lying_zip(tmp_path / "lies.fmu", {"a.bin": real, "b/c.bin": real}, 100, **variant)
    with zipfile.ZipFile(archive) as zf:
        assert [i.file_size for i in zf.infolist()] == [100, 100]  # what the headers say
    dest = tmp_path / "out"
    try:
        extract_bounded(archive, dest, limit=200)
    except zipfile.BadZipFile as exc:  # the CRC of all the data, checked at the declared end
        assert not variant.get("fix_crc", True) and "Bad CRC-32" in str(exc)
    assert _written(dest) <= 200  # CPython's zipfile stops at the declared size
    if variant.get("fix_crc", True):
        assert (dest / "a.bin").read_bytes() == real[:100]


def test_the_count_stops_an_archive_whose_reader_would_not(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A zip reader that returned more than declared (not CPython's) is stopped at the cap:
    the bytes written are counted, not the headers believed."""
    archive = tmp_path / "a.fmu"
    with zipfile.ZipFile(archive, "w") as zf:
        for i in range(3):
            zf.writestr(f"m{i}.bin", b"x" * 1000)
    real_open = zipfile.ZipFile.open

    class Endless(io.RawIOBase):
        def readable(self) -> bool:
            return True

        def readinto(self, b) -> int:  # type: ignore[no-untyped-def]
            b[:] = b"y" * len(b)
            return len(b)

    def lying_open(self, name, mode="r", *args, **kwargs):  # type: ignore[no-untyped-def]
        if mode != "r":
            return real_open(self, name, mode, *args, **kwargs)
        return io.BufferedReader(Endless())

    monkeypatch.setattr(zipfile.ZipFile, "open", lying_open)
    dest = tmp_path / "out"
    with pytest.raises(LimitError, match=r"a.fmu: more than the 3000 bytes its headers declare extracted "
                                         r"\(at m0.bin\)") as info:
        extract_bounded(archive, dest, limit=3000)
    assert info.value.limit == "max_archive_bytes"
    assert _written(dest) <= 3000
    # without a declared size: the cap of the run, named with its environment variable
    monkeypatch.setenv("RAPM_COSIM_MAX_ARCHIVE_BYTES", str(5 * _MiB))
    with pytest.raises(LimitError, match=r"more than 5242880 bytes extracted \(at m0.bin\) exceeds the limit "
                                         r"max_archive_bytes = 5242880 \(raise it with the environment variable "
                                         r"RAPM_COSIM_MAX_ARCHIVE_BYTES\)"):
        extract_bounded(archive, tmp_path / "out2")
    assert _written(tmp_path / "out2") <= 5 * _MiB


def test_the_master_extraction_leaves_nothing_behind_at_the_cap(tmp_path: Path) -> None:
    from rapm_cosim.master import extraction

    small, archive = tmp_path / "b.fmu", tmp_path / "a.fmu"
    with zipfile.ZipFile(small, "w") as zf:
        zf.writestr("modelDescription.xml", b"<b/>")
    with zipfile.ZipFile(archive, "w") as zf:
        zf.writestr("modelDescription.xml", b"<x/>" * 100)
        zf.writestr("resources/big.bin", b"z" * 5000)
    other = extraction.acquire(small, "b")  # where this process extracts its FMUs, and what is there
    root = other.parent
    before = sorted(root.iterdir())
    with pytest.raises(LimitError, match=r"x.ssp!/a.fmu: more than the 1000 bytes its headers declare"):
        extraction.acquire(archive, "a", limit=1000, where="x.ssp!/a.fmu")
    assert sorted(root.iterdir()) == before  # nothing of the refused archive left beside the others
    folder = extraction.acquire(archive, "a", limit=5400)
    assert folder.parent == root and _written(folder) == 5400
    extraction.release(folder)
    extraction.release(other)


@pytest.mark.parametrize("name", ["../evil", "a/../../evil", "/abs", "c:x", "a\\b"])
def test_a_member_name_that_leaves_the_folder_is_refused(tmp_path: Path, name: str) -> None:
    archive = tmp_path / "a.fmu"
    with zipfile.ZipFile(archive, "w") as zf:
        zf.writestr(zipfile.ZipInfo(name), b"x")
    with pytest.raises(LimitError, match="is not extracted"):
        extract_bounded(archive, tmp_path / "d" / "out")
    assert not (tmp_path / "evil").exists() and not (tmp_path / "d" / "evil").exists()


def test_many_members_are_counted_in_all(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Many small members, each under every per-member check: the total written is capped."""
    archive = tmp_path / "many.fmu"
    with zipfile.ZipFile(archive, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for i in range(400):
            zf.writestr(f"m{i:03d}", os.urandom(64) * 64)  # 4 KiB each, 1.6 MB in all
    monkeypatch.setenv("RAPM_COSIM_MAX_ARCHIVE_BYTES", str(1 * _MiB))
    with pytest.raises(LimitError, match="max_archive_bytes"):
        extract_bounded(archive, tmp_path / "out")  # refused by the declared total first
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------------------ freeing
def test_a_pythonfmu_instance_freed_right_after_instantiation_logs_its_queue_first() -> None:
    """pythonfmu's fmi2FreeInstance logs the queued messages through a logger it has deleted
    (SIGSEGV as the heap lies: seen when a later component failed to load); the master makes
    one call without variables first, which logs them, and only for pythonfmu's FMUs."""
    from types import SimpleNamespace

    from rapm_cosim.master.instances import Instance

    for tool, expected in (("PythonFMU 0.7.0", ["getReal", "freeInstance"]), ("other", ["freeInstance"])):
        calls: list[str] = []
        fmu = SimpleNamespace(getReal=lambda vrs: calls.append("getReal") or [],
                              freeInstance=lambda: calls.append("freeInstance"),
                              terminate=lambda: calls.append("terminate"))
        inst = Instance.__new__(Instance)
        inst.fmu, inst.state, inst.env, inst.name = fmu, "instantiated", -1, "c"
        inst.plan = SimpleNamespace(model_description=SimpleNamespace(generationTool=tool))
        inst.close(release=False)
        assert calls == expected, tool


# ------------------------------------------------------------------------------ signals
def test_a_signal_that_surfaces_as_another_error_is_reported_as_the_signal(monkeypatch: pytest.MonkeyPatch,
                                                                            capsys: pytest.CaptureFixture[str]) -> None:
    """numpy's import turns the KeyboardInterrupt of a signal into an ImportError ("Importing
    the numpy C-extensions failed"): the command reports the signal (143), not an internal error."""
    import signal

    from rapm_cosim.app import cli

    def interrupted_import(args: object) -> int:
        try:
            signal.raise_signal(signal.SIGTERM)
        except KeyboardInterrupt as exc:
            raise ImportError("Importing the numpy C-extensions failed") from exc
        return 0

    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    monkeypatch.setattr(cli, "_cmd_run", interrupted_import)
    try:
        code = cli.main(["run", "rose-ctc", "--out", "never-made"])
    finally:
        for s, h in saved.items():
            signal.signal(s, h)
    err = capsys.readouterr().err
    assert code == 143 and "interrupted (SIGTERM)" in err and "internal error" not in err, err
