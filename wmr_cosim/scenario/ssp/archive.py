"""SSP import, part 1: the archive as untrusted input (safe extraction of what the system uses)."""

from __future__ import annotations

import atexit
import posixpath
import re
import shutil
import stat
import urllib.parse
import zipfile
from pathlib import Path

from wmr_cosim.errors import ScenarioError
from wmr_cosim.scenario.ssp.schema import SSD_NAME, open_checked_ssp, read_xml_member


def _unsafe_reason(name: str, info: zipfile.ZipInfo | None = None) -> str | None:
    """Why a member name could escape the extraction folder (None: safe)."""
    if not name or "\x00" in name:
        return "empty name or NUL byte"
    normalized = name.replace("\\", "/")
    if normalized.startswith("/"):
        return "absolute path"
    first = normalized.split("/", 1)[0]
    if re.fullmatch(r"[A-Za-z]:.*", first):
        return "drive letter"
    if any(part == ".." for part in normalized.split("/")):
        return "'..' in the path"
    if info is not None and stat.S_ISLNK(info.external_attr >> 16):
        return "symbolic link"
    return None


class Package:
    """Where the SSD and the files it references come from: an archive or a folder."""

    def __init__(self, path: Path):
        self.path = path
        self.zip: zipfile.ZipFile | None = None
        if path.suffix.lower() == ".ssd":
            self.root = path.parent
            self.ssd_name = path.name
            return
        # the checks every archive gets, FMUs too: escaping names, links, duplicates (a
        # second SystemStructure.ssd would win), zip bombs
        self.zip = open_checked_ssp(path)
        self.members = {
            posixpath.normpath(info.filename.replace("\\", "/")): info
            for info in self.zip.infolist()
        }
        self.ssd_name = SSD_NAME

    def close(self) -> None:
        if self.zip is not None:
            self.zip.close()

    def resolve(self, uri: str, where: str) -> str:
        """A relative URI of the SSD as a normalized member path (checked)."""
        parsed = urllib.parse.urlsplit(uri)
        if parsed.scheme or parsed.netloc:
            raise ScenarioError(
                f"{uri!r}: only relative references inside the SSP are supported",
                file=self.path,
                field=where,
            )
        if parsed.fragment or not parsed.path:
            raise ScenarioError(
                f"{uri!r}: references to SSD fragments are not supported",
                file=self.path,
                field=where,
            )
        name = urllib.parse.unquote(parsed.path)
        reason = _unsafe_reason(name)
        normalized = posixpath.normpath(name.replace("\\", "/"))
        if reason or normalized.startswith("../") or normalized == "..":
            raise ScenarioError(
                f"{uri!r} points outside the SSP ({reason or 'escapes the folder'})",
                file=self.path,
                field=where,
            )
        if not self.exists(normalized):
            raise ScenarioError(f"{uri!r}: no such file in the SSP", file=self.path, field=where)
        return normalized

    def exists(self, name: str) -> bool:
        if self.zip is not None:
            return name in self.members
        return (self.root / name).is_file()

    def read(self, name: str) -> bytes:
        """An XML file of the package (SSD, SSV, SSM), whole: at most MAX_XML_BYTES."""
        if self.zip is not None:
            return read_xml_member(self.zip, self.members[name], self.path)
        return (self.root / name).read_bytes()

    def extract(self, name: str, dest: Path) -> Path:
        """The file ``name`` as a path on disk (copied out of an archive into ``dest``)."""
        if self.zip is None:
            return (self.root / name).resolve()
        target = (dest / name).resolve()
        if not target.is_relative_to(dest.resolve()):  # already excluded; belt and braces
            raise ScenarioError(f"unsafe archive entry {name!r}", file=self.path)
        if not target.exists():
            info = self.members[name]
            target.parent.mkdir(parents=True, exist_ok=True)
            written = 0
            with self.zip.open(info) as src, open(target, "wb") as out:
                # never more than the size the archive declares (checked against the limit)
                while chunk := src.read(1 << 20):
                    written += len(chunk)
                    if written > info.file_size:
                        out.close()
                        target.unlink()
                        raise ScenarioError(
                            f"archive entry {name!r} is larger than it declares", file=self.path
                        )
                    out.write(chunk)
        return target


EXTRACTED_FOLDERS: list[Path] = []


@atexit.register
def remove_extracted() -> None:
    """Remove the folders the SSP loader extracted FMUs to in this process.

    Registered with :mod:`atexit`; a process that ends with ``os._exit`` (the CLI, to skip
    pythonfmu's unload hooks) skips ``atexit`` and calls this first
    (:func:`wmr_cosim.api.end_process`): each ``run`` or ``info`` of an SSP left ~700 kB.
    """
    while EXTRACTED_FOLDERS:
        shutil.rmtree(EXTRACTED_FOLDERS.pop(), ignore_errors=True)
