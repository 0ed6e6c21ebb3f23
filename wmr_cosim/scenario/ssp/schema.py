"""SSP 1.0: names, namespaces, schema validation and safe XML parsing (export and import)."""

from __future__ import annotations

import logging
import zipfile
from pathlib import Path

from lxml import etree

from wmr_cosim.engine.archive import ArchiveError, ArchiveLimits, UnsafeArchiveError, check_archive
from wmr_cosim.errors import ScenarioError

log = logging.getLogger(__name__)


NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
    "ssb": "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary",
}


OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"


WMR_NS = "urn:wmr-cosim:ssp-annotation:1"


OSP_ANNOTATION = "com.opensimulationplatform"


WMR_ANNOTATION = "org.wmr-cosim.scenario"


SSD_NAME = "SystemStructure.ssd"


FMU_TYPE = "application/x-fmu-sharedlibrary"


PARAMETER_SET_TYPE = "application/x-ssp-parameter-set"


PARAMETER_MAPPING_TYPE = "application/x-ssp-parameter-mapping"


# The name of every parameter set the export writes (one per component): importers that
# collect parameter sets by name across components (Ecos, libcosim) then see ONE set that
# configures the whole system; Ecos applies bindings only through a named set
# (``EcosSimulation.init(parameter_set=PARAMETER_SET_NAME)``).
PARAMETER_SET_NAME = "scenario"


# an archive that unpacks to more than this is refused (a zip bomb, or not an SSP of FMUs)
MAX_UNPACKED_BYTES = 4 * 1024**3
MAX_XML_BYTES = 64 * 1024**2  # an SSD, SSV or SSM is read whole into memory: at most this


def open_checked_ssp(path: Path) -> zipfile.ZipFile:
    """An SSP archive after the checks every archive gets (:mod:`wmr_cosim.engine.archive`).

    Escaping names, links, duplicate entries (a second SystemStructure.ssd would win), zip
    bombs and absurd sizes are refused with a ScenarioError naming the file, before anything
    is read.
    """
    try:
        check_archive(path, limits=ArchiveLimits(max_total_size=MAX_UNPACKED_BYTES))
    except UnsafeArchiveError as err:
        why = err.reason.removeprefix("refused: ")
        raise ScenarioError(
            f"unsafe archive entry or size ({why}); the SSP archive is refused", file=path
        ) from None
    except ArchiveError as err:
        raise ScenarioError(f"cannot open the SSP archive: {err.reason}", file=path) from None
    try:
        return zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as err:
        raise ScenarioError(f"cannot open the SSP archive: {err}", file=path) from None


def read_xml_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, path: Path) -> bytes:
    """An XML entry of an SSP, whole, if it is not larger than :data:`MAX_XML_BYTES`."""
    if info.file_size > MAX_XML_BYTES:
        raise ScenarioError(
            f"{info.filename} unpacks to {info.file_size} bytes, more than the limit of "
            f"{MAX_XML_BYTES} for an XML file of an SSP",
            file=path,
        )
    return zf.read(info)


BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")


def qname(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _schema_dir() -> Path:
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "ssp" / "schema"


_SCHEMAS: dict[str, etree.XMLSchema] = {}


def _schema(name: str) -> etree.XMLSchema:
    if name not in _SCHEMAS:
        path = _schema_dir() / name
        _SCHEMAS[name] = etree.XMLSchema(etree.parse(str(path)))
    return _SCHEMAS[name]


def schema_errors(root: etree._Element) -> list[str]:
    """SSP 1.0 schema violations of a parsed SSD, SSV or SSM document (empty: valid).

    Parameter sets and mappings embedded in an SSD are validated against their own schemas
    too: the SSD schema admits them without checking (``processContents="lax"``).
    """
    kind = etree.QName(root).localname
    schema_file = {
        "SystemStructureDescription": "SystemStructureDescription.xsd",
        "ParameterSet": "SystemStructureParameterValues.xsd",
        "ParameterMapping": "SystemStructureParameterMapping.xsd",
    }.get(kind)
    if schema_file is None or etree.QName(root).namespace not in NS.values():
        return [f"root element {root.tag} is not an SSP 1.0 SSD, SSV or SSM document"]
    schema = _schema(schema_file)
    errors = []
    if not schema.validate(root):
        errors += [f"line {e.line}: {e.message}" for e in schema.error_log]
    if kind == "SystemStructureDescription":
        for path in (
            "//ssd:ParameterValues/ssv:ParameterSet",
            "//ssd:ParameterMapping/ssm:ParameterMapping",
        ):
            for inline in root.xpath(path, namespaces=NS):
                errors += schema_errors(etree.fromstring(etree.tostring(inline)))
    return errors


def validate_ssd(source: str | Path | bytes) -> list[str]:
    """Schema errors of the SSD in an ``.ssp`` archive, in an ``.ssd`` file, or given as bytes."""
    if isinstance(source, bytes):
        data = source
    else:
        path = Path(source)
        if path.suffix.lower() == ".ssp":
            with open_checked_ssp(path) as zf:  # the archive checks of the loader
                try:
                    info = zf.getinfo(SSD_NAME)
                except KeyError:
                    raise ScenarioError(f"no {SSD_NAME} in the SSP", file=path) from None
                data = read_xml_member(zf, info, path)
        else:
            data = path.read_bytes()
    return schema_errors(parse_xml(data, "SystemStructure.ssd"))


def parse_xml(data: bytes, what: str, file: Path | None = None) -> etree._Element:
    # untrusted input: no entity expansion, no DTD or network access
    parser = etree.XMLParser(
        resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False
    )
    try:
        return etree.fromstring(data, parser)
    except etree.XMLSyntaxError as err:
        raise ScenarioError(f"{what} is not well-formed XML: {err}", file=file) from None
