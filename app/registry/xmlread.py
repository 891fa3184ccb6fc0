"""A robot description's XML (URDF, SRDF), read safely: decoded as XML says, no markup declaration (the vectors
of XML bombs and external-entity reads), a hardened lxml parse (no DTD, no entities, no network, depth ≤ 256)
checked again for a DTD or entity node, namespace prefixes that Gazebo extensions use undeclared read past, and
xacro refused (the service never evaluates it)."""

from __future__ import annotations

import codecs
import re

from lxml import etree

from ..errors import InvalidRobot

_BOMS = (
    (codecs.BOM_UTF32_BE, "utf-32-be"),
    (codecs.BOM_UTF32_LE, "utf-32-le"),  # before UTF-16 LE, whose BOM it starts with
    (codecs.BOM_UTF8, "utf-8"),
    (codecs.BOM_UTF16_BE, "utf-16-be"),
    (codecs.BOM_UTF16_LE, "utf-16-le"),
)
_DECLARED = re.compile(rb"""<\?xml\s[^>]*?encoding\s*=\s*["']([A-Za-z][A-Za-z0-9._-]{0,39})["']""")
_MARKUP = re.compile(r"<!--.*?-->|<!\[CDATA\[.*?\]\]>|<\?.*?\?>|<[!?]", re.DOTALL)  # complete ones, or an opener
_ROOT_TAG = re.compile(r"(?:\s|<\?.*?\?>|<!--.*?-->)*<robot(?=[\s/>])", re.DOTALL)  # the prolog, then the root's name
_PREFIXED = re.compile(r"[<\s]/?([A-Za-z_][\w.-]*):[A-Za-z_]")  # a prefixed element or attribute name (or text like it)
_MAX_UNDECLARED = 64  # undeclared prefixes declared for a document at most
UNDECLARED_NAMESPACE = "urn:kinserve:undeclared:"  # + the prefix: where an undeclared prefix's names are put
_REFUSED_DTD = (
    "URDF never needs a document type declaration (<!DOCTYPE or <!ENTITY), and it is refused "
    "because entities are how XML bombs and external-entity reads work"
)


def decode_urdf(data: str | bytes, what: str = "urdf") -> str:
    """URDF bytes → text: a BOM, else BOM-less UTF-16/32 from the first bytes (XML 1.0 Appendix F),
    else the XML declaration's ``encoding``, else UTF-8. Text is returned as it is, minus a BOM."""
    if isinstance(data, str):
        return data.removeprefix("\ufeff")
    encoding, start = "utf-8", 0
    for bom, name in _BOMS:
        if data.startswith(bom):
            encoding, start = name, len(bom)
            break
    else:
        head = data[:4].ljust(4, b"\x01")
        if head[:3] == b"\0\0\0":
            encoding = "utf-32-be"
        elif head[1:] == b"\0\0\0":
            encoding = "utf-32-le"
        elif head[0] == 0 and head[1] != 0:
            encoding = "utf-16-be"
        elif head[0] != 0 and head[1] == 0:
            encoding = "utf-16-le"
        elif declared := _DECLARED.match(data):
            label = declared.group(1).decode("ascii")
            try:
                encoding = codecs.lookup(label).name
            except LookupError:
                raise InvalidRobot(f"{what} declares encoding {label!r}, which is not a known text encoding") from None
            if encoding.startswith(("utf-16", "utf-32")):
                raise InvalidRobot(
                    f"{what} declares encoding {label!r} but its first bytes are ASCII-compatible, "
                    "not UTF-16/32 (a UTF-16/32 file starts with a byte order mark or with '<' as 2 or 4 bytes)"
                )
    try:
        return data[start:].decode(encoding)
    except (UnicodeDecodeError, LookupError) as exc:
        raise InvalidRobot(
            f"{what} is not valid {encoding} text: {exc} (a file in another encoding needs a byte order mark "
            'or an XML declaration naming it, e.g. <?xml version="1.0" encoding="ISO-8859-1"?>)'
        ) from None


def _declaration(text: str) -> str | None:
    """Where the first ``<!…`` markup that is not a comment or CDATA (a DOCTYPE, ENTITY… declaration)
    starts, as ``'<!DOCTYPE' at line 3``, or None.

    Comments, CDATA sections and processing instructions are skipped; elsewhere in well-formed XML
    a ``<`` can only open a tag, so this sees every declaration the parser would. Linear time: an
    unterminated comment, CDATA or instruction ends the scan (the parser refuses such a document)."""
    for match in _MARKUP.finditer(text):
        if match.end() - match.start() > 2:
            continue  # a complete comment, CDATA section or processing instruction
        rest = text[match.start() : match.start() + 20]
        if rest.startswith(("<?", "<!--", "<![CDATA[")):
            return None
        keyword = re.match(r"<!\s*([A-Za-z]{0,12})", rest)
        word = keyword.group(1) if keyword else ""
        return f"'<!{word}' at line {text.count(chr(10), 0, match.start()) + 1}"
    return None


