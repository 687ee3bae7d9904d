# ruff: noqa: N815  (unit suffixes such as _V, _Pa, _kHz are the project convention)
"""Analysis settings: spectra, stress jumps, stacks and energy statistics.

TOML layout (every key optional)::

    [spectra]                       # Spectra (per role in a Processing table)
    spectrum_window_s = 5e-4
    spectrum_pretrigger_s = 0.0
    spectrum_max_events = 29
    peak_prominence_dB = 6.0

    [jumps]                         # Jumps
    min_drop_Pa = 30.0
    min_separation_s = 0.05

    [stacks]                        # Stacks
    align = "displacement"
    before = 4e-6                   # axis units: s (time) or m (displacement)
    after = 2e-6
    bins = 40
    precursor_window = [-1e-6, 0.0]
    rms_window_s = 1e-4
    n_boot = 1000
    n_null = 1000
    null_exclusion = 0.0
    coincidence_tolerance_m = 5e-6

    [statistics]                    # Statistics
    gof_boot = 200
    xmin_candidates = 400           # omit for the exact x_min scan (the default, as fast)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Literal

from aeproc.core.errors import AeprocError
from aeproc.settings._base import (
    Settings,
    choice,
    finite,
    non_negative,
    optional,
    positive,
    positive_int,
    set_field,
)

__all__ = ["Jumps", "Spectra", "Stacks", "Statistics"]


@dataclass(frozen=True)
class Spectra(Settings):
    """Average event spectra of one role (Fig. 8).

    Attributes
    ----------
    spectrum_window_s : float
        Frame length of each event spectrum (s).
    spectrum_pretrigger_s : float
        Part of the frame before each onset (s).
    spectrum_max_events : int or None
        Average at most this many events (the first ones; the paper used 29).
    peak_prominence_dB : float
        Smallest prominence of a reported spectral peak (at most 5).
    """

    spectrum_window_s: float = 5e-4
    spectrum_pretrigger_s: float = 0.0
    spectrum_max_events: int | None = None
    peak_prominence_dB: float = 6.0

    HELP: ClassVar[dict[str, str]] = {
        "spectrum_window_s": "frame length of the event spectra, s",
        "spectrum_pretrigger_s": "part of each spectrum frame before the onset, s",
        "spectrum_max_events": "average at most this many events' spectra",
        "peak_prominence_dB": "smallest prominence of a reported spectral peak, dB",
    }

    def __post_init__(self) -> None:
        set_field(self, "spectrum_window_s", positive("spectrum_window_s",
                                                      self.spectrum_window_s, unit="s"))
        set_field(self, "spectrum_pretrigger_s", non_negative(
            "spectrum_pretrigger_s", self.spectrum_pretrigger_s, unit="s"))
        set_field(self, "spectrum_max_events", optional(positive_int, "spectrum_max_events",
                                                        self.spectrum_max_events))
        set_field(self, "peak_prominence_dB", non_negative("peak_prominence_dB",
                                                           self.peak_prominence_dB, unit="dB"))


@dataclass(frozen=True)
class Jumps(Settings):
    """Stress-jump detection in the force trace.

    Attributes
    ----------
    min_drop_Pa : float
        Smallest stress drop that counts as a jump (the paper resolves > 30 Pa).
    min_separation_s : float or None
        Least time between jumps (default that of :func:`aeproc.analysis.jumps.find`).
    """

    min_drop_Pa: float = 30.0
    min_separation_s: float | None = None

    HELP: ClassVar[dict[str, str]] = {
        "min_drop_Pa": "smallest stress drop counted as a jump, Pa",
        "min_separation_s": "least time between two jumps, s",
    }

    def __post_init__(self) -> None:
        set_field(self, "min_drop_Pa", positive("min_drop_Pa", self.min_drop_Pa, unit="Pa"))
        set_field(self, "min_separation_s", optional(positive, "min_separation_s",
                                                     self.min_separation_s, unit="s"))


@dataclass(frozen=True)
class Stacks(Settings):
    """Superposed-epoch stacks around the jumps, their bands, nulls and the coincidence test.

    Attributes
    ----------
    align : {"time", "displacement"} or None
        Stack axis; default displacement when the shear rate is known.
    before, after : float or None
        Window in axis units (s or m); default 0.8 and 0.4 × the median jump interval.
    bins : int
        Bins of the event-activity stacks.
    precursor_window : (lo, hi) or None
        Window (axis units, relative to the jumps) tested against the null stack;
        default the last quarter of the pre-jump window.
    rms_window_s : float or None
        Window of the stacked HF RMS envelope; default a fifth of a stack bin.
    n_boot, n_null : int
        Bootstrap resamples and null-stack realisations (0 skips either).
    null_exclusion : float
        Keep null epochs this far from real jumps (axis units).
    coincidence_tolerance_m : float
        Displacement tolerance of the LF coincidence statistic (paper: 0.005 mm).
    """

    align: Literal["time", "displacement"] | None = None
    before: float | None = None
    after: float | None = None
    bins: int = 40
    precursor_window: tuple[float, float] | None = None
    rms_window_s: float | None = None
    n_boot: int = 1000
    n_null: int = 1000
    null_exclusion: float = 0.0
    coincidence_tolerance_m: float = 5e-6

    HELP: ClassVar[dict[str, str]] = {
        "align": "stack axis: time or displacement (default: displacement when the rate is known)",
        "before": "stack window before the jump, s or m (default 0.8 x median interval)",
        "after": "stack window after the jump, s or m (default 0.4 x median interval)",
        "bins": "bins of the activity stacks",
        "precursor_window": "window [lo, hi] tested against the null stack, s or m",
        "rms_window_s": "window of the stacked HF RMS envelope, s",
        "n_boot": "bootstrap resamples (0 skips)",
        "n_null": "null-stack realisations (0 skips)",
        "null_exclusion": "keep null epochs this far from real jumps, s or m",
        "coincidence_tolerance_m": "displacement tolerance of the LF coincidence, m",
    }

    def __post_init__(self) -> None:
        if self.align is not None:
            choice("align", self.align, ("time", "displacement"))
        for name in ("before", "after"):
            set_field(self, name, optional(positive, name, getattr(self, name)))
        set_field(self, "bins", positive_int("bins", self.bins))
        if self.precursor_window is not None:
            try:
                lo, hi = (finite("precursor_window", v) for v in self.precursor_window)
            except (TypeError, ValueError):
                raise AeprocError(f"precursor_window must be two numbers (lo, hi), got "
                                  f"{self.precursor_window!r}") from None
            if not lo < hi:
                raise AeprocError(f"precursor_window needs lo < hi, got {self.precursor_window!r}")
            set_field(self, "precursor_window", (lo, hi))
        set_field(self, "rms_window_s", optional(positive, "rms_window_s", self.rms_window_s,
                                                 unit="s"))
        set_field(self, "n_boot", positive_int("n_boot", self.n_boot, minimum=0))
        set_field(self, "n_null", positive_int("n_null", self.n_null, minimum=0))
        set_field(self, "null_exclusion", non_negative("null_exclusion", self.null_exclusion))
        set_field(self, "coincidence_tolerance_m", positive(
            "coincidence_tolerance_m", self.coincidence_tolerance_m, unit="m"))


@dataclass(frozen=True)
class Statistics(Settings):
    """Energy statistics (power-law fits).

    Attributes
    ----------
    gof_boot : int
        Bootstrap refits of the power-law goodness-of-fit p-value (its standard error is
        about √(p(1−p)/gof_boot), ±0.035 at 200; 0 skips it).
    xmin_candidates : int or None
        x_min values the power-law fit tries first (≥ 3, evenly spaced in rank among the
        tail starts; then every start between the best one's neighbours): None (default)
        tries every one, exactly as Clauset et al., by branch and bound (a start is dropped
        as soon as part of its tail is farther from its fit than the best start so far),
        with the result of the full scan, bit for bit, in ~0.5 s per fit at 10⁶ energies
        (the full scan, O(n²): hours). A number of candidates is no faster (the same
        compiled scan over fewer starts) and can miss the minimum (docs/performance.md):
        it is kept for settings files written before.
    """

    gof_boot: int = 200
    xmin_candidates: int | None = None

    HELP: ClassVar[dict[str, str]] = {
        "gof_boot": "bootstrap refits of the power-law goodness-of-fit p-value (0 skips)",
        "xmin_candidates": "x_min values the power-law fit tries (default: every one, "
                           "exact and ~0.5 s at 10⁶ hits; a number is no faster and "
                           "may miss the best x_min)",
    }

    def __post_init__(self) -> None:
        set_field(self, "gof_boot", positive_int("gof_boot", self.gof_boot, minimum=0))
        set_field(self, "xmin_candidates", optional(positive_int, "xmin_candidates",
                                                    self.xmin_candidates, minimum=3))
