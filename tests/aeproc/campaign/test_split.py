"""One long record split across workers: the catalog equals serial ``detect`` bit for bit.

The independent truth is :func:`aeproc.detect` run here, serially, on the whole trace, with
the same settings; every comparison is ``assert_frame_equal(check_exact=True)`` (no
tolerance: the split is exact by construction, see aeproc/campaign/split.py) plus the
``attrs``. The records are synthetic, 1 MHz float32, ~300 decaying bursts per second, with
bursts placed across the nominal block edges (the plans are checked to move cuts off the
edges, so the straddling case is really exercised), and one with a dense stretch longer
than a block (no quiet point: the merged block).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from obspy import Stream, Trace, UTCDateTime

from aeproc.campaign.split import (
    detect_split,
    find_cut,
    plan_split,
    plan_stalta_split,
    quiet_gap_samples,
    stalta_cuts,
)
from aeproc.core.errors import AeprocError
from aeproc.detection.detector import detect
from aeproc.detection.noise import trace_threshold
from aeproc.detection.stalta import kernel_spec, onsets
from aeproc.settings import Detection

FS = 1e6


def _burst(x: np.ndarray, t0: int, amp: float, f_Hz: float, tau_s: float) -> None:
    k = np.arange(min(4000, len(x) - t0))
    x[t0:t0 + len(k)] += amp * np.sin(2 * np.pi * f_Hz * k / FS) * np.exp(-k / (tau_s * FS))


def _record(seed: int, duration_s: float = 2.0, *, edges_s: float | None = 0.25,
            dense: tuple[float, float] | None = None) -> Trace:
    """Noise σ = 1 mV plus Poisson bursts (300/s), bursts just before every multiple of
    ``edges_s`` (straddling the nominal edges), and a burst every 2 ms in ``dense``."""
    rng = np.random.default_rng(seed)
    n = int(duration_s * FS)
    x = rng.normal(0.0, 1e-3, n)
    times = list(rng.uniform(0, n - 1, rng.poisson(300 * duration_s)).astype(np.int64))
    if edges_s is not None:
        times += [int(k * edges_s * FS) - int(rng.integers(1, 400))
                  for k in range(1, int(duration_s / edges_s))]
    if dense is not None:
        times += list(range(int(dense[0] * FS), int(dense[1] * FS), 2000))
    for t0 in times:
        _burst(x, int(t0), 10 ** rng.uniform(-2.0, -0.5), rng.uniform(1e5, 3e5),
               rng.uniform(1e-4, 5e-4))
    return Trace(x.astype(np.float32), header={"sampling_rate": FS,
                                               "starttime": UTCDateTime(2024, 1, 1, 0, 0, 1)})


def _assert_serial(split: pd.DataFrame, serial: pd.DataFrame, min_hits: int = 100) -> None:
    assert len(serial) > min_hits  # a record with many hits, or the comparison says little
    pd.testing.assert_frame_equal(split, serial, check_exact=True)  # exact: no tolerance
    assert split.attrs == serial.attrs



@pytest.fixture(scope="module")
def trace() -> Trace:
    return _record(1)


@pytest.fixture(scope="module")
def serial(trace: Trace) -> pd.DataFrame:
    return detect(trace, Detection().with_options(event_window_s=1e-4))


# --- cut points: against a naive search ------------------------------------------------


def _naive_cut(x: np.ndarray, edge: int, threshold: float, gap: int) -> int:
    for q in range(max(edge, 0), len(x)):
        if not (np.abs(x[max(0, q - gap):q]) >= threshold).any():
            return q
    return len(x)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(0, 299), max_size=40), st.integers(-5, 310), st.integers(1, 40),
       st.sampled_from([4, 7, 64]))
def test_find_cut_is_the_first_quiet_point(crossings, edge, gap, chunk):
    x = np.zeros(300, dtype=np.float32)
    x[crossings] = np.float32(-1.0)
    # small chunks make the search cross many chunk edges
    assert find_cut(x, edge, threshold_V=0.5, gap=gap, chunk_samples=chunk) == \
        _naive_cut(x, edge, 0.5, gap)


def test_plan_cuts_are_quiet_and_moved_off_straddled_edges(trace):
    s = Detection()
    thr = trace_threshold(s.hits, [trace], gain_dB=0.0, name="t").threshold_V
    plan = plan_split(trace.data, s, fs=FS, threshold_V=thr, block_samples=250_000)
    gap = quiet_gap_samples(s, fs=FS)
    assert gap >= 10_000  # the 10 ms tail reach at 1 MHz dominates HDT + HLT
    assert plan.cuts[0] == 0
    assert plan.cuts[-1] == len(trace.data)
    for q in plan.cuts[1:-1]:
        assert not (np.abs(trace.data[q - gap:q]) >= thr).any()
    moved = int((plan.cuts[1:-1] % 250_000 != 0).sum())
    assert moved >= 4  # bursts straddle the edges: most cuts are not at the nominal edge


# --- equality with serial detect -------------------------------------------------------


@pytest.mark.slow
@settings(max_examples=5, deadline=None, suppress_health_check=list(HealthCheck))
@given(block_s=st.floats(0.03, 1.5))
def test_split_equals_serial_any_block(client, trace, serial, block_s):
    s = Detection().with_options(event_window_s=1e-4)
    _assert_serial(detect_split(trace, s, scheduler=client, block_s=block_s), serial)


@pytest.mark.slow
def test_split_equals_serial_on_one_worker(trace, serial):
    s = Detection().with_options(event_window_s=1e-4)
    _assert_serial(detect_split(trace, s, workers=1, block_s=0.2), serial)


@pytest.mark.slow
@pytest.mark.parametrize("options", [
    {"end_rule": "hdt", "hlt_s": 3e-4, "pretrigger_s": 2e-4},
    {"onset": "aic", "max_duration_s": 1e-3, "threshold_sigma": 5.0},
    {"threshold_V": 0.02, "pdt_s": 1e-4, "spectrum_preset": "vallen"},
])
def test_split_equals_serial_other_settings(client, trace, options):
    s = Detection().with_options(**options)
    serial = detect(trace, s, displacement_rate_m_per_s=1e-5)
    _assert_serial(detect_split(trace, s, scheduler=client, block_s=0.11,
                                displacement_rate_m_per_s=1e-5), serial)


@pytest.mark.slow
def test_block_without_quiet_point_is_merged(client):
    tr = _record(2, 1.5, edges_s=None, dense=(0.2, 0.75))  # bursts every 2 ms < the gap
    s = Detection()
    thr = trace_threshold(s.hits, [tr], gain_dB=0.0, name="t").threshold_V
    plan = plan_split(tr.data, s, fs=FS, threshold_V=thr, block_samples=200_000)
    assert plan.merged >= 1  # the block 0.4–0.6 s holds no quiet point
    assert plan.cuts[1] >= 750_000 - 1  # the first cut after 0.2 s is past the dense stretch
    _assert_serial(detect_split(tr, s, scheduler=client, block_s=0.2), detect(tr, s))


@pytest.mark.slow
def test_tone_longer_than_the_margins_across_an_edge(client):
    # 50 ms above the threshold over the edge at 0.3 s, cut into 1 ms hits by the maximum
    # duration: a block starting anywhere inside the tone would phase its hits differently
    # from the serial run (cutting at the nominal edge fails here: checked by hand)
    tr = _record(3, 1.0, edges_s=None)
    k = np.arange(50_000)
    tr.data[280_000:330_000] += (0.3 * np.sin(2 * np.pi * 1.5e5 * k / FS)).astype(np.float32)
    s = Detection().with_options(max_duration_s=1e-3)
    with pytest.warns(UserWarning, match="maximum duration"):
        serial = detect(tr, s)
    in_tone = serial["trigger_sample"].between(280_000, 330_000)
    assert int(in_tone.sum()) >= 20  # 1 ms hits and their lockouts over 50 ms
    _assert_serial(detect_split(tr, s, scheduler=client, block_s=0.1), serial)


@pytest.mark.slow
def test_file_source_each_worker_reads_its_block(client, tmp_path, trace):
    from aeproc.io import read, write

    path = write(Stream([trace]), tmp_path / "long.h5")
    s = Detection()
    serial = detect(read(path), s)
    _assert_serial(detect_split(path, s, scheduler=client, block_s=0.3), serial)


# --- what is refused ------------------------------------------------------------------


@pytest.mark.parametrize(("kw", "match"), [
    ({"settings": Detection().with_options(noise_window_s=0.5)}, "noise_window_s = 0.5"),
    ({"block_s": 0.0}, "block_s = 0.0 must be"),
    ({"block_s": float("nan")}, "block_s = nan must be"),
    ({"block_s": True}, "block_s = True must be"),
    ({"workers": 0}, "workers = 0"),
    ({"settings": "threshold"}, "settings must be an aeproc.settings.Detection"),
])
def test_bad_options_one_line(kw, match):
    tr = Trace(np.zeros(1000, dtype=np.float32), header={"sampling_rate": FS})
    with pytest.raises(AeprocError, match=match) as err:
        detect_split(tr, **kw)
    assert "\n" not in str(err.value)


def test_refuses_gaps_and_several_traces():
    a = Trace(np.zeros(1000, dtype=np.float32), header={"sampling_rate": FS})
    masked = a.copy()
    masked.data = np.ma.masked_array(masked.data, mask=np.arange(1000) % 500 == 0)
    b = a.copy()
    b.stats.station = "B"
    for src, match in ((masked, "has gaps"), (Stream([a, b]), "2 traces"), (3, "must be an")):
        with pytest.raises(AeprocError, match=match) as err:
            detect_split(src, Detection().with_options(threshold_V=1.0))
        assert "\n" not in str(err.value)


# --- STA/LTA: a serial pre-pass gives the kernels' state at each block's start ----------

#: the three STA/LTA passes (frozen, plain recursive, classic), a 50 ms LTA: 50 000 samples
#: of warm-up at 1 MHz, longer than a 40 ms block, so a block starts inside it
STALTA = {
    "frozen": {"method": "recursive_stalta", "lta_s": 0.05},
    "recursive": {"method": "recursive_stalta", "freeze_lta": False, "lta_s": 0.05},
    "classic": {"method": "classic_stalta", "lta_s": 0.05, "max_len_s": 2e-3},
}
BLOCK = 40_000  # samples: the block length the STA/LTA record is built around


@pytest.fixture(scope="module")
def stalta_trace() -> Trace:
    """1.5 s: noise σ = 1 mV, Poisson bursts (50/s: an STA/LTA hit with its 10 ms reach
    leaves quiet points), a burst straddling every 40 ms edge and one just before every
    40 ms block's start (``edge − margin``), so the resumed passes start inside triggers."""
    from aeproc.campaign.split import split_margin_samples

    rng = np.random.default_rng(4)
    n = int(1.5 * FS)
    x = rng.normal(0.0, 1e-3, n)
    margin = split_margin_samples(Detection().with_options(**STALTA["frozen"]), fs=FS)
    times = list(rng.integers(0, n - 1, rng.poisson(75)))
    times += [e - int(rng.integers(1, 400)) for e in range(BLOCK, n, BLOCK)]
    times += [e - margin - 40 for e in range(2 * BLOCK, n, BLOCK)]
    for t0 in times:
        _burst(x, int(t0), 10 ** rng.uniform(-2.0, -0.5), rng.uniform(1e5, 3e5),
               rng.uniform(1e-4, 5e-4))
    return Trace(x.astype(np.float32), header={"sampling_rate": FS,
                                               "starttime": UTCDateTime(2024, 1, 1, 0, 0, 1)})


