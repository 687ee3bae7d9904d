"""MISTRAS ``.DTA`` read message by message from a map, samples into scratch memory (issue 13).

The truth is an independent walk of the file's bytes (:func:`_reference_waveforms`: the
``LEN | ID | body`` framing of the AEwin appendix, waveform messages 173 with sub-ID 1 or
10, int16 counts after the 9-byte sub-header) times each trace's own ``volts_per_count``:
the samples must be those, bit for bit, in file order, whether they sit in memory or in a
read-only scratch map (``MIN_BYTES`` 0). Input files are hashed before and after.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import aeproc.io._scratch as scratch
from aeproc.io._mistras_format import parse
from aeproc.io.mistras import read_dta

pytestmark = pytest.mark.realdata

FILES = ["210527-CH1-15.DTA", "260114-4ch-1para.DTA", "260114-4ch-1para__2.DTA"]


def _reference_waveforms(raw: bytes) -> list[tuple[int, np.ndarray]]:
    """(sub-ID, int16 counts) of every waveform message, walking the bytes by hand."""
    i, out = 0, []
    while i + 3 <= len(raw):
        n = int.from_bytes(raw[i:i + 2], "little")
        mid, body = raw[i + 2], raw[i + 3:i + 2 + n]
        if mid == 173 and body and body[0] in (1, 10):
            out.append((body[0], np.frombuffer(body, dtype="<i2", offset=9)))
        i += 2 + n
    return out


@pytest.mark.parametrize("name", FILES)
@pytest.mark.parametrize("dtype", ["float64", "float32", "int16"])
@pytest.mark.parametrize("spill", [True, False])
def test_dta_samples_are_the_files_counts_bit_for_bit(mistras_dir, hashes, monkeypatch,
                                                      tmp_path, name, dtype, spill):
    monkeypatch.setattr(scratch, "MIN_BYTES", 0 if spill else 1 << 40)
    monkeypatch.setenv("AEPROC_SCRATCH_DIR", str(tmp_path / "scratch"))
    p = mistras_dir / name
    hashes.take(p)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the Micro-SHM files' preamp warning: test_mistras
        st = read_dta(p, dtype=dtype)
    hashes.check()
    ref = _reference_waveforms(p.read_bytes())
    assert len(st) == len(ref) > 0
    for tr, (sub, counts) in zip(st, ref, strict=True):
        assert tr.stats.mistras.record == ("ast" if sub == 10 else "hit")
        step = tr.stats.mistras.volts_per_count
        want = counts.astype(np.int16) if dtype == "int16" else (counts * step).astype(dtype)
        assert tr.data.dtype == want.dtype
        # exact: the same product of the same int16 and the same step, or the counts
        np.testing.assert_array_equal(tr.data.view(np.uint8), want.view(np.uint8))
        assert isinstance(tr.data, np.memmap) == spill
        if spill:
            assert not tr.data.flags.writeable
    assert not (tmp_path / "scratch").exists() or not any((tmp_path / "scratch").iterdir())


def test_parse_keeps_the_waveforms_in_the_files_map(mistras_dir):
    """The decoded counts are read-only views of the map (no copy of the samples is made
    while decoding), with the values of the file's bytes."""
    p = mistras_dir / FILES[0]
    dta = parse(p)
    ref = _reference_waveforms(p.read_bytes())
    assert len(dta.waveforms) == len(ref) == 8
    for w, (_, counts) in zip(dta.waveforms, ref, strict=True):
        assert not w.counts.flags.writeable
        assert not w.counts.flags.owndata
        np.testing.assert_array_equal(w.counts, counts)


def test_a_long_dta_of_repeated_waveform_messages(mistras_dir, tmp_path, monkeypatch,
                                                  hashes):
    """A file made longer by repeating its waveform messages (as a long test appends them):
    every copy is read, in order, through the scratch map, equal to its original."""
    monkeypatch.setattr(scratch, "MIN_BYTES", 0)
    raw = (mistras_dir / FILES[0]).read_bytes()
    i, waves = 0, []
    while i + 3 <= len(raw):
        n = int.from_bytes(raw[i:i + 2], "little")
        if raw[i + 2] == 173:
            waves.append(raw[i:i + 2 + n])
        i += 2 + n
    assert len(waves) == 8
    p = tmp_path / "long.DTA"
    p.write_bytes(raw + b"".join(waves) * 25)
    hashes.take(p)
    st = read_dta(p, dtype="int16")
    hashes.check()
    assert len(st) == 8 * 26
    for k, tr in enumerate(st):
        np.testing.assert_array_equal(tr.data, st[k % 8].data)
        assert tr.stats.mistras.hit_ticks == st[k % 8].stats.mistras.hit_ticks


@pytest.mark.parametrize("name", FILES)
def test_waveform_readers_drop_the_time_driven_records(mistras_dir, name):
    """parse(time_driven=False), as read_dta uses it, decodes (and so checks) every
    time-driven record but keeps none: the hits and waveforms are those of the full parse,
    which keeps one record per message 2 or 3 of the file (counted by hand)."""
    p = mistras_dir / name
    raw = p.read_bytes()
    i, n_td = 0, 0
    while i + 3 <= len(raw):
        n_td += raw[i + 2] in (2, 3)
        i += 2 + int.from_bytes(raw[i:i + 2], "little")
    full, lean = parse(p), parse(p, time_driven=False)
    assert len(full.time_driven) == n_td
    assert lean.time_driven == []
    assert lean.hits == full.hits
    assert [w.ticks for w in lean.waveforms] == [w.ticks for w in full.waveforms]
    assert lean.setup == full.setup
