"""Decoding pixel data of sorted frames and turning stored values into modality values (HU).

Uncompressed little-endian frames are read with one ``readinto`` per frame straight into the
volume; everything else (compressed, big endian, odd bit depths) goes through pydicom's decoders.
"""

from __future__ import annotations

import hashlib
import mmap
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

import numpy as np
import pydicom
from pydicom.uid import UID

from .._progress import show_progress
from ..errors import DicomError, ParameterError
from .headers import NATIVE_LITTLE_ENDIAN, Frame
from .limits import decoded_file_bytes

__all__ = [
    "read_stored_values",
    "read_values_in_one_pass",
    "to_modality_values",
    "frame_digest",
    "worker_count",
    "CT_AIR_HU",
]

CT_AIR_HU = -1024  # what scanners write for air; padding and regions outside the scan become this
_CHUNK_SLICES = 16  # slices converted at a time, to keep temporaries small


def read_stored_values(frames: list[Frame], progress=None, workers: int | None = None) -> np.ndarray:
    """Stored pixel values of ``frames`` (in this order) as an array of shape (n, rows, columns).

    Unsigned 16-bit data with at most 15 stored bits comes back as int16 (the same numbers), so
    that rescaling can happen in place. Bits above BitsStored are masked (unsigned) or the value
    is sign-extended (signed), as the standard says.

    Uncompressed frames are read with one ``readinto`` each, here (threads did not pay: the copy
    from the page cache is bound by memory, not by a core). Compressed single-frame files are
    decoded by ``workers`` forked processes (None: every core this process may use; the decoders
    hold the GIL, so threads would not help). The result does not depend on ``workers``.

    Raises
    ------
    DicomError
        If a file is truncated, a codec is missing, or frames disagree on the pixel format.
    """
    first = frames[0]
    formats = {(f.bits_allocated, f.pixel_representation, f.float_bits, f.rows, f.columns) for f in frames}
    if len(formats) > 1:
        raise DicomError(
            f"frames disagree on the pixel format (bits, sign, float, size): {sorted(formats)}", first.path
        )
    dtype = _container_dtype(frames)
    native = [_is_native(f) and dtype.itemsize * 8 == f.bits_allocated for f in frames]
    parallel = [k for k, f in enumerate(frames) if not native[k] and f.n_frames_in_file == 1]
    if worker_count(workers) < 2 or len(parallel) <= MIN_PARALLEL_DECODES or not _can_fork():
        parallel = []
    shape = (len(frames), first.rows, first.columns)
    # workers write their slices straight into memory shared with this process: nothing is copied back
    stored = _shared_array(shape, dtype) if parallel else np.empty(shape, dtype=dtype)
    bar = _Bar(len(frames), progress)
    try:
        if parallel:  # two slices here first, the second timed (the first loads the codec):
            here = parallel[:2]  # a cheap codec (RLE, ~3 ms a slice) is not worth the processes
            for k in here:
                started = time.perf_counter()
                stored[k] = _decode_with_pydicom(frames[k], {})
                _fix_high_bits(stored[k], frames[k])
                bar.update(1)
            if time.perf_counter() - started >= PARALLEL_DECODE_SECONDS:
                _decode_in_processes(frames, parallel[2:], stored, bar, worker_count(workers))
            else:
                parallel = here
        in_parallel = set(parallel)
        decoded: dict[str, np.ndarray] = {}
        for k, frame in enumerate(frames):
            if k in in_parallel:
                continue
            target = stored[k]
            if native[k]:
                _read_native(frame, target)
            else:
                target[...] = _decode_with_pydicom(frame, decoded)
            _fix_high_bits(target, frame)
            bar.update(1)
    finally:
        bar.close()
    return stored