def _naive_stalta_cut(on, end, edge, gap, n):
    for q in range(edge, n):
        if all(e < q - gap for o, e in zip(on, end, strict=True) if o < q):
            return q
    return n


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 5), st.integers(0, 12)), max_size=15),
       st.lists(st.integers(0, 199), min_size=1, max_size=8), st.integers(0, 20))
def test_stalta_cuts_are_the_first_quiet_points(steps, edges, gap):
    # sorted, non-overlapping windows [on, end] as trigger_onset gives them
    on, end, t = [], [], 0
    for skip, length in steps:
        t += skip + 1
        on.append(t)
        end.append(t + length)
        t += length
    n = 200
    got = stalta_cuts(np.array(on, dtype=np.int64), np.array(end, dtype=np.int64),
                      sorted(edges), gap=gap, n=n)
    assert got.tolist() == [_naive_stalta_cut(on, end, e, gap, n) for e in sorted(edges)]


@pytest.mark.parametrize("name", list(STALTA))
def test_stalta_plan_starts_inside_hits_and_the_warm_up(stalta_trace, name):
    # the resumed passes really start where a fresh one would fail: inside the warm-up
    # (the first nlta samples) and inside a trigger; the cuts are quiet
    s = Detection().with_options(**STALTA[name])
    spec = kernel_spec(s, fs=FS)
    x = stalta_trace.data
    on, off = onsets(x, nsta=spec.nsta, nlta=spec.nlta, levels=spec.levels,
                     method=spec.method, max_len=spec.max_len)
    end = np.minimum(off, len(x) - 1)
    plan = plan_stalta_split(on, off, s, fs=FS, n=len(x), block_samples=BLOCK)
    starts = plan.starts[1:]
    assert ((starts > 0) & (starts < spec.nlta)).sum() >= 1
    inside = [(on < a) & (a <= end) for a in starts]
    assert sum(bool(m.any()) for m in inside) >= 3
    gap = plan.gap_samples
    assert gap >= 10_000  # the tails' 10 ms reach at 1 MHz (no HDT/HLT term for STA/LTA)
    for q in plan.cuts[1:-1]:
        before = on < q
        assert (end[before] < q - gap).all()
    for k in range(1, len(plan)):
        assert plan.starts[k] <= plan.cuts[k] - plan.margin_samples or plan.starts[k] == 0
    assert int((plan.cuts[1:-1] % BLOCK != 0).sum()) >= 5  # cuts moved off the edges


