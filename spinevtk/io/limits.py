"""What a header may claim: the reader's memory budget, and sizes checked against it and against
the file before anything is read or allocated."""

from __future__ import annotations

import os

from ..errors import DicomError
from .headers import Frame

__all__ = ["default_memory_budget", "claimed_size_problem", "decoded_file_bytes"]


def decoded_file_bytes(frame: Frame) -> int:
    """Bytes pydicom allocates to decode the whole file holding ``frame``, from its header."""
    sample_bytes = max(frame.float_bits, frame.bits_allocated, 8) // 8 + (frame.bits_allocated % 8 > 0)
    return frame.rows * frame.columns * frame.samples_per_pixel * sample_bytes * frame.n_frames_in_file


def claimed_size_problem(frames: list[Frame]) -> DicomError | None:
    """The first frame whose header claims bits it cannot have, or native pixel bytes its file
    does not hold.

    Checked from the headers and the file sizes alone, before any pixel is read or any array
    allocated (a 1 MiB file may claim 65535 x 65535 pixels; a damaged BitsStored of 1040 would
    make bounds of 2**1039).
    """
    for frame in frames:
        if frame.float_bits:
            continue
        if not 1 <= frame.bits_stored <= max(frame.bits_allocated, 1) or frame.bits_allocated > 64:
            return DicomError(
                f"BitsStored {frame.bits_stored} is not within 1..BitsAllocated ({frame.bits_allocated})",
                frame.path,
            )
    sizes: dict[str, int] = {}
    for frame in frames:
        if frame.pixel_offset is None:
            continue
        size = sizes.get(frame.path)
        if size is None:
            try:
                size = sizes[frame.path] = os.path.getsize(frame.path)
            except OSError as exc:
                return DicomError(f"cannot read pixel data ({exc.strerror or exc})", frame.path)
        if frame.pixel_offset + frame.frame_bytes > size:
            found = max(0, size - frame.pixel_offset)
            return DicomError(
                f"truncated pixel data: frame {frame.frame_index} needs {frame.frame_bytes} bytes, "
                f"found {found}",
                frame.path,
            )
    return None


def default_memory_budget() -> int:
    """Bytes the reader may allocate by default: half of the physical memory (8 GiB where it
    cannot be read), and at most half of the address space this process has left under its
    ``RLIMIT_AS`` (``ulimit -v``)."""
    try:
        budget = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2
    except (ValueError, OSError, AttributeError):
        budget = 8 << 30
    left = _address_space_left()
    return budget if left is None else max(1, min(budget, left // 2))


def _address_space_left() -> int | None:
    try:
        import resource

        limit = resource.getrlimit(resource.RLIMIT_AS)[0]
    except (ImportError, OSError, ValueError):
        return None
    if limit == resource.RLIM_INFINITY:
        return None
    try:
        with open("/proc/self/status") as fp:
            used = next(int(line.split()[1]) * 1024 for line in fp if line.startswith("VmSize:"))
    except (OSError, StopIteration, ValueError):
        used = 0
    return max(0, limit - used)