def read_values_in_one_pass(frames: list[Frame], progress=None):
    """Read, mask and rescale uncompressed int16 slices one at a time, and measure their range.

    The common CT case (native pixels in an int16 container, slope 1, integral intercepts that
    keep every value BitsStored allows inside int16, no padding) makes the same values as
    :func:`read_stored_values` then :func:`to_modality_values`, with each slice handled while it
    is in the cache instead of three more passes over the volume.

    Returns
    -------
    (values, info, (low, high)) or None
        None when the frames are not that case (the caller takes the two-step path).
    """
    first = frames[0]
    if first.float_bits or first.padding_value is not None or first.samples_per_pixel != 1:
        return None
    formats = {(f.bits_allocated, f.pixel_representation, f.float_bits, f.rows, f.columns) for f in frames}
    if len(formats) > 1 or _container_dtype(frames) != np.int16 or first.bits_allocated != 16:
        return None
    if not all(_is_native(f) for f in frames) or (
        first.modality == "CT" and not any(f.has_rescale for f in frames)
    ):
        return None
    slopes = np.array([f.slope for f in frames], dtype=np.float64)
    intercepts = np.array([f.intercept for f in frames], dtype=np.float64)
    if not (
        np.all(slopes == 1) and np.all(np.isfinite(intercepts)) and np.all(intercepts == np.round(intercepts))
    ):
        return None
    low_stored, high_stored = _stored_bounds(None, frames)
    if intercepts.min() + low_stored < -32768 or intercepts.max() + high_stored > 32767:
        return None
    values = np.empty((len(frames), first.rows, first.columns), dtype=np.int16)
    lows, highs = np.empty(len(frames)), np.empty(len(frames))
    bar = _Bar(len(frames), progress)
    try:
        for k, frame in enumerate(frames):
            target = values[k]
            _read_native(frame, target)
            low, high = int(target.min()), int(target.max())
            if not _within_bits_stored(frame, low, high):  # stray high bits: mask or sign-extend
                _fix_high_bits(target, frame)
                low, high = int(target.min()), int(target.max())
            intercept = int(intercepts[k])
            if intercept:  # no wrap-around: the bounds above keep every sum inside int16
                np.add(target, np.int16(intercept), out=target, casting="unsafe")
            lows[k], highs[k] = low + intercept, high + intercept
            bar.update(1)
    finally:
        bar.close()
    uniform = np.all(intercepts == intercepts[0])
    info = {
        "warnings": [],
        "rescale": {"slope": 1.0, "intercept": float(intercepts[0])} if uniform else "per frame",
    }
    return values, info, (float(lows.min()), float(highs.max()))


MIN_PARALLEL_DECODES = 4  # compressed frames up to this are decoded here: a worker costs ~20 ms to start
PARALLEL_DECODE_SECONDS = 0.005  # a slice that decodes faster than this (RLE) is not worth a process


def worker_count(workers: int | None = None) -> int:
    """Threads or processes to use: ``workers``, or every core this process may run on."""
    if workers is not None:
        if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
            raise ParameterError(f"workers must be a positive number of processes, got {workers!r}")
        return int(workers)
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _can_fork() -> bool:
    return sys.platform.startswith("linux") and "fork" in multiprocessing.get_all_start_methods()


def _shared_array(shape, dtype) -> np.ndarray:
    """An array in anonymous shared memory: forked workers write into the parent's copy."""
    nbytes = int(np.prod(shape)) * np.dtype(dtype).itemsize
    return np.frombuffer(mmap.mmap(-1, max(nbytes, 1)), dtype=dtype, count=int(np.prod(shape))).reshape(shape)


_SHARED: dict = {}  # what forked workers decode into: set before the pool starts, inherited by fork


