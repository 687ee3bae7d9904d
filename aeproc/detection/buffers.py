"""The memory the detection settings ask for, checked against the budget before any reading.

A feature window (pretrigger + the longest hit), a pretrigger and an FFT length each size
buffers that hold that many samples at once (the block as read, its float64 copy, the
spectrum's zero-padded input and complex output). :func:`check_buffers` computes those sizes
from the settings and the sampling rate and refuses, with
:func:`aeproc.core.budget.check_budget`, a setting that would not fit in the memory budget
(``AEPROC_MEMORY_BUDGET_GB``): a one-line error naming the setting, its value and the size it
would need, before a sample is read — not a machine swapping minutes later.
"""

from __future__ import annotations

import math

from aeproc.core.budget import check_budget
from aeproc.settings.detection import Detection

__all__ = ["BYTES_PER_SPECTRUM_SAMPLE", "BYTES_PER_WINDOW_SAMPLE", "check_buffers"]

#: Bytes per sample of a feature window: the block as read (≤ 8) and its float64 copy.
BYTES_PER_WINDOW_SAMPLE = 16
#: Bytes per FFT point: the float64 input and half as many complex128 outputs, and the
#: power spectrum (float64, half).
BYTES_PER_SPECTRUM_SAMPLE = 8 + 8 + 4


def _samples(seconds: float | None, fs: float) -> float:
    """``seconds × fs`` samples, as a float (a huge value must not overflow an int)."""
    return 0.0 if seconds is None else math.ceil(float(seconds) * fs) if math.isfinite(
        float(seconds) * fs) else math.inf


def _pow2(n: float) -> float:
    """The next power of two ≥ ``n`` (as the spectral features take it)."""
    return 2.0 ** math.ceil(math.log2(max(n, 1.0))) if math.isfinite(n) else math.inf


def check_buffers(s: Detection, *, fs: float) -> None:
    """Refuse detection settings whose buffers at ``fs`` would exceed the memory budget.

    Parameters
    ----------
    s : aeproc.settings.Detection
        The settings: ``pretrigger_s``, ``max_duration_s`` (threshold) or ``max_len_s``
        (STA/LTA), ``nfft``.
    fs : float
        Sampling rate of the trace (Hz).

    Raises
    ------
    aeproc.core.errors.AeprocError
        A setting whose buffer would not fit, named with its value and the size it needs.

    Examples
    --------
    >>> check_buffers(Detection(), fs=1e6)
    >>> try:
    ...     check_buffers(Detection().with_options(pretrigger_s=1e6), fs=1e6)
    ... except ValueError as exc:
    ...     print(str(exc).split(" needs")[0])
    pretrigger_s = 1000000.0
    """
    n_pre = _samples(s.hits.pretrigger_s, fs)
    check_budget("pretrigger_s", s.hits.pretrigger_s, n_pre * BYTES_PER_WINDOW_SAMPLE,
                 what="feature-window buffers (pretrigger × fs samples)")
    if s.method == "threshold":
        dur_name, dur = "max_duration_s", s.hits.max_duration_s
    else:
        dur_name, dur = "max_len_s", s.stalta.max_len_s
    if dur is not None:
        n_hit = _samples(dur, fs) + 1
        nfft = s.features.nfft or _pow2(n_hit)
        need = ((n_pre + n_hit) * BYTES_PER_WINDOW_SAMPLE
                + (0 if s.features.nfft else nfft * BYTES_PER_SPECTRUM_SAMPLE))
        check_budget(dur_name, dur, need,
                     what="feature-window and spectrum buffers (longest hit × fs samples)")
    if s.features.nfft is not None:
        check_budget("nfft", s.features.nfft, s.features.nfft * BYTES_PER_SPECTRUM_SAMPLE,
                     what="spectrum buffers (nfft points)")
