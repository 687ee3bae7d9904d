"""Hit features recomputed from real Vallen AMSY-6 waveforms against the hardware's values.

``sample.tradb``: 4 transient records (5 MHz) of one pencil-lead break; the detector
runs on each record with the pridb's own settings (stored threshold, DDT = HDT =
250 µs from ``acq_setup``) and must find the hardware's hit. ``bearing.tradb``:
490 consecutive 10 ms continuous-mode blocks (500 kHz); the hardware's "hit" is
the block, so features are computed on the block windows. Blocks whose hardware
amplitude stays below the threshold are not hits (no crossing) and are left out:
there the 16-bit TR samples are only a few ADC steps and quantisation, not the
definitions, decides (see docs/features.md).

Why the tolerances hold, and where the hardware differs:
- the hardware measures on its full-rate ADC stream; the TR record is that stream
  sampled at the TR rate, so the hardware's peak can lie between our samples:
  "amplitude within one sample" = the hardware value lies within the largest
  one-sample change of |v| at our peak;
- pridb rise time and duration have a resolution of 0.1 µs (half a sample at 5 MHz).
"""

from __future__ import annotations

import numpy as np
import pytest

from aeproc.features import hit_features
from aeproc.hits import HitWindows, threshold_hits

pytestmark = pytest.mark.realdata

vae = pytest.importorskip("vallenae")


def _hw(vallen_dir, name):
    pri = vae.io.PriDatabase(str(vallen_dir / f"{name}.pridb"))
    hits = pri.read_hits().set_index("trai")
    pri.close()
    return hits


def _records(vallen_dir, name):
    tra = vae.io.TraDatabase(str(vallen_dir / f"{name}.tradb"))
    recs = list(tra.iread())
    tra.close()
    return recs


def _slope_at(a: np.ndarray, k: int) -> float:
    """Largest one-sample change of |v| next to sample k."""
    lo, hi = max(k - 1, 0), min(k + 1, len(a) - 1)
    return max(abs(a[k] - a[lo]), abs(a[k] - a[hi]))


@pytest.fixture(scope="module")
def sample_rows(vallen_dir):
    hw = _hw(vallen_dir, "sample")
    rows = []
    for rec in _records(vallen_dir, "sample"):
        fs = float(rec.samplerate)
        w = threshold_hits(
            rec.data,  # float32 V, as stored
            fs=fs,
            threshold_V=rec.threshold,  # stored threshold: not a whole number of ADC steps
            hdt_s=250e-6,  # AE.DDT in the pridb's acq_setup
            pretrigger_s=rec.pretrigger / fs,
        )
        f = hit_features(rec.data, w, fs=fs, threshold_V=rec.threshold)
        rows.append((rec, w, f, hw.loc[rec.trai]))
    return rows


@pytest.fixture(scope="module")
def bearing_rows(vallen_dir):
    hw = _hw(vallen_dir, "bearing")
    rows = []
    for rec in _records(vallen_dir, "bearing"):
        h = hw.loc[rec.trai]
        if h.amplitude < rec.threshold:
            continue  # a sub-threshold continuous-mode block is not a hit
        n = len(rec.data)
        peak = int(np.argmax(np.abs(rec.data)))
        w = HitWindows(start=[0], trigger=[0], peak=[peak], end=[n - 1])
        f = hit_features(rec.data, w, fs=float(rec.samplerate), threshold_V=rec.threshold)
        rows.append((rec, w, f, h))
    assert len(rows) >= 400  # 419 of the 490 blocks exceed the threshold
    return rows


def _rel(rows, ours, theirs, scale):
    return np.array([r[2][ours].iloc[0] / (r[3][theirs] * scale) - 1 for r in rows])


def test_sample_one_hit_per_record_at_the_trigger(sample_rows):
    for rec, w, _, _ in sample_rows:
        assert len(w) == 1
        # the record's trigger is at sample `pretrigger`; our first crossing within one sample
        assert abs(int(w.trigger[0]) - rec.pretrigger) <= 1


@pytest.mark.parametrize("which", ["sample", "bearing"])
@pytest.mark.parametrize(
    ("ours", "theirs", "scale"),
    [("signal_strength_Vs", "signal_strength", 1e-9), ("energy_V2s", "energy", 1e-14)],
)
def test_signal_strength_and_energy(which, ours, theirs, scale, request):
    rows = request.getfixturevalue(f"{which}_rows")
    rel = np.abs(_rel(rows, ours, theirs, scale))  # pridb: SS in nV·s, energy in eu
    assert np.median(rel) <= 1e-3  # issue target: median ≤ 0.1 %
    assert np.mean(rel <= 0.01) >= 0.95  # issue target: ≥ 95 % of hits within 1 %


def test_sample_amplitude_rise_time_duration_within_one_sample(sample_rows):
    for rec, _, f, h in sample_rows:
        fs = float(rec.samplerate)
        a = np.abs(rec.data.astype(np.float64))
        r = f.iloc[0]
        # inter-sample peak: hardware value within one sample's change of |v| at our peak
        assert abs(h.amplitude - r.amplitude_V) <= _slope_at(a, int(r.peak_sample))
        # 1/fs plus the pridb's 0.1 µs time resolution (half a sample at 5 MHz)
        assert abs(r.rise_time_s - h.rise_time) <= 1 / fs + 1e-12
        assert abs(r.duration_s - h.duration) <= 1 / fs + 1e-12


def test_bearing_amplitude_duration_and_peak_choice(bearing_rows):
    in_slope = []
    peak_equal = []
    for rec, _, f, h in bearing_rows:
        fs = float(rec.samplerate)
        a = np.abs(rec.data.astype(np.float64))
        r = f.iloc[0]
        in_slope.append(abs(h.amplitude - r.amplitude_V) <= _slope_at(a, int(r.peak_sample)))
        # a block is 5000 samples: hardware duration 10 ms = ours + one sample
        assert abs(r.duration_s - h.duration) <= 1 / fs + 1e-12
        # noise-like blocks have many near-equal peaks; where the hardware's peak time
        # differs from ours, |v| there must equal the hardware amplitude within one
        # sample's change (the hardware chose an equally high peak, between TR samples)
        k = round(h.rise_time * fs)
        if abs(r.rise_time_s - h.rise_time) <= 1 / fs + 1e-12:
            peak_equal.append(True)
        else:
            near = a[max(k - 1, 0) : k + 2].max()
            peak_equal.append(h.amplitude - near <= _slope_at(a, min(k, len(a) - 1)))
    assert np.mean(in_slope) >= 0.99  # measured: 419 of 419
    assert np.mean(peak_equal) >= 0.95  # measured: 418 of 419


@pytest.mark.parametrize("which", ["sample", "bearing"])
def test_counts_within_two_percent_median(which, request):
    rows = request.getfixturevalue(f"{which}_rows")
    rel = np.array(
        [abs(r[2].counts.iloc[0] / r[3].counts - 1) for r in rows if r[3].counts > 0]
    )
    assert np.median(rel) <= 0.02  # issue target; full-rate hardware sees a few more crossings


def test_bearing_rms_is_the_block_rms(bearing_rows):
    # continuous mode: pridb RMS is the RMS over the block
    rel = np.abs(_rel(bearing_rows, "rms_V", "rms", 1.0))
    assert np.median(rel) <= 1e-3  # measured 1e-5; quantisation of 16-bit TR samples
