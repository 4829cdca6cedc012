"""A header scanner that reads the attributes the reader needs straight from a file's bytes.

pydicom's parser costs about 1 ms per file, more than reading the file; the reader needs ~45
top-level attributes, all plain ASCII text or binary numbers. :func:`scan_header` walks the
element headers of the common files (preamble and "DICM", explicit or implicit VR little
endian, native or encapsulated pixel data) and decodes only those attributes, exactly as
:class:`spinevtk.io.headers._HeaderValues` decodes pydicom's raw elements. Anything unusual
(no preamble, big endian, deflate, functional-group sequences, a wanted value that is not ASCII
or has an odd length, a VR pydicom would convert, damage of any kind) returns None, and the
caller reads the file with pydicom instead.
"""

from __future__ import annotations

import os
import struct

__all__ = ["scan_header", "ScannedHeader"]

_CHUNK = 16384
_MAX_DEPTH = 16  # nested sequences skipped; deeper is left to pydicom
_LONG_VRS = frozenset(
    (b"OB", b"OD", b"OF", b"OL", b"OV", b"OW", b"SQ", b"SV", b"UC", b"UN", b"UR", b"UT", b"UV")
)
_SHORT_VRS = frozenset(
    (
        b"AE",
        b"AS",
        b"AT",
        b"CS",
        b"DA",
        b"DS",
        b"DT",
        b"FD",
        b"FL",
        b"IS",
        b"LO",
        b"LT",
        b"PN",
        b"SH",
        b"SL",
        b"SS",
        b"ST",
        b"TM",
        b"UI",
        b"UL",
        b"US",
    )
)
_VR_NAMES = {code: code.decode("ascii") for code in _LONG_VRS | _SHORT_VRS}
_IMPLICIT_LE, _EXPLICIT_LE = "1.2.840.10008.1.2", "1.2.840.10008.1.2.1"
_ITEM, _ITEM_END, _SEQUENCE_END = 0xFFFEE000, 0xFFFEE00D, 0xFFFEE0DD
_UNDEFINED = 0xFFFFFFFF
_U16, _U32, _TAG = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<HH")
_EXPLICIT_HEAD, _IMPLICIT_HEAD = (
    struct.Struct("<I2sH"),
    struct.Struct("<II"),
)  # (tag, VR, length), (tag, length)
_PIXEL_DATA_SWAPPED = 0x00107FE0
_FLOAT_PIXELS_SWAPPED = (0x00087FE0, 0x00097FE0)
_SIZES = {code: struct.calcsize(code) for code in "HhIifd"}
_SINGLE = {code: struct.Struct("<" + code) for code in "HhIifd"}


class _Fallback(Exception):
    """The file needs pydicom."""


class ScannedHeader:
    """The wanted attributes of one file, with the interface of ``_HeaderValues``.

    Attributes
    ----------
    transfer_syntax : str
    media_sop_class : str
    pixel_offset : int or None
        Byte offset of native pixel values, None for encapsulated (compressed) data.
    size : int
        File size in bytes.
    """

    def __init__(self, values: dict, transfer_syntax: str, media_sop_class: str, pixel_offset, size: int):
        self._values = values
        self.transfer_syntax = transfer_syntax
        self.media_sop_class = media_sop_class
        self.pixel_offset = pixel_offset
        self.size = size

    def get(self, keyword: str):
        return self._values.get(keyword)

    def text(self, keyword: str) -> str:
        value = self._values.get(keyword)
        if value is None:
            return ""
        return "\\".join(str(v) for v in value) if isinstance(value, (list, tuple)) else str(value)


def scan_header(fp, wanted: dict, vrs: dict, text_vrs, binary_vrs) -> ScannedHeader | None:
    """The wanted top-level attributes of a file, or None when pydicom must read it.

    Parameters
    ----------
    fp : binary file object
        Opened at its start; it is read from, never written.
    wanted : dict
        Tag (int) to keyword of the attributes to decode.
    vrs : dict
        Tag to the dictionary VR of each wanted attribute (for implicit VR files).
    text_vrs : set of str
        VRs decoded as ASCII text (backslash-separated, spaces and NULs stripped).
    binary_vrs : dict
        VR to struct code for binary numbers.
    """
    try:
        return _Scanner(fp, wanted, vrs, text_vrs, binary_vrs).run()
    except (_Fallback, OSError, struct.error, ValueError, IndexError, UnicodeDecodeError):
        return None


