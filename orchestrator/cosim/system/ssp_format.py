"""The SSP 1.0 vocabulary that the reader and the writer share: namespaces, file and
annotation names, MIME types, and how FMI types map to SSP types (docs/ssp.md)."""

from __future__ import annotations

from xml.etree import ElementTree as ET

__all__ = ["ANNOTATION_TYPE", "FMU_MIME", "NS", "OSP_ANNOTATION_TYPE", "PARAMETER_SET_MIME",
           "SSD_NAME", "SSV_TYPES", "qname", "ssp_type", "tag_label"]

#: XML namespaces of SSP 1.0 and of our annotations.
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "qf": "urn:quadfmu:ssp:1",
}
#: ``type`` of our ``ssc:Annotation`` elements.
ANNOTATION_TYPE = "org.quadfmu"
#: libcosim's (Open Simulation Platform) annotation type; its step is read if present.
OSP_ANNOTATION_TYPE = "com.opensimulationplatform"
#: The default SSD of an archive.
SSD_NAME = "SystemStructure.ssd"
#: ``type`` of a component that is an FMU.
FMU_MIME = "application/x-fmu-sharedlibrary"
#: ``type`` of a parameter binding that is an SSV parameter set.
PARAMETER_SET_MIME = "application/x-ssp-parameter-set"
#: The value types of an SSV parameter (and of a connector, with Enumeration and Binary).
SSV_TYPES = ("Real", "Integer", "Boolean", "String")

for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)


def qname(prefix: str, local: str) -> str:
    """``{namespace}local`` of a prefix of :data:`NS`."""
    return f"{{{NS[prefix]}}}{local}"


def tag_label(tag: str) -> str:
    """``{ns}local`` as ``prefix:local`` for messages."""
    if tag.startswith("{"):
        uri, _, local = tag[1:].partition("}")
        for prefix, known in NS.items():
            if known == uri:
                return f"{prefix}:{local}"
        return f"{{{uri}}}{local}"
    return tag


def ssp_type(fmi_type: str) -> str:
    """The SSP type of an FMI type: Enumeration is carried as Integer (as the master
    carries it), the others keep their name."""
    return "Integer" if fmi_type == "Enumeration" else fmi_type
