"""aeproc.detection.hardware: hardware features beside aeproc's, from the stored waveforms.

Truths: a synthetic MISTRAS-like trace whose first threshold crossing lies a known number of
samples before the hardware's hit time (closed-form differences between the two origins),
and the real AEwin files (the hardware's own stored values; docs/mistras.md).
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest
from obspy import Stream, Trace
from obspy.core.util import AttribDict

from aeproc.core.errors import AeprocError
from aeproc.detection.hardware import hardware_comparison

FS = 5e6
PRE = 1000  # pretrigger samples: the hardware's hit time
LATENCY = 3  # samples between the first crossing and the hardware's hit time


def _burst() -> tuple[Stream, pd.DataFrame]:
    """A 100 kHz tone burst of 40 periods, ±10 mV, threshold 2 mV, crossing at PRE − 3."""
    n = 6000
    x = np.zeros(n)
    t0 = PRE - LATENCY - 1  # the sample before the first crossing (sin(0) = 0 is below it)
    k = np.arange(40 * 50)  # 50 samples per period at 5 MHz
    x[t0:t0 + k.size] = 0.01 * np.sin(2 * np.pi * k / 50)
    tr = Trace(x)
    tr.stats.sampling_rate = FS
    tr.stats.mistras = AttribDict(threshold_V=2e-3, hdt_s=200e-6, pdt_s=100e-6, hlt_s=300e-6,
                                  pretrigger_samples=PRE)
    hits = pd.DataFrame({"hit_id": [0], "channel": [1], "waveform_index": [0],
                         "duration_s": [400e-6], "rise_time_s": [5e-6], "counts": [40],
                         "amplitude_dBAE": [80.0], "energy_V2s": [1e-9],
                         "average_frequency_Hz": [100e3]})
    return Stream([tr]), hits


def test_the_two_origins_differ_by_the_latency_in_closed_form():
    st, hits = _burst()
    hw = hardware_comparison(st, hits, origin="hardware").iloc[0]
    cr = hardware_comparison(st, hits, origin="crossing").iloc[0]
    # the first sample ≥ 2 mV of 0.01·sin(2πk/50) is k = 2 (sin(2π·2/50) = 0.248 > 0.2)
    first = PRE - LATENCY - 1 + 2
    # the last crossing is the last sample ≥ 2 mV of period 40; same end in both origins
    assert cr.samples - hw.samples == PRE - first
    # durations in samples / fs: the difference is exactly (PRE - first) / fs (1 ns round-off)
    assert cr.duration_s_aeproc - hw.duration_s_aeproc == pytest.approx((PRE - first) / FS,
                                                                        abs=1e-12)
    # counts: 40 periods each cross +2 mV once; from the hardware's hit time the first
    # period's crossing (at first < PRE) is not counted
    assert cr.counts_aeproc == 40
    assert hw.counts_aeproc == 39
    # AEwin's relations on aeproc's values: 40 crossings over the hit's duration, whole kHz
    # (floor); one MISTRAS energy count is 2048 × 3.05 pV·s of signal strength
    assert cr.average_frequency_Hz_aeproc == np.floor(40 / cr.duration_s_aeproc / 1e3) * 1e3
    assert 90e3 <= cr.average_frequency_Hz_aeproc <= 100e3  # a 100 kHz tone, 40 periods
    # the hardware's values are carried unchanged beside aeproc's
    assert hw.duration_s_hardware == 400e-6
    # the largest sample of the sampled sine, in dB re 1 µV (float round-off only)
    peak_V = 0.01 * np.sin(2 * np.pi * np.arange(50) / 50).max()
    assert hw.amplitude_dBAE_aeproc == pytest.approx(20 * np.log10(peak_V / 1e-6), abs=1e-9)


def test_hits_outlasting_their_window_are_dropped_and_counted():
    st, hits = _burst()
    hits.loc[0, "duration_s"] = 1.0  # the hardware says it lasts beyond the 1 ms window
    df = hardware_comparison(st, hits)
    assert len(df) == 0
    assert df.attrs["outlasting_window"] == 1


def test_bad_arguments_are_one_line_errors():
    st, hits = _burst()
    with pytest.raises(AeprocError, match=r"origin='first': must be one of hardware, crossing"):
        hardware_comparison(st, hits, origin="first")
    with pytest.raises(AeprocError, match=r"waveform_index 3 outside the stream of 1 traces"):
        hardware_comparison(st, hits.assign(waveform_index=[3]))
    with pytest.raises(AeprocError, match=r"no 'waveform_index' column"):
        hardware_comparison(st, hits.drop(columns="waveform_index"))
    del st[0].stats.mistras
    with pytest.raises(AeprocError, match=r"no stats\.mistras"):
        hardware_comparison(st, hits)


@pytest.mark.realdata
@pytest.mark.slow
def test_micro_shm_agrees_with_aewin_from_the_hardware_hit_time(mistras_dir):
    from aeproc.io.mistras import read_dta, read_dta_hits

    path = mistras_dir / "260114-4ch-1para__2.DTA"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the file's preamp value warning (docs/mistras.md)
        st, hits = read_dta(path, preamp_gain_dB=40), read_dta_hits(path)
    df = hardware_comparison(st, hits, origin="hardware")
    assert len(df) == 31  # the hits that end inside their 0.77 ms window
    assert df.attrs["outlasting_window"] == 212

    def within(c, tol):
        return float(np.mean(np.abs(df[f"{c}_aeproc"] - df[f"{c}_hardware"]) <= tol))

    def within_rel(c, tol):
        return float(np.mean(np.abs(df[f"{c}_aeproc"] / df[f"{c}_hardware"] - 1) <= tol))

    # AEwin stores whole µs (rounded) and floor(dB): one quantum + 1e-12 s of float round-off
    assert within("duration_s", 1e-6 + 1e-12) == 1.0
    assert within("rise_time_s", 1e-6 + 1e-12) >= 0.95  # 30/31 (docs/mistras.md)
    assert within("amplitude_dBAE", 1.0) == 1.0
    # the 1 % goal; the storage quanta are far finer
    assert within_rel("energy_V2s", 0.01) == 1.0
    assert within_rel("signal_strength_Vs", 0.01) == 1.0
    # MISTRAS energy counts from aeproc's signal strength by AEwin's relation: 31/31 exact
    # to one count (the count quantum, 6.2 nV·s)
    assert within("mistras_energy_counts", 1.0) == 1.0
    # peak frequency: the largest bin of the hit's spectrum within 5 kHz of AEwin's P-FRQ
    # for 22/31 (71 %, measured; docs/mistras.md: AEwin's FFT is not identified)
    assert within("peak_frequency_Hz", 5e3) >= 0.65
