"""The sampling domain shared by the mesh reference and the distance grid (docs/design.md, Signs,
bounds, sampling domain): the scene bounds padded by 3 samples per side, N samples along the
longest padded axis, isotropic h."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

PAD = 3
EXTENT_ROUNDING = (
    1e-9  # an extent that is a whole number of spacings, up to rounding, gets no extra sample
)


@dataclass(frozen=True)
class Grid:
    """Sample points origin + h * (ix, iy, iz) for i < shape."""

    origin: np.ndarray  # (3,) float64
    h: float
    shape: tuple

    @property
    def count(self) -> int:
        return int(np.prod(self.shape))

    def axes(self) -> list[np.ndarray]:
        return [self.origin[i] + self.h * np.arange(self.shape[i]) for i in range(3)]


def sampling_grid(bounds: np.ndarray, res: int, *, cube: bool = False) -> Grid:
    """The grid over `bounds` ((2, 3) float64) with `res` samples along the longest axis."""
    lo, hi = np.asarray(bounds[0], float), np.asarray(bounds[1], float)
    ext = hi - lo
    h = float(ext.max()) / (res - 1 - 2 * PAD)
    if cube:
        c = (lo + hi) / 2
        return Grid(c - h * (res - 1) / 2, h, (res, res, res))
    n = tuple(int(min(res, math.ceil(e / h - EXTENT_ROUNDING) + 1 + 2 * PAD)) for e in ext)
    # centre the samples on the bounds along the shorter axes
    origin = (lo + hi) / 2 - h * (np.array(n) - 1) / 2
    return Grid(origin, h, n)


def available_bytes() -> int:
    """Memory available to this process (MemAvailable), or a conservative 4 GiB if unknown."""
    try:
        with open("/proc/meminfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError):
        return 4 << 30


def check_memory(
    nbytes: int,
    what: str,
    flag: str = "--res",
    fraction: float = 0.7,
    fix: str = "use a lower resolution",
) -> None:
    """Refuse, before allocating, a request that will not fit in `fraction` of available memory."""
    avail = available_bytes()
    if nbytes > fraction * avail:
        raise InputError(
            flag,
            "",
            f"{what} needs about {nbytes / 2**30:.2f} GiB, more than "
            f"{fraction:.0%} of the {avail / 2**30:.2f} GiB available; {fix}",
        )


def sample(
    f, grid: Grid, *, dtype=np.float64, block_bytes: int = 64 << 20, progress=None
) -> np.ndarray:
    """Evaluate f ((..., 3) float64 -> (...)) at every grid point, in slabs along x.

    Returns
    -------
    values : (nx, ny, nz) `dtype`
    """
    nx, ny, nz = grid.shape
    out = np.empty(grid.shape, dtype)
    ax = grid.axes()
    yz = np.stack(np.meshgrid(ax[1], ax[2], indexing="ij"), -1)  # (ny, nz, 2)
    per_slab = ny * nz * 3 * 8 * 8  # points plus the evaluator's temporaries
    step = max(1, block_bytes // per_slab)
    for s in range(0, nx, step):
        xs = ax[0][s : s + step]
        p = np.empty((len(xs), ny, nz, 3))
        p[..., 0] = xs[:, None, None]
        p[..., 1:] = yz[None]
        out[s : s + step] = f(p)
        if progress is not None:
            progress(len(xs))
    return out
