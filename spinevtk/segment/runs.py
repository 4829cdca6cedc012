"""Connected components on runs of voxels: a mask is held as its maximal runs of True along x
(:class:`_Runs`), and runs in neighbouring rows that overlap are linked into components numbered as
:func:`scipy.ndimage.label` numbers its labels (the raster order of their first voxel). Above
``_MAX_RUN_FRACTION`` runs per voxel, scipy's labelling is faster and is used instead, with the
same result."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from ._input import _slabs

_MAX_RUN_FRACTION = 1 / 24  # above this many runs per voxel, scipy's labelling is faster


@dataclass(frozen=True)
class _Runs:
    """Maximal runs of True voxels along x in an array of ``shape``, in raster order.

    ``row`` is z * ny + y; ``x0``/``x1`` are the first and one-past-last x. After :meth:`link`,
    ``comp`` numbers the connected components in the raster order of their first voxel, as
    :func:`scipy.ndimage.label` numbers its labels.
    """

    shape: tuple
    row: np.ndarray
    x0: np.ndarray
    x1: np.ndarray
    comp: np.ndarray | None = None
    count: int = 0

    @classmethod
    def of(cls, mask):
        return cls.from_bounds(*_run_bounds(mask), mask.shape)

    @classmethod
    def from_slabs(cls, values, inside, predicate):
        """Runs of ``predicate(slab) & inside`` without a full-size temporary."""
        nz, ny, nx = values.shape
        starts, ends = [], []
        for z0, chunk, keep in _slabs(values, inside):
            mask = predicate(chunk)
            if keep is not None:
                mask &= keep
            s, e = _run_bounds(mask)
            starts.append(s + z0 * ny * nx)
            ends.append(e + z0 * ny * nx)
        return cls.from_bounds(np.concatenate(starts), np.concatenate(ends), values.shape)

    @classmethod
    def from_bounds(cls, starts, ends, shape):
        row = starts // shape[-1]
        return cls(tuple(shape), row, starts - row * shape[-1], ends - row * shape[-1])

    @property
    def size(self):
        return self.row.size

    @property
    def length(self):
        return self.x1 - self.x0

    @property
    def starts(self):
        return self.row * self.shape[-1] + self.x0

    def link(self, connectivity):
        """The same runs with their connected components."""
        if self.size > _MAX_RUN_FRACTION * np.prod(self.shape):
            mask = _fill_spans(self.starts, self.starts + self.length, int(np.prod(self.shape)))
            labels, count = ndimage.label(
                mask.reshape(self.shape), ndimage.generate_binary_structure(3, connectivity)
            )
            return replace(self, comp=labels.reshape(-1)[self.starts] - 1, count=int(count))
        count, comp = _link_runs(self.row, self.x0, self.x1, self.shape, connectivity)
        return replace(self, comp=comp, count=count)

    def sizes(self):
        return np.bincount(self.comp, weights=self.length, minlength=self.count).astype(np.int64)

    def stats(self):
        """Per component: voxels, centroid (x, y, z) and index bounding box (lo, hi) as (x, y, z)."""
        z, y = np.divmod(self.row, self.shape[1])
        n = self.length.astype(float)
        size = np.bincount(self.comp, weights=n, minlength=self.count)
        centre = np.column_stack(
            [
                np.bincount(self.comp, weights=n * c, minlength=self.count) / size
                for c in ((self.x0 + self.x1 - 1) / 2, y, z)
            ]
        )
        lo = np.full((self.count, 3), np.iinfo(np.int64).max)
        hi = np.full((self.count, 3), -1)
        for k, (first, last) in enumerate(((self.x0, self.x1 - 1), (y, y), (z, z))):
            np.minimum.at(lo[:, k], self.comp, first)
            np.maximum.at(hi[:, k], self.comp, last)
        return size.astype(np.int64), centre, lo, hi

    def paint(self, keep, pad):
        """(box, bool array of the box padded by ``pad``) holding the runs of the kept components."""
        sel = slice(None) if keep is None else keep[self.comp]
        row, x0, x1 = self.row[sel], self.x0[sel], self.x1[sel]
        z, y = np.divmod(row, self.shape[1])
        lo = np.array([z.min(), y.min(), x0.min()])
        hi = np.array([z.max() + 1, y.max() + 1, x1.max()])
        shape = tuple(int(h - low + 2 * p) for low, h, p in zip(lo, hi, pad))
        start = ((z - lo[0] + pad[0]) * shape[1] + (y - lo[1] + pad[1])) * shape[2] + (x0 - lo[2] + pad[2])
        work = _fill_spans(start, start + (x1 - x0), int(np.prod(shape))).reshape(shape)
        return tuple(slice(int(low), int(h)) for low, h in zip(lo, hi)), work


def _run_bounds(mask):
    """Flat start and end (exclusive) of the runs of True along the last axis."""
    nx = mask.shape[-1]
    flat = mask.reshape(-1).view(np.int8)
    change = np.flatnonzero(flat[1:] != flat[:-1]) + 1
    rising = flat[change].astype(bool)
    starts, ends = change[rising], change[~rising]
    if flat[0]:
        starts = np.r_[0, starts]
    if flat[-1]:
        ends = np.r_[ends, flat.size]
    rows = mask.reshape(-1, nx)
    crossing = (np.flatnonzero(rows[:-1, -1] & rows[1:, 0]) + 1) * nx  # a run wrapping into the next row
    if crossing.size:
        starts, ends = np.sort(np.r_[starts, crossing]), np.sort(np.r_[ends, crossing])
    return starts, ends


def _complement(starts, ends, size, nx):
    """Runs of False of a flat array of ``size`` (rows of ``nx``) whose runs of True are given."""
    gap_start, gap_end = np.r_[0, ends], np.r_[starts, size]
    edges = np.arange(nx, size, nx)
    split = edges[~(_contains(starts, edges) | _contains(ends, edges))]  # a row edge inside a gap cuts it
    gap_start, gap_end = np.sort(np.r_[gap_start, split]), np.sort(np.r_[gap_end, split])
    nonempty = gap_end > gap_start
    return gap_start[nonempty], gap_end[nonempty]


def _contains(sorted_values, queries):
    """Whether each query is one of the sorted values (np.isin, without hashing)."""
    if sorted_values.size == 0:
        return np.zeros(queries.shape, bool)
    pos = np.minimum(np.searchsorted(sorted_values, queries), sorted_values.size - 1)
    return sorted_values[pos] == queries


def _link_runs(row, x0, x1, shape, connectivity):
    """Connected components of runs: runs in neighbouring rows touch if their x ranges overlap."""
    nz, ny, nx = shape
    n = row.size
    if n == 0:
        return 0, np.zeros(0, np.intp)
    width = nx + 2  # keys of different rows never interleave, even with a tolerance of 1
    start_key, end_key = row * width + x0, row * width + (x1 - 1)
    z, y = np.divmod(row, ny)
    src, dst = [np.zeros(0, np.intp)], [np.zeros(0, np.intp)]
    for dz, dy in ((0, 1), (1, -1), (1, 0), (1, 1)):
        steps = abs(dz) + abs(dy)
        if steps > connectivity:
            continue
        tol = 1 if steps < connectivity else 0  # diagonal neighbours along x
        ok = (z + dz < nz) & (y + dy >= 0) & (y + dy < ny)
        target = (row + dz * ny + dy) * width
        lo = np.searchsorted(end_key, target + x0 - tol, side="left")
        hi = np.searchsorted(start_key, target + (x1 - 1) + tol, side="right")
        count = np.where(ok, np.maximum(hi - lo, 0), 0)
        total = int(count.sum())
        if total:
            src.append(np.repeat(np.arange(n), count))
            dst.append(np.repeat(lo - (np.cumsum(count) - count), count) + np.arange(total))
    src, dst = np.concatenate(src), np.concatenate(dst)
    graph = sparse.coo_matrix((np.ones(src.size, np.int8), (src, dst)), shape=(n, n)).tocsr()
    count, comp = csgraph.connected_components(graph, directed=False)
    return int(count), comp  # numbered from node 0 up: the raster order of the first run


def _fill_spans(start, stop, size):
    """Flat bool array of ``size`` with [start, stop) True; spans sorted and disjoint."""
    if start.size == 0:
        return np.zeros(size, bool)
    counts = np.empty(2 * start.size + 1, np.int64)
    counts[0] = start[0]
    counts[1:-1:2] = stop - start
    counts[2:-1:2] = start[1:] - stop[:-1]
    counts[-1] = size - stop[-1]
    pattern = np.zeros(counts.size, bool)
    pattern[1::2] = True
    return np.repeat(pattern, counts)
