"""Moving-window statistics over a non-uniformly sampled, monotone abscissa.

The scan-rate adapters sample their inputs at uniform physical time ``t``, hence at
non-uniform scan progress ``tau`` (``dtau = eps dt``). Their line metric, their delayed
scan rate and their gradient estimator are windows *in tau*. This module's one job is
those windows, each in O(1) amortised time per sample and without re-scanning:

- :class:`MovingMax`: ``max`` over ``[tau - width, tau]`` (monotone deque).
- :class:`MovingArgMax`: the same maximum, with where it lies in ``tau`` and a second
  signal's value there (the robust law asks which scan rate made the line maximum).
- :class:`MovingIntegral`: ``integral`` over ``[tau - width, tau]`` (running sum of
  trapezoids in a deque, periodically re-summed exactly so that it does not drift).
- :class:`DelayLine`: the value at ``tau - delay``.

Conventions shared by all three
-------------------------------
- A window sees the *piecewise-linear interpolant* of its samples. The sample just
  before the trailing edge is kept, so the partial interval at the edge is handled by
  interpolation rather than by including or dropping whole samples.
- ``tau`` must be non-decreasing from one sample to the next (a repeated ``tau`` adds a
  zero-length interval); a decreasing ``tau`` raises :class:`ValueError`.
- Before a full window of history exists, a window covers the samples so far: the
  integral counts the missing history as zero, the maximum ignores it, and the delay
  line holds its first sample.
- :meth:`snapshot` returns an independent copy of the whole state (buffers included)
  and :meth:`restore` reinstates one; a snapshot can be restored any number of times.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

__all__ = ["DelayLine", "MovingArgMax", "MovingIntegral", "MovingMax"]


def _check_width(name: str, value: float, *, allow_zero: bool) -> float:
    value = float(value)
    ok = math.isfinite(value) and (value >= 0.0 if allow_zero else value > 0.0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be a finite number {bound}, got {value!r}")
    return value


def _decreasing(tau: float, last: float) -> ValueError:
    return ValueError(f"tau must be non-decreasing: got {tau!r} after {last!r}")


class MovingMax:
    """Maximum of a signal over the trailing window ``[tau - width, tau]``.

    Parameters
    ----------
    width : float
        Window length in ``tau`` (> 0).

    Notes
    -----
    The result is the maximum of the piecewise-linear interpolant of the samples over
    the window: the maximum of the samples inside it and of the interpolated value at
    the trailing edge. A monotone (non-increasing) deque gives O(1) amortised cost.
    """

    __slots__ = ("_edge_samples", "_mono", "value", "width")

    def __init__(self, width: float) -> None:
        self.width = _check_width("MovingMax width", width, allow_zero=False)
        self._mono: deque[tuple[float, float]] = deque()
        # Samples from the one just before the trailing edge on: for the edge value.
        self._edge_samples: deque[tuple[float, float]] = deque()
        self.value = 0.0

    def reset(self) -> None:
        """Forget all samples."""
        self._mono.clear()
        self._edge_samples.clear()
        self.value = 0.0

    def push(self, tau: float, value: float) -> float:
        """Add the sample ``(tau, value)`` and return the maximum over the window."""
        edge_samples = self._edge_samples
        if edge_samples and tau < edge_samples[-1][0]:
            raise _decreasing(tau, edge_samples[-1][0])
        sample = (tau, value)
        edge_samples.append(sample)
        mono = self._mono
        while mono and mono[-1][1] <= value:
            mono.pop()
        mono.append(sample)
        edge = tau - self.width
        while mono[0][0] < edge:
            mono.popleft()
        best = mono[0][1]
        while len(edge_samples) > 1 and edge_samples[1][0] <= edge:
            edge_samples.popleft()
        t0, v0 = edge_samples[0]
        if t0 < edge:
            # edge_samples[1] lies inside the window (tau > edge since width > 0).
            t1, v1 = edge_samples[1]
            v_edge = v0 + (v1 - v0) * ((edge - t0) / (t1 - t0))
            if v_edge > best:
                best = v_edge
        self.value = best
        return best

    def snapshot(self) -> tuple[Any, ...]:
        """An independent copy of the state."""
        return (tuple(self._mono), tuple(self._edge_samples), self.value)

    def restore(self, snap: tuple[Any, ...]) -> None:
        """Reinstate a state returned by :meth:`snapshot`."""
        mono, edge_samples, value = snap
        self._mono = deque(mono)
        self._edge_samples = deque(edge_samples)
        self.value = value


class MovingArgMax:
    """:class:`MovingMax` that also says where the maximum lies and what rode with it.

    Each sample carries a payload (a second signal sampled with it). :meth:`push` returns
    the same maximum as :class:`MovingMax`, and sets :attr:`tau_at` (its ``tau``) and
    :attr:`payload_at` (the payload there, interpolated like the value when the maximum is
    the interpolated trailing edge). Among equal maxima the newest sample counts.

    Parameters
    ----------
    width : float
        Window length in ``tau`` (> 0).
    """

    __slots__ = ("_edge_samples", "_mono", "payload_at", "tau_at", "value", "width")

    def __init__(self, width: float) -> None:
        self.width = _check_width("MovingArgMax width", width, allow_zero=False)
        self._mono: deque[tuple[float, float, float]] = deque()
        self._edge_samples: deque[tuple[float, float, float]] = deque()
        self.value = 0.0
        self.tau_at = 0.0
        self.payload_at = 0.0

    def reset(self) -> None:
        """Forget all samples."""
        self._mono.clear()
        self._edge_samples.clear()
        self.value = self.tau_at = self.payload_at = 0.0

    def push(self, tau: float, value: float, payload: float) -> float:
        """Add the sample ``(tau, value, payload)`` and return the maximum over the window."""
        edge_samples = self._edge_samples
        if edge_samples and tau < edge_samples[-1][0]:
            raise _decreasing(tau, edge_samples[-1][0])
        sample = (tau, value, payload)
        edge_samples.append(sample)
        mono = self._mono
        while mono and mono[-1][1] <= value:
            mono.pop()
        mono.append(sample)
        edge = tau - self.width
        while mono[0][0] < edge:
            mono.popleft()
        tau_at, best, payload_at = mono[0]
        while len(edge_samples) > 1 and edge_samples[1][0] <= edge:
            edge_samples.popleft()
        t0, v0, p0 = edge_samples[0]
        if t0 < edge:
            t1, v1, p1 = edge_samples[1]
            fraction = (edge - t0) / (t1 - t0)
            v_edge = v0 + (v1 - v0) * fraction
            if v_edge > best:
                best = v_edge
                tau_at = edge
                payload_at = p0 + (p1 - p0) * fraction
        self.value = best
        self.tau_at = tau_at
        self.payload_at = payload_at
        return best

    def snapshot(self) -> tuple[Any, ...]:
        """An independent copy of the state."""
        return (tuple(self._mono), tuple(self._edge_samples), self.value, self.tau_at,
                self.payload_at)

    def restore(self, snap: tuple[Any, ...]) -> None:
        """Reinstate a state returned by :meth:`snapshot`."""
        mono, edge_samples, self.value, self.tau_at, self.payload_at = snap
        self._mono = deque(mono)
        self._edge_samples = deque(edge_samples)


class MovingIntegral:
    """Integral of a signal over the trailing window ``[tau - width, tau]``.

    Parameters
    ----------
    width : float
        Window length in ``tau`` (> 0).

    Notes
    -----
    The integral is that of the piecewise-linear interpolant of the samples
    (trapezoids between samples, and the exact part of the trapezoid that straddles the
    trailing edge). A running sum of the trapezoid areas in the window is updated by
    adding the newest and subtracting the expired ones; every so many samples (at least
    once per window length) it is recomputed exactly with :func:`math.fsum`, so
    rounding errors cannot accumulate over a long scan. Cost: O(1) amortised.
    """

    __slots__ = ("_areas", "_countdown", "_samples", "_total", "value", "width")

    _MIN_RESUM = 256

    def __init__(self, width: float) -> None:
        self.width = _check_width("MovingIntegral width", width, allow_zero=False)
        self._samples: deque[tuple[float, float]] = deque()
        # _areas[i] is the trapezoid between _samples[i] and _samples[i + 1].
        self._areas: deque[float] = deque()
        self._total = 0.0
        self._countdown = self._MIN_RESUM
        self.value = 0.0

    def reset(self) -> None:
        """Forget all samples."""
        self._samples.clear()
        self._areas.clear()
        self._total = 0.0
        self._countdown = self._MIN_RESUM
        self.value = 0.0

    def push(self, tau: float, value: float) -> float:
        """Add the sample ``(tau, value)`` and return the integral over the window."""
        samples = self._samples
        areas = self._areas
        if samples:
            t_last, v_last = samples[-1]
            if tau < t_last:
                raise _decreasing(tau, t_last)
            area = 0.5 * (tau - t_last) * (value + v_last)
            areas.append(area)
            self._total += area
        samples.append((tau, value))
        edge = tau - self.width
        while len(samples) > 1 and samples[1][0] <= edge:
            samples.popleft()
            self._total -= areas.popleft()
        self._countdown -= 1
        if self._countdown <= 0:
            self._total = math.fsum(areas)
            self._countdown = max(self._MIN_RESUM, len(areas))
        total = self._total
        t0, v0 = samples[0]
        if t0 < edge:
            # Remove the part of the first trapezoid that lies before the edge.
            t1, v1 = samples[1]
            v_edge = v0 + (v1 - v0) * ((edge - t0) / (t1 - t0))
            total -= 0.5 * (edge - t0) * (v0 + v_edge)
        self.value = total
        return total

    def snapshot(self) -> tuple[Any, ...]:
        """An independent copy of the state."""
        return (tuple(self._samples), tuple(self._areas), self._total, self._countdown,
                self.value)

    def restore(self, snap: tuple[Any, ...]) -> None:
        """Reinstate a state returned by :meth:`snapshot`."""
        samples, areas, total, countdown, value = snap
        self._samples = deque(samples)
        self._areas = deque(areas)
        self._total = total
        self._countdown = countdown
        self.value = value


class DelayLine:
    """The value a signal had ``delay`` earlier in ``tau``.

    Parameters
    ----------
    delay : float
        Delay in ``tau`` (>= 0; zero returns the newest sample).

    Notes
    -----
    The delayed value is the piecewise-linear interpolant of the samples at
    ``tau - delay``; before the first sample it is the first sample (the signal is held
    at its initial value for negative ``tau``). Only the samples from the one just
    before ``tau - delay`` on are kept.
    """

    __slots__ = ("_samples", "delay", "value")

    def __init__(self, delay: float) -> None:
        self.delay = _check_width("DelayLine delay", delay, allow_zero=True)
        self._samples: deque[tuple[float, float]] = deque()
        self.value = 0.0

    def reset(self) -> None:
        """Forget all samples."""
        self._samples.clear()
        self.value = 0.0

    def push(self, tau: float, value: float) -> float:
        """Add the sample ``(tau, value)`` and return the value at ``tau - delay``."""
        samples = self._samples
        if samples and tau < samples[-1][0]:
            raise _decreasing(tau, samples[-1][0])
        samples.append((tau, value))
        target = tau - self.delay
        while len(samples) > 1 and samples[1][0] <= target:
            samples.popleft()
        t0, v0 = samples[0]
        if t0 < target:
            t1, v1 = samples[1]
            v0 = v0 + (v1 - v0) * ((target - t0) / (t1 - t0))
        self.value = v0
        return v0

    def snapshot(self) -> tuple[Any, ...]:
        """An independent copy of the state."""
        return (tuple(self._samples), self.value)

    def restore(self, snap: tuple[Any, ...]) -> None:
        """Reinstate a state returned by :meth:`snapshot`."""
        samples, value = snap
        self._samples = deque(samples)
        self.value = value
