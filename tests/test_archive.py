"""Archives are untrusted input: wmr_cosim.engine.archive refuses unsafe ones before writing.

Each unsafe archive is made here with zipfile: entries that escape the extraction folder
(``../``, absolute paths, drive letters, backslashes), symbolic links and other special files,
duplicates, zip bombs (absurd total size or compression ratio), and an entry whose header
lies about its size. The master uses the same checks for FMUs (``check()`` already refuses).
"""

from __future__ import annotations

import pickle
import stat
import tempfile
import zipfile
from pathlib import Path

import pytest

from wmr_cosim.engine.archive import (
    ArchiveError,
    ArchiveLimits,
    UnsafeArchiveError,
    check_archive,
    safe_extract,
)
from wmr_cosim.engine.master import CoSimulation, InstanceSpec
from wmr_cosim.engine.sources import Constant
from wmr_cosim.errors import FMULoadError, WmrCosimError


def make_zip(path: Path, entries: list[tuple[str | zipfile.ZipInfo, bytes]]) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in entries:
            zf.writestr(name, data)
    return path


def special(name: str, mode: int, data: bytes = b"") -> tuple[zipfile.ZipInfo, bytes]:
    info = zipfile.ZipInfo(name)
    info.create_system = 3  # Unix
    info.external_attr = mode << 16
    return info, data


GOOD = [("modelDescription.xml", b"<x/>"), ("resources/a.txt", b"hello")]


@pytest.mark.filterwarnings("ignore:Duplicate name")
@pytest.mark.parametrize(
    ("entry", "problem"),
    [
        (("../escape.txt", b"x"), "'..' component"),
        (("resources/../../escape.txt", b"x"), "'..' component"),
        (("/tmp/abs.txt", b"x"), "absolute path"),
        (("C:/windows/abs.txt", b"x"), "colon"),
        (("..\\escape.txt", b"x"), "backslash"),
        (special("resources/link", stat.S_IFLNK | 0o777, b"/etc/passwd"), "symbolic link"),
        (special("resources/fifo", stat.S_IFIFO | 0o644), "special file"),
        (special("resources/dev", stat.S_IFCHR | 0o644), "special file"),
        (("resources/a.txt", b"again"), "appears twice"),
    ],
)
def test_unsafe_entries_are_refused_before_anything_is_written(tmp_path, entry, problem):
    # the bad entry comes last, after good ones: still nothing may be written
    archive = make_zip(tmp_path / "bad.zip", [*GOOD, entry])
    dest = tmp_path / "out" / "unzipped"
    with pytest.raises(UnsafeArchiveError, match=problem) as info:
        safe_extract(archive, dest)
    assert str(archive) in str(info.value) and "refused" in str(info.value)
    assert info.value.entry is not None
    assert not (tmp_path / "out").exists()  # not even the destination folder
    assert not (tmp_path / "escape.txt").exists() and not Path("/tmp/abs.txt").exists()
    with pytest.raises(UnsafeArchiveError, match=problem):
        check_archive(archive)


def test_a_good_archive_is_extracted_with_the_executable_bit_kept(tmp_path):
    entries = [*GOOD, special("binaries/linux64/x.so", stat.S_IFREG | 0o755, b"\x7fELF")]
    entries.append(("resources/", b""))  # an explicit folder entry
    archive = make_zip(tmp_path / "good.zip", entries)
    dest = safe_extract(archive, tmp_path / "unzipped")
    assert (dest / "resources" / "a.txt").read_bytes() == b"hello"
    assert (dest / "binaries" / "linux64" / "x.so").stat().st_mode & 0o100
    assert not (dest / "resources" / "a.txt").stat().st_mode & 0o100
    assert [i.filename for i in check_archive(archive)][:2] == [n for n, _ in GOOD]


def test_skipped_entries_are_checked_but_not_written(tmp_path):
    entries = [*GOOD, ("binaries/win64/m.dll", b"MZ"), ("binaries/linux64/m.so", b"ELF")]
    archive = make_zip(tmp_path / "a.fmu", entries)
    dest = safe_extract(archive, tmp_path / "out", skip=lambda n: n.startswith("binaries/win64/"))
    written = sorted(str(p.relative_to(dest)) for p in dest.rglob("*") if p.is_file())
    assert written == ["binaries/linux64/m.so", "modelDescription.xml", "resources/a.txt"]
    # skipping is not a way around the checks: an unsafe entry is refused even if skipped
    bad = make_zip(tmp_path / "b.fmu", [*GOOD, ("binaries/../../escape", b"x")])
    with pytest.raises(UnsafeArchiveError, match="'..' component"):
        safe_extract(bad, tmp_path / "out2", skip=lambda n: n.startswith("binaries/"))
    assert not (tmp_path / "out2").exists()


