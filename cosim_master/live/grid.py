"""The AFM images while they form: the final images' own binning, read before the end.

This module's one job is the live images. :class:`LiveGrid` *is* the
:class:`~cosim_master.observers.images.AfmImageObserver` of ``cosim run`` (same extent,
pixels, unit conversions, actual-XY binning of raster and spiral paths alike, one image
per scan), fed the same rows, with two differences: it never writes files, and it shows
empty pixels as empty (NaN) instead of interpolating them, so the image visibly fills line
by line. It reads the observer's accumulators (``accumulated``), so the two cannot drift
apart (the tests compare them pixel for pixel).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from cosim_master.observers.base import RunInfo, RunStatus
from cosim_master.observers.images import AfmImageObserver

__all__ = ["MAX_DISPLAY_PIXELS", "LiveGrid"]

MAX_DISPLAY_PIXELS = 256  # per side sent to the page; finer grids are pooled


class LiveGrid(AfmImageObserver):
    """Topography (``-p_z``) and deflection (``e_z``) pixel means per scan, NaN where empty.

    Attributes
    ----------
    unavailable : str or None
        Why there are no images (a column missing, no scan size), else None.
    """

    def __init__(self) -> None:
        super().__init__(resolution=None, output_dir=None)
        self.unavailable: str | None = "the run has not started"

    def simulation_initialized(self, info: RunInfo) -> None:
        """Allocate the accumulators; a run without images says why in :attr:`unavailable`."""
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            super().simulation_initialized(info)
        self.unavailable = None if self._info is not None else \
            (str(caught[-1].message).partition(": ")[2] if caught else "no images")

    def finished(self, status: RunStatus) -> None:
        """Nothing: the run's own image observer writes the files."""

    @property
    def resolution(self) -> int:
        """Pixels per side of the grid (0 without images)."""
        return self._res if self._info is not None else 0

    @property
    def factors(self) -> tuple[float, float, float]:
        """Factors from the recorded units to um (XY), nm (``p_z``), nm (``e_z``)."""
        return self._xy_to_um, self._z_to_nm, self._e_to_nm

    def pixel_means(self, scan: int) -> tuple[np.ndarray, np.ndarray, int]:
        """Topography and deflection of scan ``scan`` (0-based) and its filled pixel count.

        Grids finer than :data:`MAX_DISPLAY_PIXELS` per side are pooled (sums and counts
        of ``k x k`` pixels), so the page gets at most that many.

        Returns
        -------
        topography, deflection : numpy.ndarray
            ``(n, n)`` float64 in nm, row ``j`` is ``y``, NaN where no sample fell yet.
        filled : int
            Pixels of the full grid with at least one sample.
        """
        res = self._res
        sums, counts = self.accumulated(scan)
        filled = int(np.count_nonzero(counts))
        pool = math.ceil(res / MAX_DISPLAY_PIXELS)
        if pool > 1:
            size = math.ceil(res / pool) * pool
            padded = np.zeros((3, size, size))
            padded[:2, :res, :res] = sums
            padded[2, :res, :res] = counts
            pooled = padded.reshape(3, size // pool, pool, size // pool, pool).sum(axis=(2, 4))
            sums, counts = pooled[:2], pooled[2]
        with np.errstate(invalid="ignore", divide="ignore"):
            means = sums / counts  # 0/0: NaN, the pixels not reached yet
        return means[0], means[1], filled