_SWAPPED: dict[int, tuple[dict, dict]] = {}


def _swapped(wanted: dict) -> dict:
    """``wanted`` keyed by element << 16 | group (the tag as one little-endian number), made once."""
    cached = _SWAPPED.get(id(wanted))
    if cached is None or cached[0] is not wanted:
        cached = (wanted, {(tag & 0xFFFF) << 16 | tag >> 16: keyword for tag, keyword in wanted.items()})
        _SWAPPED[id(wanted)] = cached
    return cached[1]


class _Scanner:
    def __init__(self, fp, wanted, vrs, text_vrs, binary_vrs):
        self.fp = fp
        self.size = os.fstat(fp.fileno()).st_size
        self.data = fp.read(_CHUNK)
        self.wanted, self.vrs, self.text_vrs, self.binary_vrs = wanted, vrs, text_vrs, binary_vrs

    def need(self, end: int) -> None:
        """Make sure the buffer holds bytes up to ``end`` (else the file is too short)."""
        if end > self.size:  # a damaged length: never ask for more bytes than the file has
            raise _Fallback
        if end > len(self.data):
            more = self.fp.read(min(max(end - len(self.data), _CHUNK), self.size - len(self.data)))
            self.data += more
            if end > len(self.data):
                raise _Fallback

    def run(self) -> ScannedHeader:
        data = self.data
        if len(data) < 132 or data[128:132] != b"DICM":
            raise _Fallback
        meta, pos = self.meta(132)
        syntax = meta.get(0x00020010, "")
        if syntax == _IMPLICIT_LE:
            implicit = True
        elif (
            syntax == _EXPLICIT_LE
            or syntax.startswith("1.2.840.10008.1.2.4.")
            or syntax == "1.2.840.10008.1.2.5"
        ):
            implicit = False
        else:
            raise _Fallback  # big endian, deflate, unknown: pydicom knows what to do
        values: dict = {}
        # tags as one little-endian 32-bit number: element << 16 | group (one unpack per element)
        wanted = _swapped(self.wanted)
        data, end = self.data, len(self.data)
        head = _IMPLICIT_HEAD.unpack_from if implicit else _EXPLICIT_HEAD.unpack_from
        unpack_u32 = _U32.unpack_from
        while True:
            if pos + 12 > end:  # a long VR's length ends at pos + 12; struct.error past the end
                if pos + 8 > self.size:
                    raise _Fallback
                self.data += self.fp.read(min(_CHUNK + pos + 12 - end, self.size - end))
                data, end = self.data, len(self.data)
                if pos + 8 > end:
                    raise _Fallback
            if implicit:
                swapped, length = head(data, pos)
                code, header = None, 8
            else:
                swapped, code, length = head(data, pos)
                if code in _LONG_VRS:
                    length, header = unpack_u32(data, pos + 8)[0], 12
                elif code in _SHORT_VRS:
                    header = 8
                else:
                    raise _Fallback  # not an explicit VR: the file is not what its meta says
            if swapped == _PIXEL_DATA_SWAPPED:
                offset = self.pixel(pos, implicit, syntax)
                return ScannedHeader(values, syntax, meta.get(0x00020002, ""), offset, self.size)
            if swapped in _FLOAT_PIXELS_SWAPPED or swapped & 0xFFFF == 0xFFFE:
                raise _Fallback
            start = pos + header
            if swapped in wanted:
                tag = (swapped & 0xFFFF) << 16 | swapped >> 16
                vr = self.vrs.get(tag) if implicit else _VR_NAMES[code]
                if length == _UNDEFINED or vr == "SQ":
                    raise _Fallback  # functional groups, directory records: pydicom
                pos = start + length
                if pos > end:
                    self.need(pos)
                    data, end = self.data, len(self.data)
                values[wanted[swapped]] = self.decode(vr, data[start:pos])
            elif length == _UNDEFINED:
                pos = self.skip_undefined(start, implicit, None if implicit else _VR_NAMES[code], 0)
                data, end = self.data, len(self.data)
            else:
                pos = start + length

    def meta(self, pos: int) -> tuple[dict, int]:
        """Group 0002 (always explicit VR little endian): transfer syntax and SOP class."""
        meta = {}
        while True:
            self.need(pos + 8)
            group, element = _TAG.unpack_from(self.data, pos)
            if group != 0x0002:
                if 0x00020010 not in meta:
                    raise _Fallback
                return meta, pos
            vr = self.data[pos + 4 : pos + 6]
            if vr in _LONG_VRS:
                self.need(pos + 12)
                length, header = _U32.unpack_from(self.data, pos + 8)[0], 12
            else:
                length, header = _U16.unpack_from(self.data, pos + 6)[0], 8
            if length == _UNDEFINED:
                raise _Fallback
            self.need(pos + header + length)
            if element in (0x0002, 0x0010):
                raw = self.data[pos + header : pos + header + length]
                if not raw.isascii():
                    raise _Fallback
                meta[0x00020000 | element] = raw.decode("ascii").strip(" \x00")
            pos += header + length

    def element_header(self, pos: int, implicit: bool, tag: int) -> tuple[str | None, int, int]:
        data = self.data
        if implicit:
            return self.vrs.get(tag), _U32.unpack_from(data, pos + 4)[0], 8
        code = data[pos + 4 : pos + 6]
        if code in _LONG_VRS:
            self.need(pos + 12)
            return _VR_NAMES[code], _U32.unpack_from(self.data, pos + 8)[0], 12
        if code in _SHORT_VRS:
            return _VR_NAMES[code], _U16.unpack_from(data, pos + 6)[0], 8
        raise _Fallback  # not an explicit VR: the file is not what its meta says

    def skip_undefined(self, pos: int, implicit: bool, vr, depth: int) -> int:
        """Skip a sequence of undefined length starting at ``pos``; return where it ends."""
        if depth > _MAX_DEPTH or (not implicit and vr != "SQ"):
            raise _Fallback  # UN of undefined length holds implicit VR: pydicom
        while True:
            self.need(pos + 8)
            group, element = _TAG.unpack_from(self.data, pos)
            tag, length = group << 16 | element, _U32.unpack_from(self.data, pos + 4)[0]
            pos += 8
            if tag == _SEQUENCE_END:
                return pos
            if tag != _ITEM:
                raise _Fallback
            if length != _UNDEFINED:
                pos += length
                continue
            while True:  # the elements of an item of undefined length, up to its end marker
                self.need(pos + 8)
                group, element = _TAG.unpack_from(self.data, pos)
                tag = group << 16 | element
                if tag == _ITEM_END:
                    pos += 8
                    break
                if group == 0xFFFE:
                    raise _Fallback
                inner_vr, inner_length, header = self.element_header(pos, implicit, tag)
                pos += header
                if inner_length == _UNDEFINED:
                    pos = self.skip_undefined(pos, implicit, inner_vr if not implicit else None, depth + 1)
                else:
                    pos += inner_length

    def pixel(self, pos: int, implicit: bool, syntax: str):
        """Where native pixel values start (None: encapsulated), as ``_pixel_element`` says."""
        self.need(pos + 12)
        head = self.data[pos : pos + 12]
        if implicit:
            length, header = _U32.unpack_from(head, 4)[0], 8
        else:
            if head[4:6] not in (b"OW", b"OB"):
                raise _Fallback
            length, header = _U32.unpack_from(head, 8)[0], 12
        if length == _UNDEFINED or syntax not in (_IMPLICIT_LE, _EXPLICIT_LE):
            return None
        return pos + header

    def decode(self, vr, raw: bytes):
        """As ``_HeaderValues.get`` decodes a raw element; values it hands to pydicom fall back."""
        if not raw:
            return None
        if vr in self.text_vrs:
            text = raw.decode("ascii")  # not ASCII: UnicodeDecodeError, and pydicom reads the file
            if "\\" not in text:
                return text.strip(" \x00")
            return [p.strip(" \x00") for p in text.split("\\")]
        code = self.binary_vrs.get(vr)
        if code is None:
            raise _Fallback
        size = _SIZES[code]
        if len(raw) % size:
            raise _Fallback
        if len(raw) == size:
            return _SINGLE[code].unpack(raw)[0]
        return list(struct.unpack("<" + code * (len(raw) // size), raw))