@pytest.mark.slow
@pytest.mark.parametrize("block_s", [0.04, 0.013, 0.25])
@pytest.mark.parametrize("name", list(STALTA))
def test_stalta_split_equals_serial(client, stalta_trace, name, block_s):
    s = Detection().with_options(event_window_s=1e-4, **STALTA[name])
    _assert_serial(detect_split(stalta_trace, s, scheduler=client, block_s=block_s),
                   detect(stalta_trace, s), min_hits=80)


@pytest.mark.slow
@settings(max_examples=4, deadline=None, suppress_health_check=list(HealthCheck))
@given(block_s=st.floats(0.011, 0.5), name=st.sampled_from(list(STALTA)))
def test_stalta_split_equals_serial_any_block(client, stalta_trace, block_s, name):
    s = Detection().with_options(onset="aic", **STALTA[name])
    _assert_serial(detect_split(stalta_trace, s, scheduler=client, block_s=block_s),
                   detect(stalta_trace, s), min_hits=80)


@pytest.mark.slow
def test_stalta_split_on_one_worker_from_a_file(tmp_path, stalta_trace):
    # the classic pass needs the nlta samples before each block's start: each task reads
    # them from the file with its block
    from aeproc.io import read, write

    path = write(Stream([stalta_trace]), tmp_path / "long.h5")
    s = Detection().with_options(**STALTA["classic"])
    _assert_serial(detect_split(path, s, workers=1, block_s=0.04), detect(read(path), s),
                   min_hits=80)