def test_zip_bomb_by_ratio_is_refused(tmp_path):
    # 20 MB of zeros deflate to ~20 kB: a ratio of ~1000 (the limit), here set lower
    archive = make_zip(tmp_path / "bomb.zip", [("resources/zeros.bin", bytes(20_000_000))])
    with pytest.raises(UnsafeArchiveError, match="ratio"):
        safe_extract(archive, tmp_path / "out", limits=ArchiveLimits(max_ratio=100.0))
    assert not (tmp_path / "out").exists()
    # small files may compress as well as they like
    small = make_zip(tmp_path / "small.zip", [("resources/zeros.bin", bytes(100_000))])
    safe_extract(small, tmp_path / "small", limits=ArchiveLimits(max_ratio=2.0))


def test_absurd_total_size_and_entry_count_are_refused(tmp_path):
    archive = make_zip(tmp_path / "big.zip", [(f"resources/{i}.bin", bytes(600)) for i in range(5)])
    with pytest.raises(UnsafeArchiveError, match="more than 2000 bytes uncompressed"):
        safe_extract(archive, tmp_path / "out", limits=ArchiveLimits(max_total_size=2000))
    with pytest.raises(UnsafeArchiveError, match="5 entries, more than the limit of 4"):
        check_archive(archive, limits=ArchiveLimits(max_entries=4))
    assert not (tmp_path / "out").exists()


def test_a_header_that_lies_about_the_size_fails_and_leaves_nothing(tmp_path):
    payload = b"A" * 5000
    archive = make_zip(tmp_path / "liar.zip", [*GOOD, ("resources/big.bin", payload)])
    data = bytearray(archive.read_bytes())
    # declare 100 bytes instead of 5000 in the local and the central header of the last entry
    local = data.rfind(b"PK\x03\x04")
    central = data.rfind(b"PK\x01\x02")
    data[local + 22 : local + 26] = (100).to_bytes(4, "little")
    data[central + 24 : central + 28] = (100).to_bytes(4, "little")
    archive.write_bytes(bytes(data))
    check_archive(archive)  # the directory itself looks harmless
    dest = tmp_path / "out"
    with pytest.raises(ArchiveError, match="liar.zip"):
        safe_extract(archive, dest)
    assert not dest.exists()  # the two good entries written before were removed again


def test_not_a_zip_missing_and_non_empty_destination(tmp_path):
    text = tmp_path / "text.zip"
    text.write_text("not a zip")
    with pytest.raises(ArchiveError, match="not a ZIP archive"):
        check_archive(text)
    with pytest.raises(ArchiveError, match="no such file"):
        safe_extract(tmp_path / "missing.zip", tmp_path / "out")
    archive = make_zip(tmp_path / "good.zip", GOOD)
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "keep.txt").write_text("mine")
    with pytest.raises(ArchiveError, match="not an empty folder"):
        safe_extract(archive, tmp_path / "busy")
    assert (tmp_path / "busy" / "keep.txt").read_text() == "mine"
    safe_extract(archive, tmp_path / "empty_ok")  # does not exist yet: created


def test_archive_errors_are_user_errors_and_survive_pickling(tmp_path):
    archive = make_zip(tmp_path / "bad.zip", [("../x", b"")])
    with pytest.raises(UnsafeArchiveError) as info:
        check_archive(archive)
    err = info.value
    assert isinstance(err, WmrCosimError)
    again = pickle.loads(pickle.dumps(err))  # an isolated run sends it across processes
    assert type(again) is UnsafeArchiveError
    assert (str(again), again.path, again.entry, again.reason) == (
        str(err),
        err.path,
        err.entry,
        err.reason,
    )


# --- through the master: FMUs are archives too ------------------------------------------------


def doctored_fmu(src: Path, dst: Path, extra: tuple[str | zipfile.ZipInfo, bytes]) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            zout.writestr(item, zin.read(item.filename))
        zout.writestr(*extra)
    return dst


@pytest.mark.parametrize(
    ("extra", "problem"),
    [
        (("../../escape.txt", b"pwned"), "'..' component"),
        (special("resources/evil", stat.S_IFLNK | 0o777, b"/etc"), "symbolic link"),
    ],
)
def test_master_refuses_an_unsafe_fmu_at_check_time(
    helper_fmus, tmp_path, monkeypatch, extra, problem
):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    fmu = doctored_fmu(helper_fmus["tst_integrator"], tmp_path / "evil.fmu", extra)
    sim = CoSimulation(
        [InstanceSpec("integ", fmu)],
        [],
        sources={"integ.u": Constant(1.0)},
        stop_time=0.5,
        base_step=0.1,
    )
    with pytest.raises(FMULoadError, match=f"evil.fmu: refused: entry .*{problem}"):
        sim.check()
    with pytest.raises(FMULoadError, match=problem):
        sim.run()
    assert list(tmp.iterdir()) == []  # nothing extracted, nothing left
    assert not (tmp_path.parent / "escape.txt").exists()
