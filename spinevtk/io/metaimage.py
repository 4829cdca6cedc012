"""MetaImage (``.mha`` with the data inside, ``.mhd`` with a data file beside it), parsed here.

The header is ``key = value`` text ending at ``ElementDataFile``. World coordinates are LPS (ITK's
frame). ``TransformMatrix`` holds the direction matrix column by column, as ITK writes and reads
it; VTK's vtkMetaImageReader takes it row by row (the transpose), which is why it is not used.
``CompressedData`` is a zlib (or gzip) stream.
"""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np

from .._files import atomic_path
from ..errors import FormatError
from .formats import Volume, check_size, clean_name, companion, make_image

_TYPES = {
    "MET_UCHAR": np.uint8,
    "MET_CHAR": np.int8,
    "MET_USHORT": np.uint16,
    "MET_SHORT": np.int16,
    "MET_UINT": np.uint32,
    "MET_INT": np.int32,
    "MET_ULONG_LONG": np.uint64,
    "MET_LONG_LONG": np.int64,
    "MET_FLOAT": np.float32,
    "MET_DOUBLE": np.float64,
}
_NAMES = {np.dtype(v): k for k, v in _TYPES.items()}
_NAME_KEY = "SpinevtkArrayName"  # ITK keeps unknown keys as metadata and ignores them otherwise
_MAX_HEADER = 1 << 16


def read(path: Path):
    header, data_offset = _read_header(path)
    if header.get("ObjectType", "Image").lower() != "image":
        raise FormatError(f"ObjectType {header['ObjectType']!r}, not an Image", path)
    ndims = _int(header, "NDims", path)
    if ndims not in (2, 3):
        raise FormatError(f"NDims = {ndims}; spinevtk reads 2-D and 3-D scalar volumes", path)
    sizes = _numbers(header, "DimSize", path, int, ndims)
    if _int(header, "ElementNumberOfChannels", path, 1) != 1:
        raise FormatError("more than one channel per voxel; spinevtk reads scalar volumes", path)
    kind = header.get("ElementType", "")
    if kind not in _TYPES:
        raise FormatError(f"ElementType {kind!r} is not one of {', '.join(_TYPES)}", path)
    msb = _flag(header.get("BinaryDataByteOrderMSB", header.get("ElementByteOrderMSB", "False")))
    dtype = np.dtype(_TYPES[kind]).newbyteorder(">" if msb else "<")
    spacing = _numbers(
        header, "ElementSpacing", path, float, ndims, default=header.get("ElementSize", "1 " * ndims)
    )
    offset = _numbers(
        header,
        next((k for k in ("Offset", "Position", "Origin") if k in header), "Offset"),
        path,
        float,
        ndims,
        default="0 " * ndims,
    )
    matrix = _numbers(
        header,
        next((k for k in ("TransformMatrix", "Rotation", "Orientation") if k in header), "TransformMatrix"),
        path,
        float,
        ndims * ndims,
        default=" ".join(map(str, np.eye(ndims).ravel())),
    )
    direction = np.asarray(matrix).reshape(ndims, ndims).T  # written column by column
    if ndims == 2:
        sizes, spacing, offset = sizes + [1], spacing + [1.0], offset + [0.0]
        direction = np.block([[direction, np.zeros((2, 1))], [np.zeros((1, 2)), np.ones((1, 1))]])
    count = int(np.prod(sizes))
    check_size(sizes, dtype.itemsize, path, compressed=True)  # the data may be in another file
    raw = _read_data(path, header, data_offset, count * dtype.itemsize)
    values = np.frombuffer(raw, dtype=dtype, count=count).astype(dtype.newbyteorder("="))
    affine = np.eye(4)
    affine[:3, :3] = direction * np.asarray(spacing)
    affine[:3, 3] = offset
    metadata = {
        "format": "metaimage",
        "path": str(path),
        "ElementType": kind,
        "AnatomicalOrientation": header.get("AnatomicalOrientation"),
        "CompressedData": _flag(header.get("CompressedData", "False")),
        "warnings": [],
    }
    name = clean_name(header[_NAME_KEY]) if header.get(_NAME_KEY) else "values"
    return make_image(values.reshape(sizes, order="F"), affine, name, metadata, path)