def test_a_worker_opens_the_file_once_for_all_its_blocks(monkeypatch, tmp_path):
    # opening a recording scans every sample (the finite check): a worker that opened the
    # file per block made a split's work grow as record length x blocks. The worker's
    # opened trace is kept per (path, roles, modification time, size): opened once for
    # every block, again only when the file changed.
    import aeproc.campaign.split as sp

    sp._opened.cache_clear()
    calls = []
    monkeypatch.setattr(sp, "_one_trace", lambda path, roles: calls.append(path) or path)
    p = str(tmp_path / "rec.h5")
    for _ in range(5):
        assert sp._opened(p, ("hf",), 1, 100) == p
    assert calls == [p]
    sp._opened(p, ("hf",), 2, 100)  # the file was rewritten: opened again
    sp._opened(p, ("hf",), 2, 101)
    assert calls == [p, p, p]
    sp._opened.cache_clear()


@pytest.mark.parametrize(("fs", "suffix"), [(1e6, ".h5"), (333_333.0, ".h5"), (1e6, ".mseed")])
def test_a_block_reads_only_its_window_of_an_hdf5_file(monkeypatch, tmp_path, fs, suffix):
    # a block's samples [pre, hi) from the file, against the trace's own samples (exact:
    # the same stored values). Of an HDF5 file only the window is read: opening the file
    # whole (which checks every sample) is not allowed at 1 MHz, where sample times are
    # whole ns; at 333 333 Hz (times in fractions of a ns) the window may come back
    # other than asked and the whole-file path may serve; MiniSEED always takes it.
    import aeproc.campaign.split as sp
    from aeproc.io import write

    rng = np.random.default_rng(3)
    x = rng.normal(0.0, 1e-3, 50_000).astype(np.float32)
    tr = Trace(x, header={"sampling_rate": fs, "starttime": UTCDateTime(2024, 1, 1, 0, 0, 1),
                          "station": "S1"})
    path = str(write(Stream([tr]), tmp_path / f"rec{suffix}"))
    opened = []
    real = sp._opened.__wrapped__
    monkeypatch.setattr(sp, "_opened", lambda *a: opened.append(a) or real(*a))
    header = {"sampling_rate": fs, "starttime_ns": int(tr.stats.starttime.ns)}
    for pre, hi in ((0, 50_000), (0, 7), (12_345, 30_001), (49_999, 50_000)):
        b = sp._Block(lo=pre, hi=hi, keep=(pre, hi), state=None, pre=pre, path=path,
                      trace_id=tr.id, header=header, settings=Detection(), threshold=None,
                      roles=None, inputs=None, rate=None)
        np.testing.assert_array_equal(sp._block_samples(b), x[pre:hi])
    if fs == 1e6 and suffix == ".h5":
        assert opened == []
    if suffix == ".mseed":
        assert len(opened) == 4
