"""Headers that claim absurd sizes, read in a process limited to 2 GiB of address space.

Every combination of rows, columns, frames, bits, samples, transfer syntax and layout is written as
a small file (at most a few MiB) and read by a child process under ``RLIMIT_AS`` = 2 GiB: each must
load or raise a spinevtk error naming the file, and none may raise MemoryError or anything else.
Run as a script (``python tests/test_hostile_sizes.py FOLDER``) it is that child.
"""

from __future__ import annotations

import itertools
import json
import re
import struct
import subprocess
import sys
from pathlib import Path

import pydicom
import pytest

ADDRESS_SPACE_LIMIT_BYTES = 2 << 30
SIDES = ((40000, 40000), (65535, 65535), (65535, 1), (512, 512))
FRAME_COUNTS = (1, 5000)
BITS = (1, 12, 16, 32, 64)
SAMPLES = (1, 3)
SYNTAXES = ("native", "rle")
LAYOUTS = ("one file", "three at one position", "three stacked")
UNDEFINED = 0xFFFFFFFF


def _dataset(rows: int, columns: int, frames: int, bits: int, samples: int, z: float):
    import pydicom
    from pydicom.data import get_testdata_file

    ds = pydicom.dcmread(get_testdata_file("CT_small.dcm"))
    ds.Rows, ds.Columns, ds.SamplesPerPixel = rows, columns, samples
    ds.BitsAllocated, ds.BitsStored, ds.HighBit = bits, min(bits, 16), min(bits, 16) - 1
    ds.PhotometricInterpretation = "RGB" if samples == 3 else "MONOCHROME2"
    ds.SOPInstanceUID = pydicom.uid.generate_uid()
    ds.ImagePositionPatient = [0.0, 0.0, z]
    if frames > 1:
        ds.NumberOfFrames = frames
    return ds


def _write(path: Path, syntax: str, rows, columns, frames, bits, samples, z: float = 0.0) -> None:
    from pydicom.encaps import encapsulate
    from pydicom.uid import ExplicitVRLittleEndian, RLELossless

    ds = _dataset(rows, columns, frames, bits, samples, z)
    if syntax == "native":
        ds.file_meta.TransferSyntaxUID = ExplicitVRLittleEndian
        ds.PixelData = b"\0" * (1 << 16)
    else:
        ds.file_meta.TransferSyntaxUID = RLELossless
        ds.PixelData = encapsulate([b"\x01\0\0\0" + b"\0" * 60 + b"\x81\0" * 32] * min(frames, 8))
        ds["PixelData"].VR = "OB"
    ds.save_as(path, enforce_file_format=True)


def _patch_pixel_lengths(path: Path, claimed: int) -> None:
    """Make the pixel element (or, encapsulated, every fragment) claim ``claimed`` bytes."""
    data = bytearray(path.read_bytes())
    pixel = data.rfind(b"\xe0\x7f\x10\x00")
    if struct.unpack_from("<I", data, pixel + 8)[0] != UNDEFINED:
        struct.pack_into("<I", data, pixel + 8, claimed)
    else:
        item = pixel + 12
        while data[item : item + 4] == b"\xfe\xff\x00\xe0":
            length = struct.unpack_from("<I", data, item + 4)[0]
            struct.pack_into("<I", data, item + 4, claimed)
            item += 8 + length
    path.write_bytes(bytes(data))


def write_cases(folder: Path) -> list[Path]:
    """Every combination, as a file or a folder of three; and fragments and lengths that lie."""
    cases = []
    for (rows, columns), frames, bits, samples, syntax, layout in itertools.product(
        SIDES, FRAME_COUNTS, BITS, SAMPLES, SYNTAXES, LAYOUTS
    ):
        if frames > 1 and layout != "one file":
            continue
        name = f"{rows}x{columns}x{frames}_{bits}bit_{samples}s_{syntax}_{layout.replace(' ', '-')}"
        if layout == "one file":
            target = folder / f"{name}.dcm"
            _write(target, syntax, rows, columns, frames, bits, samples)
        else:
            target = folder / name
            target.mkdir()
            for k in range(3):
                z = 0.0 if layout == "three at one position" else 2.0 * k
                _write(target / f"s{k}.dcm", syntax, rows, columns, frames, bits, samples, z)
        cases.append(target)
    for syntax, claimed in itertools.product(SYNTAXES, (0xFFFFFFF0, 1 << 31, 3)):
        target = folder / f"lying_lengths_{syntax}_{claimed}"
        target.mkdir()
        for k in range(3):
            path = target / f"s{k}.dcm"
            _write(path, syntax, 512, 512, 1, 16, 1, z=0.0 if claimed == 3 else 2.0 * k)
            _patch_pixel_lengths(path, claimed)
        cases.append(target)
    return cases