def _decode_in_processes(frames, indices, stored, bar, workers: int) -> None:
    """Decode single-frame compressed files in forked worker processes, in frame order.

    Each worker decodes a chunk of frames into ``stored`` (shared memory) and returns the text
    of the first DicomError it met, if any; chunks are collected in frame order, so the error
    raised is the first bad frame's, as when decoding here.
    """
    size = max(1, min(16, -(-len(indices) // (workers * 4))))
    chunks = [indices[i : i + size] for i in range(0, len(indices), size)]
    _SHARED.update(frames=frames, stored=stored)
    done = 0
    try:
        with ProcessPoolExecutor(
            min(workers, len(chunks)), mp_context=multiprocessing.get_context("fork")
        ) as pool:
            for part, error in zip(chunks, pool.map(_decode_chunk, chunks)):
                if error is not None:
                    raise DicomError(error)
                bar.update(len(part))
                done += len(part)
    except (BrokenProcessPool, OSError):  # a worker died (memory) or none could start: decode here
        for k in indices[done:]:
            stored[k] = _decode_with_pydicom(frames[k], {})
            _fix_high_bits(stored[k], frames[k])
            bar.update(1)
    finally:
        _SHARED.clear()


def _decode_chunk(indices: list[int]) -> str | None:
    """In a worker: decode ``indices`` into the shared volume; the first DicomError's text, or None."""
    frames, stored = _SHARED["frames"], _SHARED["stored"]
    for k in indices:
        try:
            stored[k] = _decode_with_pydicom(frames[k], {})
        except DicomError as exc:
            return str(exc)
        _fix_high_bits(stored[k], frames[k])
    return None


class _Bar:
    """A progress bar over frames, updated by count (None when nobody watches)."""

    def __init__(self, total: int, progress):
        self._bar = None
        if show_progress(progress):
            from tqdm.auto import tqdm

            self._bar = tqdm(total=total, desc="reading pixels", leave=False, unit="slice")

    def update(self, n: int) -> None:
        if self._bar is not None:
            self._bar.update(n)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def frame_digest(
    frame: Frame, budget_bytes: int, decoded: dict | None = None, unreadable: set | None = None
) -> bytes | None:
    """A hash of one frame's stored pixel values, to tell identical images from different ones.

    Nothing is read or allocated at the size a header claims before that size is checked: native
    frames are hashed in chunks of :data:`DIGEST_CHUNK_BYTES`, and only when the file holds every
    byte the header claims; compressed frames are decoded only when the whole file's decoded pixels
    (pydicom decodes every frame of a file at once) fit ``budget_bytes``.

    Parameters
    ----------
    frame : Frame
        The frame.
    budget_bytes : int
        Most bytes a decoded file may take.
    decoded : dict, optional
        Decoded multi-frame files, by path, shared between calls (one decode per file).
    unreadable : set, optional
        Paths whose pixels failed to decode, shared between calls (one try per file, not one per
        frame: 5000 frames of a damaged file would each decode it again).

    Returns
    -------
    bytes or None
        None when the pixels cannot or may not be read (such frames are never taken for copies of
        another).
    """
    unreadable = set() if unreadable is None else unreadable
    if frame.path in unreadable:
        return None
    try:
        if _is_native(frame):
            return _native_digest(frame)
        if decoded_file_bytes(frame) > budget_bytes:
            return None
        data = np.ascontiguousarray(_decode_with_pydicom(frame, {} if decoded is None else decoded)).tobytes()
    except (OSError, DicomError):
        unreadable.add(frame.path)
        return None
    return hashlib.blake2b(data, digest_size=16).digest()


DIGEST_CHUNK_BYTES = 1 << 20  # native frames are hashed this much at a time


def _native_digest(frame: Frame) -> bytes | None:
    digest = hashlib.blake2b(digest_size=16)
    with open(frame.path, "rb") as fp:
        if frame.pixel_offset + frame.frame_bytes > os.fstat(fp.fileno()).st_size:
            return None  # truncated: said when the series is read
        fp.seek(frame.pixel_offset)
        left = frame.frame_bytes
        while left:
            chunk = fp.read(min(left, DIGEST_CHUNK_BYTES))
            if not chunk:
                return None
            digest.update(chunk)
            left -= len(chunk)
    return digest.digest()


def to_modality_values(stored: np.ndarray, frames: list[Frame], modality: str):
    """Apply RescaleSlope/Intercept per frame and map pixel padding to air.

    Parameters
    ----------
    stored : ndarray, shape (n, rows, columns)
        From :func:`read_stored_values`; int16 arrays are converted in place.
    frames : list of Frame
        The frames, in the order of ``stored``.
    modality : str
        "CT" maps padding to :data:`CT_AIR_HU`; other modalities to the smallest real value.

    Returns
    -------
    values : ndarray
        int16 when every rescaled value is an integer inside the int16 range, else float32.
    info : dict
        "rescale" (slope and intercept, or "per frame"; with "missing": True for a CT whose
        headers have neither, said in a warning when its values look like raw stored values),
        "padding" (value, voxels, replaced by), "warnings" (list of str).
    """
    slopes = np.array([f.slope for f in frames], dtype=np.float64)
    intercepts = np.array([f.intercept for f in frames], dtype=np.float64)
    if not (np.all(np.isfinite(slopes)) and np.all(np.isfinite(intercepts))) or np.any(slopes == 0):
        raise DicomError("RescaleSlope must be finite and non-zero, RescaleIntercept finite", frames[0].path)
    info: dict = {"warnings": []}
    if np.all(slopes == slopes[0]) and np.all(intercepts == intercepts[0]):
        info["rescale"] = {"slope": float(slopes[0]), "intercept": float(intercepts[0])}
    else:
        info["rescale"] = "per frame"
    pad_range = _padding_range(frames[0])
    padding = None
    if pad_range is not None:
        padding = np.empty(stored.shape, dtype=bool)
        for start, stop in _chunks(len(frames)):
            np.greater_equal(stored[start:stop], pad_range[0], out=padding[start:stop])
            padding[start:stop] &= stored[start:stop] <= pad_range[1]
    if stored.dtype.kind == "f":
        values = _rescale_float32(stored, slopes, intercepts)
    else:
        values = _rescale_integers(stored, frames, slopes, intercepts, info)
    if values.dtype.kind == "f":
        _replace_non_finite(values, CT_AIR_HU if modality == "CT" else None, info)
    # float pixel data carries real values and never a rescale
    if modality == "CT" and not frames[0].float_bits and not any(f.has_rescale for f in frames):
        info["rescale"]["missing"] = True
        _check_looks_like_hu(values, padding, info)
    if padding is not None:
        count = int(padding.sum())
        air = CT_AIR_HU if modality == "CT" or count == 0 else float(values[~padding].min(initial=0))
        if count:
            np.copyto(values, values.dtype.type(air), where=padding)
        info["padding"] = {"value": list(pad_range), "voxels": count, "replaced_by": air}
    return values, info


def _rescale_integers(stored, frames, slopes, intercepts, info) -> np.ndarray:
    integral = bool(np.all(slopes == np.round(slopes)) and np.all(intercepts == np.round(intercepts)))
    low, high = _rescaled_range(stored, frames, slopes, intercepts)
    if integral and low >= -32768 and high <= 32767:
        return _rescale_int16(stored, slopes, intercepts)
    if integral:
        info["warnings"].append(f"rescaled values span {low:g}..{high:g}, beyond int16: stored as float32")
    return _rescale_float32(stored, slopes, intercepts)


def _check_looks_like_hu(values: np.ndarray, padding, info) -> None:
    """Warn when a CT without RescaleSlope/Intercept holds no negative value.

    Every CT of a patient holds air (about -1000 HU) or padding below it; values that start at 0
    are the scanner's stored values, which the rescale (usually intercept -1024) would map to HU.
    """
    real = values if padding is None else values[~padding]
    if real.size == 0:
        return
    low, high = float(real.min()), float(real.max())
    if low >= 0:
        info["warnings"].append(
            "no RescaleSlope/RescaleIntercept in a CT: values taken as HU unchanged, but they span "
            f"{low:g}..{high:g} with nothing below 0 (air would be near -1000 HU); they look like raw "
            "stored values (most scanners' intercept is -1024)"
        )


def _replace_non_finite(values: np.ndarray, air, info) -> None:
    """NaN and infinite values (float pixel data, or overflowing rescales) become air, and are said."""
    bad = ~np.isfinite(values)
    count = int(bad.sum())
    if not count:
        return
    finite = values[~bad]
    fill = air if air is not None else (float(finite.min()) if finite.size else 0.0)
    values[bad] = fill
    info["non_finite"] = {"voxels": count, "replaced_by": fill}
    info["warnings"].append(f"{count} NaN or infinite value(s) replaced by {fill:g}")


def _container_dtype(frames: list[Frame]) -> np.dtype:
    first = frames[0]
    if first.float_bits:
        return np.dtype(np.float32 if first.float_bits == 32 else np.float64)
    bits, signed = first.bits_allocated, first.pixel_representation == 1
    if bits == 16 and not signed and max(f.bits_stored for f in frames) <= 15:
        return np.dtype(np.int16)
    kinds = {8: (np.uint8, np.int8), 16: (np.uint16, np.int16), 32: (np.uint32, np.int32)}
    if bits in kinds:
        return np.dtype(kinds[bits][int(signed)])
    if bits == 1:
        return np.dtype(np.uint8)
    raise DicomError(f"BitsAllocated {bits} is not supported", first.path)


def _is_native(frame: Frame) -> bool:
    return (
        frame.pixel_offset is not None
        and not frame.float_bits
        and frame.transfer_syntax in NATIVE_LITTLE_ENDIAN
        and frame.samples_per_pixel == 1
        and frame.bits_allocated in (8, 16, 32)
    )


def _read_native(frame: Frame, target: np.ndarray) -> None:
    try:
        with open(frame.path, "rb") as fp:
            fp.seek(frame.pixel_offset)
            count = fp.readinto(target)
    except OSError as exc:
        raise DicomError(f"cannot read pixel data ({exc.strerror or exc})", frame.path) from None
    if count != target.nbytes:
        raise DicomError(
            f"truncated pixel data: frame {frame.frame_index} needs {target.nbytes} bytes, found {count}",
            frame.path,
        )


def _decode_with_pydicom(frame: Frame, cache: dict) -> np.ndarray:
    pixels = cache.get(frame.path)
    if pixels is None:
        syntax = UID(frame.transfer_syntax)
        try:
            ds = pydicom.dcmread(frame.path)
            pixels = ds.pixel_array
        except Exception as exc:
            raise DicomError(_decode_failure(syntax, exc), frame.path) from None
        if frame.n_frames_in_file > 1:
            cache.clear()
            cache[frame.path] = pixels
    array = pixels[frame.frame_index] if frame.n_frames_in_file > 1 else pixels
    if array.shape != (frame.rows, frame.columns):
        raise DicomError(
            f"decoded frame has shape {array.shape}, header says {(frame.rows, frame.columns)}", frame.path
        )
    return array


def _decode_failure(syntax: UID, exc: Exception) -> str:
    name = syntax.name if syntax.is_valid else repr(str(syntax))
    text = " ".join(str(exc).split())  # one line: pydicom lists each decoder's failure on its own
    try:
        compressed = syntax.is_compressed
    except ValueError:  # not a transfer syntax pydicom knows
        return f"cannot decode pixel data of unknown transfer syntax {name} ({type(exc).__name__}: {text})"
    if compressed and ("plugin" in text.lower() or "missing" in text.lower() or "no " in text.lower()):
        return (
            f"cannot decode {name} pixel data: no codec available "
            f"(install pylibjpeg, pylibjpeg-libjpeg and pylibjpeg-openjpeg); pydicom said: {text}"
        )
    return f"cannot decode {name} pixel data ({type(exc).__name__}: {text})"


def _within_bits_stored(frame: Frame, low: int, high: int) -> bool:
    """Whether values from ``low`` to ``high`` already are what BitsStored allows, so that
    :func:`_fix_high_bits` would leave every one of them as it is."""
    unused = frame.bits_allocated - frame.bits_stored
    if unused <= 0 or frame.float_bits:
        return True
    if frame.pixel_representation == 1:
        half = 1 << (frame.bits_stored - 1)
        return -half <= low and high < half
    return 0 <= low and high < 1 << frame.bits_stored


def _fix_high_bits(values: np.ndarray, frame: Frame) -> None:
    unused = frame.bits_allocated - frame.bits_stored
    if unused <= 0 or frame.bits_allocated not in (8, 16, 32) or frame.float_bits:
        return
    if frame.pixel_representation == 1:
        np.left_shift(values, unused, out=values)
        np.right_shift(values, unused, out=values)
    else:
        unsigned = values.view(np.dtype(f"u{values.itemsize}"))
        np.bitwise_and(unsigned, (1 << frame.bits_stored) - 1, out=unsigned)


def _padding_range(frame: Frame):
    if frame.padding_value is None:
        return None
    values = [frame.padding_value] + ([frame.padding_limit] if frame.padding_limit is not None else [])
    if frame.pixel_representation == 1:  # (0028,0120) may have been read as US for signed data
        values = [
            v - (1 << frame.bits_allocated) if v >= 1 << (frame.bits_allocated - 1) else v for v in values
        ]
    return min(values), max(values)


def _stored_bounds(stored: np.ndarray, frames: list[Frame]) -> tuple[float, float]:
    """Bounds of the stored values: from BitsStored when that is tight enough, else measured."""
    first = frames[0]
    bits = max(f.bits_stored for f in frames)
    if first.pixel_representation == 1:
        return -(2.0 ** (bits - 1)), 2.0 ** (bits - 1) - 1
    return 0.0, 2.0**bits - 1


def _rescaled_range(stored, frames, slopes, intercepts) -> tuple[float, float]:
    low, high = _stored_bounds(stored, frames)
    ends = np.concatenate([slopes * low + intercepts, slopes * high + intercepts])
    if ends.min() >= -32768 and ends.max() <= 32767:
        return float(ends.min()), float(ends.max())
    measured = np.empty((len(frames), 2))
    for start, stop in _chunks(len(frames)):
        chunk = stored[start:stop].reshape(stop - start, -1)
        measured[start:stop, 0] = chunk.min(axis=1)
        measured[start:stop, 1] = chunk.max(axis=1)
    ends = np.concatenate([slopes * measured[:, 0] + intercepts, slopes * measured[:, 1] + intercepts])
    return float(ends.min()), float(ends.max())


def _rescale_int16(stored, slopes, intercepts) -> np.ndarray:
    if stored.dtype == np.int16:
        values = stored  # in place: int16 arithmetic wraps, and the final values are known to fit
    else:
        values = np.empty(stored.shape, dtype=np.int16)
    for start, stop in _chunks(len(slopes)):
        for k in range(start, stop):
            slope, intercept = int(slopes[k]), int(intercepts[k])
            if values is stored and slope == 1 and -32768 <= intercept <= 32767:
                if intercept:
                    np.add(values[k], np.int16(intercept), out=values[k], casting="unsafe")
            else:
                values[k] = stored[k].astype(np.int32) * slope + intercept
    return values


def _rescale_float32(stored, slopes, intercepts) -> np.ndarray:
    values = np.empty(stored.shape, dtype=np.float32)
    with np.errstate(over="ignore", invalid="ignore"):  # overflow becomes inf, handled by the caller
        for k in range(len(slopes)):
            values[k] = stored[k] * slopes[k] + intercepts[k]  # float64 per slice, rounded once
    return values


def _chunks(n: int):
    for start in range(0, n, _CHUNK_SLICES):
        yield start, min(n, start + _CHUNK_SLICES)