def read_xml(data: str | bytes, what: str = "urdf") -> etree._Element:
    """A robot description's XML (URDF or SRDF: ``what``), decoded (:func:`decode_urdf`), with no markup
    declaration, parsed by :func:`_parse_xml`; 422 naming what is wrong."""
    decoded = decode_urdf(data, what)
    declaration = _declaration(decoded)
    if declaration is not None:
        raise InvalidRobot(f"{what} carries a markup declaration ({declaration}); {_REFUSED_DTD}")
    return _parse_xml(decoded, what)


def _parse_xml(text: str, what: str = "urdf") -> etree._Element:
    """Parse with no DTD, no entities, no network, the default depth limit; then make sure of it (``what``: the
    document's name in the messages: urdf, srdf)."""
    parser = etree.XMLParser(
        encoding="utf-8",  # the text was decoded already: a declared encoding must not re-decode it
        resolve_entities=False,
        no_network=True,
        load_dtd=False,
        dtd_validation=False,
        huge_tree=False,
        remove_comments=True,
        remove_pis=True,
    )
    try:
        data = text.encode("utf-8")
    except UnicodeEncodeError as exc:
        raise InvalidRobot(f"{what} is not valid Unicode text: {exc}") from None
    try:
        root = etree.fromstring(data, parser=parser)
    except etree.XMLSyntaxError as exc:
        declared = _declare_prefixes(text, exc)
        if declared is None:
            raise InvalidRobot(f"{what} is not well-formed XML: {exc}") from None
        try:
            root = etree.fromstring(declared.encode("utf-8"), parser=parser)
        except etree.XMLSyntaxError as again:
            raise InvalidRobot(f"{what} is not well-formed XML: {again}") from None
    info = root.getroottree().docinfo
    if (
        info.internalDTD is not None
        or info.externalDTD is not None
        or info.doctype
        or next(root.iter(etree.Entity), None) is not None
    ):
        raise InvalidRobot(f"{what} carries a document type declaration or entity; {_REFUSED_DTD}")
    xacro = _xacro(root)
    if xacro is not None:
        raise InvalidRobot(
            f"{what} is a xacro file, not {what.upper()} ({xacro}); the service never runs xacro, which evaluates the file's "
            "expressions: expand it first, on your machine (pip install xacro; xacro robot.urdf.xacro > robot.urdf), "
            "or load it with kinserve's Client.load_xacro(path, mappings=..., package_dirs=...)"
        )
    if root.tag != "robot":
        raise InvalidRobot(f"{what}: the root element must be <robot>; got <{root.tag}>")
    if not root.get("name"):
        raise InvalidRobot(f"{what}: <robot> needs a name attribute")
    return root


def _xacro(root: etree._Element) -> str | None:
    """What makes ``root`` a xacro document, with its line, or None: a ``<xacro:…>`` element or attribute, or a
    ``${…}`` / ``$(…)`` substitution in an attribute. (A declared ``xmlns:xacro`` alone is not: xacro's output
    keeps it.)"""
    for element in root.iter(etree.Element):
        qname = etree.QName(element)
        if element.prefix == "xacro" or "xacro" in (qname.namespace or ""):
            return f"<xacro:{qname.localname}> at line {element.sourceline}"
        for attr, value in element.attrib.items():
            if "xacro" in (etree.QName(attr).namespace or ""):
                return f"attribute xacro:{etree.QName(attr).localname} of <{qname.localname}> at line {element.sourceline}"
            if "${" in value or "$(" in value:
                return f"{value[:60]!r} in attribute {etree.QName(attr).localname!r} of <{qname.localname}> at line {element.sourceline}"
    return None


def _declare_prefixes(text: str, error: etree.XMLSyntaxError) -> str | None:
    """``text`` with a declaration on its root element for every namespace prefix it uses undeclared, when that is
    why it did not parse (``<sensor:camera>`` in Gazebo extensions: urdfdom reads past them, and so does the
    service, since it keeps only kinematic and inertial elements); else None."""
    if not any(entry.type_name == "NS_ERR_UNDEFINED_NAMESPACE" for entry in error.error_log):
        return None
    root = _ROOT_TAG.match(text)
    if root is None:
        return None
    used = set(_PREFIXED.findall(text)) - {"xml", "xmlns"}
    declared = set(re.findall(r"xmlns:([A-Za-z_][\w.-]*)\s*=", text[root.end() : text.find(">", root.end())]))
    missing = sorted(used - declared)[:_MAX_UNDECLARED]
    declarations = "".join(f' xmlns:{prefix}="{UNDECLARED_NAMESPACE}{prefix}"' for prefix in missing)
    return text[: root.end()] + declarations + text[root.end() :]
