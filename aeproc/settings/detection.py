# ruff: noqa: N815  (unit suffixes such as _V, _Pa, _kHz are the project convention)
"""Detection settings: the hit definition, STA/LTA, onset picking and the hit features.

TOML layout (one table per object; every key optional)::

    method = "threshold"            # or "recursive_stalta", "classic_stalta"
    event_window_s = 1e-4           # group hits of all channels into events (optional)

    [hits]                          # HitDefinition
    threshold_V = 6e-3              # or threshold_dBAE = 40, or threshold_sigma = 6
    hdt_s = 2e-4
    pdt_s = 5e-5
    hlt_s = 0.0
    max_duration_s = 0.1
    pretrigger_s = 0.0
    end_rule = "envelope"           # or "hdt" (the hardware's: last crossing + HDT only)
    noise_window_s = 1.0            # follow the noise in 1 s windows (default: one level)

    [stalta]                        # StaLta (STA/LTA methods)
    sta_s = 5e-5
    lta_s = 1e-3
    thr_on = 4.0
    thr_off = 1.5
    max_len_s = 0.01
    warmup_lta = 40.0
    freeze_lta = true               # the LTA holds still during a trigger

    [picking]                       # OnsetPicking
    onset = "aic"
    aic_pretrigger_s = 2e-4
    aic_post_s = 2e-5

    [features]                      # Features
    spectrum_preset = "aeproc"      # or "vallen", "mistras", "openae"
    bands_kHz = [[0, 100], [100, 200], [200, 400], [400, 1000]]   # default: octaves of Nyquist
    spectrum_window = "hamming"     # default: the preset's
    nfft = 1024                     # default: the preset's
    openae = true                   # add the OpenAE standard features
    rolloff_fraction = 0.85

The flat names (``threshold_V``, ``hdt_s``, ``onset``, …) are unique, so ``detect(st,
hdt_s=2e-4)`` and ``aeproc detect … --hdt-s 2e-4`` set the same field.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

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

__all__ = [
    "DEFAULT_BANDS_KHZ",
    "DEFAULT_BAND_FRACTIONS",
    "DEFAULT_HDT_S",
    "DEFAULT_ROLLOFF_FRACTION",
    "DEFAULT_STALTA",
    "DEFAULT_THRESHOLD_SIGMA",
    "DEFAULT_WARMUP_LTA",
    "END_RULES",
    "METHODS",
    "ONSETS",
    "SPECTRUM_PRESETS",
    "WINDOWS",
    "Detection",
    "Features",
    "HitDefinition",
    "OnsetPicking",
    "StaLta",
    "check_on_off",
]

Method = Literal["threshold", "recursive_stalta", "classic_stalta"]
METHODS: tuple[str, ...] = ("threshold", "recursive_stalta", "classic_stalta")
Onset = Literal["threshold", "aic"]
EndRule = Literal["hdt", "envelope"]
#: How a threshold hit ends (see :class:`HitDefinition`).
END_RULES: tuple[str, ...] = ("hdt", "envelope")
ONSETS: tuple[str, ...] = ("threshold", "aic")
#: Windows of the spectral features.
WINDOWS: tuple[str, ...] = ("hamming", "hann", "boxcar")

#: Default hit definition time (s): Vallen's usual 200 µs for small specimens.
DEFAULT_HDT_S = 200e-6
#: Default noise window of the AIC picker before the trigger (s).
DEFAULT_AIC_PRETRIGGER_S = 200e-6
#: Default least extent of the AIC window after the trigger (s).
DEFAULT_AIC_POST_S = 20e-6
#: The automatic threshold, in burst-free noise sigmas, when none is given
#: (:mod:`aeproc.detection.noise` says why six).
DEFAULT_THRESHOLD_SIGMA = 6.0
#: STA/LTA settings used where ``sta_s``, ``lta_s``, ``thr_on``, ``thr_off`` are not given:
#: STA of 20 µs (a period of 50 kHz, 20 samples at 1 MHz: the ratio of pure noise has a
#: spread of ~0.2, so 4 is ~13 spreads away), LTA of 2 ms (the noise between bursts a few
#: ms apart, frozen during triggers), on at 4 (6 dB above the noise power: bursts of peak
#: SNR ≥ 3 trigger) and off at 1.5 (the tail down to ~1.7 σ is kept in the hit).
DEFAULT_STALTA: dict[str, float] = {"sta_s": 20e-6, "lta_s": 2e-3, "thr_on": 4.0,
                                    "thr_off": 1.5}
#: Recursive STA/LTA block warm-up, in LTA lengths (see :mod:`aeproc.detection.stalta`).
DEFAULT_WARMUP_LTA = 40.0
#: The fixed partial-power bands (kHz) that were the default before the bands followed
#: each trace's sampling rate; give them as ``bands_kHz`` to reproduce such catalogs.
DEFAULT_BANDS_KHZ: tuple[tuple[float, float], ...] = ((0, 100), (100, 200), (200, 400), (400, 1000))
#: Default partial-power band edges as fractions of each trace's Nyquist frequency.
DEFAULT_BAND_FRACTIONS: tuple[float, ...] = (0.0, 0.125, 0.25, 0.5, 1.0)
SpectrumPreset = Literal["aeproc", "vallen", "mistras", "openae"]
#: Conventions of the spectral features (see :class:`Features`).
SPECTRUM_PRESETS: tuple[str, ...] = ("aeproc", "vallen", "mistras", "openae")
#: Default power fraction of the OpenAE spectral roll-off.
DEFAULT_ROLLOFF_FRACTION = 0.85
#: dB_AE thresholds beyond this are not a voltage any recorder holds (10^15 V at 300 dB).
_MAX_DBAE = 300.0


def check_on_off(thr_on: Any, thr_off: Any) -> tuple[float, float]:
    """Validate STA/LTA trigger levels: finite, > 0, ``thr_off ≤ thr_on``."""
    on, off = positive("thr_on", thr_on), positive("thr_off", thr_off)
    if off > on:
        raise AeprocError(f"thr_off must be ≤ thr_on, got thr_off={thr_off!r} > thr_on={thr_on!r}")
    return on, off


@dataclass(frozen=True)
class HitDefinition(Settings):
    """The AE hit definition of the constant-threshold detector (hardware's rules).

    Attributes
    ----------
    threshold_V, threshold_dBAE, threshold_sigma : float or None
        The detection threshold, at most one: volts as recorded; dB_AE at the sensor
        (with each trace's ``stats.aeproc.gain_dB``); or this many burst-free noise
        standard deviations of each trace (:func:`aeproc.detection.noise.burst_free_sigma`).
        Setting one (by :meth:`with_options`) clears the others. None given: the threshold
        detector takes :data:`DEFAULT_THRESHOLD_SIGMA` (6) sigmas.
    hdt_s, pdt_s, hlt_s, max_duration_s, pretrigger_s : float
        Hit definition, peak definition, lockout, maximum duration and pretrigger (s).
    end_rule : {"envelope", "hdt"}
        ``"hdt"``: the hardware's rule alone (a hit ends at its last crossing followed by
        HDT without one). ``"envelope"`` (default): the same, and then a hit that
        triggers before the previous hit's envelope has returned to the noise, and whose
        peak is no more than that envelope + 5 σ, is the previous hit's decaying tail and
        joins it (:mod:`aeproc.detection.tails`); a new burst rises above it and stays a
        hit of its own.
    noise_window_s : float or None
        ``None`` (default): one noise level per trace. A length (s, at least 8 noise blocks
        of 1024 samples): the burst-free noise is estimated in consecutive windows of this
        length (:func:`aeproc.detection.noise.noise_track`), and a sigma-based threshold
        (``threshold_sigma``, or the default) is that many sigmas of each window's own
        noise, piecewise constant per window; the tail-complete energies remove each
        hit's own window's noise (also with a threshold in V or dB_AE, and for STA/LTA).
        For records whose noise level drifts (temperature, gain, machine noise).
    """

    threshold_V: float | None = None
    threshold_dBAE: float | None = None
    threshold_sigma: float | None = None
    hdt_s: float = DEFAULT_HDT_S
    pdt_s: float | None = None
    hlt_s: float = 0.0
    max_duration_s: float | None = None
    pretrigger_s: float = 0.0
    end_rule: EndRule = "envelope"
    noise_window_s: float | None = None

    THRESHOLDS: ClassVar[tuple[str, ...]] = ("threshold_V", "threshold_dBAE", "threshold_sigma")
    HELP: ClassVar[dict[str, str]] = {
        "threshold_V": "threshold in volts as recorded",
        "threshold_dBAE": "threshold in dB_AE at the sensor (preamp gain from the metadata)",
        "threshold_sigma": "threshold as this many burst-free noise sigmas of each trace "
                           "(default when no threshold is given: 6)",
        "hdt_s": "hit definition time, s",
        "pdt_s": "peak definition time, s",
        "hlt_s": "hit lockout time, s",
        "max_duration_s": "maximum hit duration, s",
        "pretrigger_s": "samples kept before the trigger, s",
        "end_rule": "how a hit ends: envelope (a decaying tail stays in its hit) or hdt "
                    "(the hardware's last crossing + HDT)",
        "noise_window_s": "follow the noise level in windows of this length, s (default: "
                          "one level per trace)",
    }

    def __post_init__(self) -> None:
        given = [n for n in self.THRESHOLDS if getattr(self, n) is not None]
        if len(given) > 1:
            raise AeprocError(
                "give exactly one of threshold_V, threshold_dBAE and threshold_sigma, got "
                + ", ".join(f"{n}={getattr(self, n)!r}" for n in given))
        set_field(self, "threshold_V", optional(positive, "threshold_V", self.threshold_V))
        set_field(self, "threshold_dBAE", optional(
            finite, "threshold_dBAE", self.threshold_dBAE, unit="dB_AE", lo=-_MAX_DBAE,
            hi=_MAX_DBAE))
        set_field(self, "threshold_sigma", optional(positive, "threshold_sigma",
                                                    self.threshold_sigma))
        set_field(self, "hdt_s", positive("hdt_s", self.hdt_s, unit="s"))
        set_field(self, "pdt_s", optional(positive, "pdt_s", self.pdt_s, unit="s"))
        set_field(self, "hlt_s", non_negative("hlt_s", self.hlt_s, unit="s"))
        set_field(self, "max_duration_s", optional(positive, "max_duration_s",
                                                   self.max_duration_s, unit="s"))
        set_field(self, "pretrigger_s", non_negative("pretrigger_s", self.pretrigger_s,
                                                     unit="s"))
        choice("end_rule", self.end_rule, END_RULES)
        set_field(self, "noise_window_s", optional(positive, "noise_window_s",
                                                   self.noise_window_s, unit="s"))

    @property
    def has_threshold(self) -> bool:
        """Whether any of the three thresholds is set."""
        return any(getattr(self, n) is not None for n in self.THRESHOLDS)

    def _replace_fields(self, **kw: Any) -> HitDefinition:
        if any(kw.get(n) is not None for n in self.THRESHOLDS):  # a new threshold replaces
            kw = {**dict.fromkeys(self.THRESHOLDS), **kw}
        return dataclasses.replace(self, **kw)


@dataclass(frozen=True)
class StaLta(Settings):
    """STA/LTA trigger settings (ObsPy's recursive or classic characteristic function).

    Attributes
    ----------
    sta_s, lta_s : float or None
        Short and long window lengths (s); ``None``: :data:`DEFAULT_STALTA` (20 µs, 2 ms).
    thr_on, thr_off : float or None
        Trigger-on and -off levels of the ratio (``thr_off ≤ thr_on``); ``None``:
        :data:`DEFAULT_STALTA` (4, 1.5).
    max_len_s : float or None
        Longest trigger (s).
    warmup_lta : float
        Unused: the compiled STA/LTA carries its state across blocks, so blocks equal the
        whole record exactly; kept so that older settings files still load.
    freeze_lta : bool
        Recursive method: hold the LTA still from trigger-on to trigger-off (default), so
        that a strong burst does not raise the LTA and hide the next one; the function is
        then computed sample by sample with its state carried across blocks (exact).
        ``False``: ObsPy's ``recursive_sta_lta``. The classic method ignores it.
    """

    sta_s: float | None = None
    lta_s: float | None = None
    thr_on: float | None = None
    thr_off: float | None = None
    max_len_s: float | None = None
    warmup_lta: float = DEFAULT_WARMUP_LTA
    freeze_lta: bool = True

    HELP: ClassVar[dict[str, str]] = {
        "sta_s": "STA window, s (STA/LTA methods; default 20e-6)",
        "lta_s": "LTA window, s (STA/LTA methods; default 2e-3)",
        "thr_on": "STA/LTA trigger-on level (default 4)",
        "thr_off": "STA/LTA trigger-off level (≤ thr_on; default 1.5)",
        "max_len_s": "longest STA/LTA trigger, s",
        "warmup_lta": "unused: the STA/LTA state is carried across blocks (old files load)",
        "freeze_lta": "hold the recursive LTA still during a trigger (true/false)",
    }

    def __post_init__(self) -> None:
        for name in ("sta_s", "lta_s", "max_len_s"):
            set_field(self, name, optional(positive, name, getattr(self, name), unit="s"))
        for name in ("thr_on", "thr_off"):
            set_field(self, name, optional(positive, name, getattr(self, name)))
        if self.thr_on is not None and self.thr_off is not None:
            check_on_off(self.thr_on, self.thr_off)
        set_field(self, "warmup_lta", positive("warmup_lta", self.warmup_lta))
        if not isinstance(self.freeze_lta, bool):
            raise AeprocError(f"freeze_lta must be true or false, got {self.freeze_lta!r}")
        on, off = self.resolved("thr_on"), self.resolved("thr_off")
        if off > on:
            raise AeprocError(f"thr_off must be ≤ thr_on, got thr_off={off!r} > thr_on={on!r} "
                              "(a level not given is its default, DEFAULT_STALTA)")

    @property
    def complete(self) -> bool:
        """Whether the four window and level values are all given (else defaults apply)."""
        return None not in (self.sta_s, self.lta_s, self.thr_on, self.thr_off)

    def resolved(self, name: str) -> float:
        """``sta_s``, ``lta_s``, ``thr_on`` or ``thr_off``: as given, else its default."""
        v = getattr(self, name)
        return float(DEFAULT_STALTA[name] if v is None else v)


@dataclass(frozen=True)
class OnsetPicking(Settings):
    """What ``onset_sample`` reports: the trigger or the AIC pick, and the AIC window.

    Attributes
    ----------
    onset : {"threshold", "aic"}
        The trigger (the hardware's hit time) or the Akaike Information Criterion pick.
    aic_pretrigger_s, aic_post_s : float
        AIC window: noise before the trigger, least extent after it (s).
    """

    onset: Onset = "threshold"
    aic_pretrigger_s: float = DEFAULT_AIC_PRETRIGGER_S
    aic_post_s: float = DEFAULT_AIC_POST_S

    HELP: ClassVar[dict[str, str]] = {
        "onset": "onset times: the trigger (the hardware's) or the AIC pick",
        "aic_pretrigger_s": "AIC noise window before the trigger, s",
        "aic_post_s": "least AIC window after the trigger, s",
    }

    def __post_init__(self) -> None:
        choice("onset", self.onset, ONSETS)
        set_field(self, "aic_pretrigger_s", non_negative("aic_pretrigger_s",
                                                         self.aic_pretrigger_s, unit="s"))
        set_field(self, "aic_post_s", non_negative("aic_post_s", self.aic_post_s, unit="s"))


@dataclass(frozen=True)
class Features(Settings):
    """Hit features: the spectrum convention, partial-power bands and the OpenAE set.

    Attributes
    ----------
    spectrum_preset : {"aeproc", "vallen", "mistras", "openae"}
        Which samples, window, FFT length and weighting the spectral features use
        (:data:`aeproc.detection.features.SPECTRUM_PRESETS`, ``docs/features.md``):
        ``"aeproc"`` the hit, Hamming, power (default); ``"vallen"`` VisualAE's FFT
        features (4096 samples from the record start, Hamming, magnitude, centre of
        gravity = the bin that halves the magnitude spectrum); ``"mistras"`` AEwin's
        FRQ-C / P-FRQ (the hit, magnitude-weighted centroid); ``"openae"`` the plain
        spectrum of the hit (no window, power).
    bands_kHz : tuple of (lo, hi) or None
        Partial-power bands in kHz (``0 ≤ lo < hi ≤`` each trace's Nyquist frequency).
        ``None`` (default): an octave split of each trace's band, edges at 0, 1/8, 1/4,
        1/2 and 1 × Nyquist, named by kHz; or, with ``sensor_band_kHz``, four equal
        bands of the sensor's band.
    sensor_band_kHz : (lo, hi) or None
        The sensor's band in kHz (e.g. ``(30, 80)``): the default bands split it into four
        equal bands (cut at the trace's Nyquist frequency) instead of the 0–Nyquist octaves.
        Ignored when ``bands_kHz`` is given. ``None`` (default): a trace's
        ``stats.aeproc.band_Hz`` (an experiment channel's ``band_Hz``) when it has one.
    spectrum_window : {"hamming", "hann", "boxcar"} or None
        Taper before the FFT; ``None``: the preset's.
    nfft : int or None
        FFT length (the first ``nfft`` samples are used); ``None``: the preset's (the hit's
        length zero-padded to a power of two; ``"vallen"``: 4096).
    openae : bool
        Add the 19 OpenAE standard hit features (``openae_*`` columns).
    rolloff_fraction : float
        Share of the spectral power below ``openae_spectral_rolloff_Hz`` (0 < r < 1).
    """

    spectrum_preset: SpectrumPreset = "aeproc"
    bands_kHz: tuple[tuple[float, float], ...] | None = None
    sensor_band_kHz: tuple[float, float] | None = None
    spectrum_window: str | None = None
    nfft: int | None = None
    openae: bool = False
    rolloff_fraction: float = DEFAULT_ROLLOFF_FRACTION

    HELP: ClassVar[dict[str, str]] = {
        "spectrum_preset": "spectral-feature convention: aeproc, vallen, mistras or openae",
        "bands_kHz": "partial-power bands in kHz, e.g. [[0,100],[100,200]] (default: an "
                     "octave split of each trace's Nyquist band)",
        "sensor_band_kHz": "sensor band [lo, hi] in kHz split into the default bands "
                           "(default: the channel's band_Hz, else 0-Nyquist)",
        "spectrum_window": "window of the spectral features (hamming, hann, boxcar; default: "
                           "the preset's)",
        "nfft": "FFT length of the spectral features (default: the preset's)",
        "openae": "add the OpenAE standard hit features (true/false)",
        "rolloff_fraction": "power fraction of the OpenAE spectral roll-off",
    }

    def __post_init__(self) -> None:
        choice("spectrum_preset", self.spectrum_preset, SPECTRUM_PRESETS)
        if self.bands_kHz is not None:
            set_field(self, "bands_kHz", _bands(self.bands_kHz))
        if self.sensor_band_kHz is not None:
            band = _bands((self.sensor_band_kHz,))
            set_field(self, "sensor_band_kHz", band[0])
        if self.spectrum_window is not None:
            choice("spectrum_window", self.spectrum_window, WINDOWS)
        set_field(self, "nfft", optional(positive_int, "nfft", self.nfft, minimum=2))
        if not isinstance(self.openae, bool):
            raise AeprocError(f"openae must be true or false, got {self.openae!r}")
        r = finite("rolloff_fraction", self.rolloff_fraction)
        if not 0.0 < r < 1.0:
            raise AeprocError(f"rolloff_fraction must lie in (0, 1), got {self.rolloff_fraction!r}")
        set_field(self, "rolloff_fraction", r)


def _bands(value: Any) -> tuple[tuple[float, float], ...]:
    """``bands_kHz`` as float pairs, each ``0 ≤ lo < hi``."""
    try:
        bands = tuple((float(lo), float(hi)) for lo, hi in value)
    except (TypeError, ValueError):
        raise AeprocError(f"bands_kHz must be pairs (lo, hi) in kHz, got {value!r}") from None
    if not bands:
        raise AeprocError("bands_kHz must hold at least one (lo, hi) pair, got ()")
    for lo, hi in bands:
        finite("bands_kHz lower edge", lo, unit="kHz", lo=0.0)
        if not (finite("bands_kHz upper edge", hi, unit="kHz") > lo):
            raise AeprocError(f"bands_kHz: band must satisfy 0 ≤ lo < hi, got ({lo:g}, {hi:g})")
    return bands


@dataclass(frozen=True)
class Detection(Settings):
    """Everything that decides a catalog: method, hit definition, STA/LTA, onsets, features.

    Attributes
    ----------
    method : {"threshold", "recursive_stalta", "classic_stalta"}
    hits : HitDefinition
    stalta : StaLta
    picking : OnsetPicking
    features : Features
    event_window_s : float or None
        Group hits of all channels into events within this Δt (s).

    Examples
    --------
    >>> d = Detection().with_options(threshold_V=6e-3, hdt_s=2e-4)
    >>> d.hits.hdt_s, d.to_dict()["hits"]["threshold_V"], d.to_dict()["hits"]["end_rule"]
    (0.0002, 0.006, 'envelope')
    >>> Detection.from_dict(d.to_dict()) == d
    True
    """

    method: Method = "threshold"
    hits: HitDefinition = field(default_factory=HitDefinition)
    stalta: StaLta = field(default_factory=StaLta)
    picking: OnsetPicking = field(default_factory=OnsetPicking)
    features: Features = field(default_factory=Features)
    event_window_s: float | None = None

    HELP: ClassVar[dict[str, str]] = {
        "method": "hit detector: constant threshold (with HDT/PDT/HLT) or STA/LTA",
        "event_window_s": "group hits of all channels into events within this window, s",
    }

    def __post_init__(self) -> None:
        choice("method", self.method, METHODS)
        for name, cls in (("hits", HitDefinition), ("stalta", StaLta),
                          ("picking", OnsetPicking), ("features", Features)):
            if not isinstance(getattr(self, name), cls):
                raise AeprocError(f"{name} must be a {cls.__name__}, got "
                                  f"{type(getattr(self, name)).__name__}")
        set_field(self, "event_window_s", optional(positive, "event_window_s",
                                                   self.event_window_s, unit="s"))