def _read_each(folder: Path) -> None:
    """The child: every case under RLIMIT_AS, one JSON line each (the outcome and the message)."""
    import resource
    import warnings

    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE_LIMIT_BYTES, ADDRESS_SPACE_LIMIT_BYTES))
    import spinevtk as sv

    warnings.simplefilter("ignore")
    for case in sorted(folder.iterdir()):
        # the default budget, and (where frames do not share one position) one the machine cannot honour
        budgets = (None,) if "x5000_" in case.name or "one-position" in case.name else (None, 1 << 50)
        for max_memory in budgets:
            try:
                sv.read_dicom(case, progress=False, max_memory=max_memory)
                outcome, message = "loaded", ""
            except sv.SpinevtkError as exc:
                outcome, message = "refused", str(exc)
            except BaseException as exc:  # what the test exists to catch
                outcome, message = "crashed", f"{type(exc).__name__}: {exc}"
            line = {"case": case.name, "max_memory": max_memory, "outcome": outcome, "message": message}
            print(json.dumps(line), flush=True)


def test_absurd_size_combinations_under_a_2_gib_address_space(tmp_path, robustness, measured):
    cases = write_cases(tmp_path)
    child = subprocess.run(
        [sys.executable, __file__, str(tmp_path)], capture_output=True, text=True, timeout=900
    )
    assert child.returncode == 0, child.stderr[-3000:]
    lines = [json.loads(line) for line in child.stdout.splitlines()]
    many = [c for c in cases if "x5000_" in c.name or "one-position" in c.name]
    assert len(lines) == len(many) + 2 * (len(cases) - len(many))
    crashed = [line for line in lines if line["outcome"] != "refused" and line["outcome"] != "loaded"]
    assert not crashed, crashed[:5]
    for line in lines:
        if line["outcome"] == "refused":
            assert line["case"] in line["message"], line
            assert "\n" not in line["message"], line
    by_case = {(line["case"], line["max_memory"]): line for line in lines}
    # the issue's header: 40000 x 40000 x 5000 frames at one position is never a volume
    issue = by_case[("40000x40000x5000_16bit_1s_native_one-file.dcm", None)]
    assert "5000 frames share 1 position" in issue["message"]
    # a stack claiming 3 x 3.2 GB: refused by the default budget, which RLIMIT_AS bounds to under 1 GiB
    stacked = by_case[("40000x40000x1_16bit_1s_native_three-stacked", None)]["message"]
    assert "memory budget of 0." in stacked, stacked
    # with a budget beyond the machine, native pixels are still checked against the file's size
    beyond = by_case[("40000x40000x1_16bit_1s_native_three-stacked", 1 << 50)]["message"]
    found = re.search(r"truncated pixel data: frame 0 needs 3200000000 bytes, found (\d+)$", beyond)
    assert found and 65536 <= int(found[1]) < 70000, beyond  # the 64 KiB written, and the tags after it
    # a 16-bit 512 x 512 stack whose pixel element claims 4 GiB: too short, said before reading
    lying = by_case[("lying_lengths_native_4294967280", None)]["message"]
    assert "truncated pixel data" in lying or "no DICOM image series" in lying, lying
    robustness["absurd header sizes under RLIMIT_AS"] += len(lines)
    refused = sum(line["outcome"] == "refused" for line in lines)
    measured["absurd header sizes"] = (
        f"{len(cases)} files and folders, {len(lines)} reads under RLIMIT_AS 2 GiB: {refused} refused with "
        f"a spinevtk error, {len(lines) - refused} loaded, 0 MemoryError or other"
    )


def test_bits_stored_beyond_bits_allocated_is_refused_before_reading(tmp_path, robustness):
    """One byte of CT_small changed (hypothesis found it): BitsStored 1040 in a 16-bit file made
    bounds of 2**1039 and an OverflowError."""
    import spinevtk as sv

    for stored in (1040, 17, 0):
        path = tmp_path / f"bits{stored}.dcm"
        _write(path, "native", 64, 64, 1, 16, 1)
        ds = pydicom.dcmread(path)
        ds.BitsStored = stored
        ds.save_as(path)
        expected = f"BitsStored {stored} is not within" if stored else "loaded"  # 0: BitsAllocated is used
        try:
            sv.read_dicom(path, progress=False)
            outcome = "loaded"
        except sv.SpinevtkError as exc:
            outcome = str(exc)
        assert expected in outcome and (stored == 0 or str(path) in outcome), outcome
    robustness["bad values"] += 3


if __name__ == "__main__":
    _read_each(Path(sys.argv[1]))
elif sys.platform != "linux":
    pytestmark = pytest.mark.skip(reason="RLIMIT_AS and /proc are Linux's")
