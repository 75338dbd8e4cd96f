"""DJI-style XMP packets of the survey photos (``drone-dji`` namespace).

DJI drones write, besides EXIF GPS, an XMP packet whose ``rdf:Description`` carries
attributes such as ``drone-dji:AbsoluteAltitude="+116.56"``, ``RelativeAltitude``, and the
gimbal and aircraft angles ``GimbalYawDegree`` / ``GimbalPitchDegree`` / ``GimbalRollDegree``
and ``FlightYawDegree`` / ``FlightPitchDegree`` / ``FlightRollDegree`` (degrees, yaw clockwise
from north, pitch -90 = nadir; see :mod:`virtr.survey.attitude`). Values are signed decimal
strings with two decimals, as DJI writes them.

Example:
    >>> pkt = dji_xmp_packet({"RelativeAltitude": 40.0, "GimbalPitchDegree": -90.0})
    >>> b'drone-dji:RelativeAltitude="+40.00"' in pkt, b'GimbalPitchDegree="-90.00"' in pkt
    (True, True)
"""

from __future__ import annotations

import math

from virtr.core.errors import InputError
from virtr.io.exif import DJI_XMP_TAGS

DJI_NS = "http://www.dji.com/drone-dji/1.0/"
"""XML namespace of DJI's drone tags."""

DJI_TAGS = DJI_XMP_TAGS
"""The tags virtr writes, in DJI's order: those :func:`virtr.io.exif.read_dji_xmp` reads."""


def dji_xmp_packet(values: dict[str, float], make: str = "DJI", model: str = "virtr twin") -> bytes:
    """A UTF-8 XMP packet with ``drone-dji:`` attributes for ``values`` (tag -> number).

    Raises:
        InputError: an unknown tag or a non-finite value.
    """
    attrs = []
    for tag, v in values.items():
        if tag not in DJI_TAGS:
            raise InputError(f"unknown DJI XMP tag {tag!r}; use one of {', '.join(DJI_TAGS)}")
        if not math.isfinite(float(v)):
            raise InputError(f"DJI XMP tag {tag} must be finite, got {v!r}")
        attrs.append(f'   drone-dji:{tag}="{float(v):+.2f}"')
    body = "\n".join(attrs)
    xml = (
        '<?xpacket begin="\ufeff" id="W5M0MpCehiHzreSzNTczkc9d"?>\n'
        '<x:xmpmeta xmlns:x="adobe:ns:meta/">\n'
        ' <rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#">\n'
        '  <rdf:Description rdf:about="" xmlns:tiff="http://ns.adobe.com/tiff/1.0/"\n'
        f'   xmlns:drone-dji="{DJI_NS}"\n'
        f'   tiff:Make="{_xml_escape(make)}" tiff:Model="{_xml_escape(model)}"\n'
        f"{body}/>\n"
        " </rdf:RDF>\n"
        "</x:xmpmeta>\n"
        '<?xpacket end="w"?>'
    )
    return xml.encode("utf-8")


def _xml_escape(s: str) -> str:
    return s.replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;").replace(">", "&gt;")
