r"""The omni-wheel vibration in a recorded signal: its spectrogram and each wheel's expected ripple
frequency :math:`f_j = n\,|\dot\varphi_j| / 2\pi` (docs/ripple.md).

numpy's FFT does the work: a Hann-windowed short-time Fourier transform, zero-padded, whose peak
near each expected frequency is located by a parabola through the log power of its three bins.
"""

from __future__ import annotations

import numpy as np

__all__ = ["wheel_frequencies", "spectrogram", "peak_frequencies", "band_power"]


def wheel_frequencies(t, enc, switches) -> np.ndarray:
    r"""Expected ripple frequency of each wheel (Hz), shape ``enc.shape``: :math:`n|\dot\varphi_j|/2\pi`
    with :math:`\dot\varphi_j` the central difference of the encoder angles ``enc`` (rad, one column
    per wheel) at the sample times ``t`` (s)."""
    return switches * np.abs(np.gradient(np.asarray(enc, float), np.asarray(t, float), axis=0)) / (2 * np.pi)


def spectrogram(t, x, window, pad=16):
    """Short-time power spectrum of the signals ``x`` (one column each, summed over columns, the
    linear trend of each frame removed, so that the body's slow motion does not leak):
    ``(centres (s), frequencies (Hz), power (frames x bins))``, Hann frames of ``window`` seconds
    every quarter window, zero-padded ``pad`` times."""
    t, x = np.asarray(t, float), np.asarray(x, float).reshape(len(t), -1)
    h = t[1] - t[0]
    n = int(round(window / h))
    hop, w = max(1, n // 4), np.hanning(n)
    starts = np.arange(0, len(t) - n + 1, hop)
    freqs = np.fft.rfftfreq(pad * n, h)
    power = np.empty((len(starts), len(freqs)))
    ramp = np.column_stack([np.ones(n), np.linspace(-1.0, 1.0, n)])
    for i, s in enumerate(starts):
        seg = x[s : s + n] - ramp @ np.linalg.lstsq(ramp, x[s : s + n], rcond=None)[0]  # the frame's trend removed
        power[i] = (np.abs(np.fft.rfft(w[:, None] * seg, pad * n, axis=0)) ** 2).sum(axis=1)
    return t[starts + n // 2], freqs, power


def peak_frequencies(freqs, power, expected, band=0.15):
    """Per frame and wheel, the frequency (Hz) of the largest power within ``band`` (relative) of the
    ``expected`` one (frames x wheels), refined by a parabola through the log power of the peak bin
    and its neighbours; NaN where the band holds fewer than three bins."""
    out = np.full(expected.shape, np.nan)
    df = freqs[1] - freqs[0]
    for i, row in enumerate(expected):
        for j, fe in enumerate(row):
            k = np.nonzero((freqs > (1 - band) * fe) & (freqs < (1 + band) * fe))[0]
            if len(k) < 3:
                continue
            m = k[np.argmax(power[i, k])]
            if m in (k[0], k[-1]):
                out[i, j] = freqs[m]
                continue
            a, b, c = np.log(power[i, m - 1 : m + 2])
            out[i, j] = freqs[m] + 0.5 * df * (a - c) / (a - 2 * b + c)
    return out


def band_power(t, x, expected, window, band, f_min):
    """Mean over the frames of the spectrogram of ``x`` of its power (per sample, in the signals'
    unit squared) within ``band`` (relative) of each of the ``expected`` frequencies (Hz, one column
    per wheel, at the sample times ``t``), those below ``f_min`` left out; 0 if none is left.

    The power of a frame is normalised so that a sinusoid of amplitude a gives a^2 / 2 (Parseval
    over the Hann window)."""
    centres, freqs, power = spectrogram(t, x, window, pad=1)
    n = int(round(window / (t[1] - t[0])))
    scale = 2.0 / (n * np.sum(np.hanning(n) ** 2))  # one-sided, per sample
    f = np.asarray(expected, float)[np.searchsorted(t, centres)]
    total, frames = 0.0, 0
    for i, row in enumerate(f):
        lines = row[row >= f_min]
        if not lines.size:
            continue
        frames += 1
        near = np.zeros(len(freqs), bool)
        for fe in lines:
            near |= np.abs(freqs - fe) <= max(band * fe, 2 * freqs[1])  # at least the Hann main lobe
        total += scale * float(np.sum(power[i, near]))
    return total / frames if frames else 0.0