def write(volume: Volume, path: Path) -> None:
    """zlib-compressed; ``.mhd`` writes ``<name>.zraw`` beside it first, then the header."""
    dtype = volume.values.dtype.newbyteorder("=")
    if dtype not in _NAMES:
        raise FormatError(f"MetaImage has no element type for {dtype}", path)
    payload = zlib.compress(np.ascontiguousarray(volume.values, dtype=dtype.newbyteorder("<")).tobytes(), 4)
    detached = path.suffix.lower() == ".mhd"
    data_path = companion(path, ".zraw")
    fields = [
        ("ObjectType", "Image"),
        ("NDims", "3"),
        ("BinaryData", "True"),
        ("BinaryDataByteOrderMSB", "False"),
        ("CompressedData", "True"),
        ("CompressedDataSize", str(len(payload))),
        ("TransformMatrix", _join(volume.direction.T.ravel())),  # column by column, as ITK
        ("Offset", _join(volume.origin)),
        ("CenterOfRotation", "0 0 0"),
        ("AnatomicalOrientation", _orientation(volume.direction)),
        ("ElementSpacing", _join(volume.spacing)),
        ("DimSize", " ".join(str(n) for n in volume.values.shape[::-1])),
        (_NAME_KEY, clean_name(volume.name)),
        ("ElementType", _NAMES[dtype]),
        ("ElementDataFile", data_path.name if detached else "LOCAL"),
    ]
    text = "".join(f"{key} = {value}\n" for key, value in fields).encode("latin-1")
    if not detached:
        with atomic_path(path) as tmp:
            Path(tmp).write_bytes(text + payload)
        return
    with atomic_path(path) as tmp_header, atomic_path(data_path) as tmp_data:  # data renamed first
        Path(tmp_data).write_bytes(payload)
        Path(tmp_header).write_bytes(text)


def _join(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def _orientation(direction: np.ndarray) -> str:
    """ITK's three letters: where each axis comes from (identity in LPS is "RAI")."""
    letters = ("RL", "AP", "IS")
    out = ""
    for axis in np.asarray(direction).T:
        dominant = int(np.argmax(np.abs(axis)))
        out += letters[dominant][0 if axis[dominant] > 0 else 1]
    return out


def _read_header(path: Path) -> tuple[dict, int]:
    header, position = {}, 0
    with open(path, "rb") as handle:
        block = handle.read(_MAX_HEADER)
    while True:
        end = block.find(b"\n", position)
        if end < 0:
            raise FormatError("no ElementDataFile line: not a MetaImage header", path)
        line = block[position:end].decode("latin-1").strip()
        position = end + 1
        if not line:
            continue
        if "=" not in line:
            raise FormatError(f"header line {line[:60]!r} is not 'key = value': not a MetaImage file", path)
        key, value = (part.strip() for part in line.split("=", 1))
        header[key] = value
        if key == "ElementDataFile":
            return header, position


def _read_data(path: Path, header: dict, data_offset: int, nbytes: int) -> bytes:
    source = header["ElementDataFile"]
    compressed = _flag(header.get("CompressedData", "False"))
    if source.upper() == "LOCAL":
        data_path, skip = path, data_offset
    else:
        if source.upper().startswith("LIST") or "%" in source or " " in source.strip():
            raise FormatError(f"ElementDataFile {source!r}: a list of slice files is not supported", path)
        data_path = Path(source) if Path(source).is_absolute() else path.parent / source
        if not data_path.exists():
            raise FormatError(f"its data file {data_path} does not exist", path)
        skip = int(header.get("HeaderSize", "0") or 0)
    with open(data_path, "rb") as handle:
        if skip < 0:  # -1: the data are the last bytes of the file
            handle.seek(0, 2)
            skip = max(handle.tell() - nbytes, 0) if not compressed else 0
        handle.seek(skip)
        raw = handle.read()
    if compressed:
        inflater = zlib.decompressobj(47)  # zlib or gzip header, detected
        raw = inflater.decompress(raw, nbytes)
        inflater.decompress(inflater.unconsumed_tail, 1)  # on to the checksum
        if len(raw) == nbytes and not inflater.eof:
            raise FormatError(
                f"the compressed data of {data_path.name} end early or fail their checksum", path
            )
    if len(raw) < nbytes:
        raise FormatError(f"the data hold {len(raw)} bytes, the header needs {nbytes}: truncated", path)
    return raw[:nbytes]


def _flag(text) -> bool:
    return str(text).strip().lower() in ("true", "1", "yes")


def _int(header, key, path, default=None) -> int:
    try:
        return int(header[key]) if key in header else int(default)
    except (TypeError, ValueError):
        raise FormatError(f"{key} = {header.get(key)!r} is not an integer", path) from None


def _numbers(header, key, path, kind, count, default=None) -> list:
    text = header.get(key, default)
    if text is None:
        raise FormatError(f"no {key} in the header", path)
    try:
        values = [kind(float(v)) if kind is int else kind(v) for v in str(text).split()]
    except ValueError:
        raise FormatError(f"{key} = {text!r} is not {count} numbers", path) from None
    if len(values) != count:
        raise FormatError(f"{key} = {text!r} is not {count} numbers", path)
    return values
