"""Signal analysis used by summaries, tests and (later) the diagnosis node.

Pure numpy; every function takes uniformly sampled arrays with their sample times in s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Window:
    """A time window [t0, t1) in s."""

    t0: float
    t1: float

    def mask(self, t: np.ndarray) -> np.ndarray:
        """Boolean mask of the samples ``t`` (s) inside the window."""
        return (t >= self.t0) & (t < self.t1)


def amplitude_spectrum(t: np.ndarray, x: np.ndarray, pad: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """One-sided amplitude spectrum of ``x`` (mean removed, Hann window, zero-padded).

    Args:
        t: sample times in s, uniform, shape (n,).
        x: samples, shape (n,).
        pad: zero-padding factor (interpolates the spectrum for locating lines).

    Returns:
        (frequencies in Hz, amplitudes in units of ``x``), each shape (n//2 + 1,).
    """
    if t.size < 4:
        raise ValueError("need at least 4 samples for a spectrum")
    dt = float(t[1] - t[0])
    w = np.hanning(x.size)
    n = x.size * max(1, pad)
    y = np.fft.rfft((x - x.mean()) * w, n)
    amp = 2.0 * np.abs(y) / w.sum()
    return np.fft.rfftfreq(n, dt), amp


def dominant_frequency(t: np.ndarray, x: np.ndarray, f_min: float = 1.0) -> float:
    """Frequency (Hz) of the largest spectral line of ``x`` above ``f_min`` Hz."""
    f, a = amplitude_spectrum(t, x)
    sel = f >= f_min
    return float(f[sel][np.argmax(a[sel])])


def phases(change_times: list[float], t_end: float, t_start: float = 0.0) -> list[Window]:
    """Windows between consecutive set-point changes (and the run's end)."""
    edges = sorted({t_start, *[t for t in change_times if t_start < t < t_end], t_end})
    return [Window(a, b) for a, b in zip(edges[:-1], edges[1:])]


def tail(w: Window, fraction: float) -> Window:
    """The last ``fraction`` (0..1] of a window: its most stationary part."""
    return Window(w.t1 - fraction * (w.t1 - w.t0), w.t1)
