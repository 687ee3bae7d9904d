"""Throughput of the hit-feature step (aeproc.detection.features.hit_features).

Record: 4·10⁶ float32 samples at 1 MHz, Gaussian noise with ~8000 decaying bursts
(30–400 kHz, 50–800 samples), detected once with the constant threshold. Timed, best
of ``--repeat`` runs, hits per second:

1. *default*: ``hit_features`` with default settings (octave bands of Nyquist) — the
   baseline, measured in the same run;
2. *fixed bands*: four fixed bands 0–100/100–200/200–350/350–500 kHz (the former fixed
   bands, the top one cut at this record's Nyquist);
3. *openae*: ``openae=True`` (the 19 OpenAE features added);
4. *openae-core loop*: the OpenAE features by openae-core (C++), one call per feature
   and hit from Python, on the same spectra (numpy rFFT; openae-core takes a spectrum),
   if it is installed.

(The session that added the presets measured the then-committed ``hit_features`` at
15 099 hits/s against 15 341 for the new default: 1.02×.)

Second table (issue 18): hits of exactly 1024 samples (one FFT length, nfft = 1024) in a
float32 record, one core (scipy.fft's default of one worker, numba single-threaded):

5. *spectral features alone* (the batched rFFT with its compiled fill and per-row sums,
   ``features._Spectral``), against *rFFT alone* (``scipy.fft.rfft`` of the same rows,
   already tapered, in the same 256-row calls: the floor of any spectral step) and a
   *per-hit NumPy loop* (taper, ``np.fft.rfft``, |X|², peak, centroid, bands per hit);
6. *all features* (``hit_features`` with default settings) on the same hits.

With ``--against REV`` the ``features.py`` of a git revision (``git show``, read-only) is
timed on the same hits in the same run, and the largest relative difference of each
column against it is printed (the round-off bound of a change).

Usage::

    .venv/bin/python benchmarks/bench_features.py [--quick] [--repeat N] [--against REV]
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from aeproc.detection.features import OPENAE_COLUMNS, hit_features  # noqa: E402
from aeproc.detection.hits import threshold_hits  # noqa: E402


def record(n: int, rng: np.random.Generator) -> np.ndarray:
    """Noise with decaying bursts, float32 (one burst per ~500 samples)."""
    fs = 1e6
    x = 0.01 * rng.standard_normal(n)
    for k in rng.integers(0, n - 800, n // 500).tolist():
        m = int(rng.integers(50, 800))
        t = np.arange(m) / fs
        x[k : k + m] += rng.uniform(0.1, 1) * np.sin(2 * np.pi * rng.uniform(3e4, 4e5) * t) \
            * np.exp(-t / (m / fs / 3))
    return x.astype(np.float32)


#: Four fixed bands below this record's 500 kHz Nyquist frequency (kHz).
FIXED_BANDS_KHZ = ((0, 100), (100, 200), (200, 350), (350, 500))


def openae_core_loop(x, w, fs):
    """The OpenAE features with openae-core: per hit, per feature, from Python."""
    import openae.features as oa

    funcs = [getattr(oa, c.removeprefix("openae_").removesuffix("_Hz2").removesuffix("_Hz")
                     .removesuffix("_V2s").removesuffix("_V")) for c in OPENAE_COLUMNS]
    out = []
    for s, e in zip(w.trigger.tolist(), w.end.tolist(), strict=True):
        hit = np.ascontiguousarray(x[s : e + 1])
        spec = np.fft.rfft(hit, n=1 << (len(hit) - 1).bit_length()).astype(np.complex64)
        inp = oa.Input(samplerate=fs, timedata=hit, spectrum=spec)
        out.append([f(inp, 0.85) if f is oa.spectral_rolloff else f(inp) for f in funcs])
    return out


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


FFT_ROWS = 256  # rows per rFFT call of the reference (the features' own chunking)


def uniform_hits(n_hits: int, length: int, rng: np.random.Generator):
    """A float32 record of ``n_hits`` back-to-back hits of ``length`` samples each."""
    from aeproc.detection.hits import HitWindows

    x = (0.01 * rng.standard_normal(n_hits * length)).astype(np.float32)
    start = np.arange(n_hits, dtype=np.int64) * length
    peak = start + rng.integers(0, length, n_hits)
    return x, HitWindows(start=start, trigger=start, peak=peak, end=start + length - 1)


def rfft_alone(x, length: int):
    """``scipy.fft.rfft`` of the hits' rows, tapered beforehand (untimed), FFT_ROWS at a time."""
    import scipy.fft

    rows = x.reshape(-1, length).astype(np.float64) * np.hamming(length)

    def run() -> None:
        for r0 in range(0, len(rows), FFT_ROWS):
            scipy.fft.rfft(rows[r0 : r0 + FFT_ROWS], axis=1)
    return run


def numpy_loop(x, w, fs: float) -> None:
    """Peak, centroid and four band powers per hit, one ``np.fft.rfft`` per hit."""
    f = None
    for s, e in zip(w.trigger.tolist(), w.end.tolist(), strict=True):
        hit = x[s : e + 1].astype(np.float64)
        P = np.abs(np.fft.rfft(hit * np.hamming(len(hit)))) ** 2
        if f is None:
            f = np.fft.rfftfreq(len(hit), 1 / fs)
            edges = np.searchsorted(f, np.array([0, 62.5e3, 125e3, 250e3, 500e3]))
        _ = f[np.argmax(P)], (P @ f) / P.sum(), np.add.reduceat(P, edges[:-1])


def spectral_alone(x, w, fs: float):
    """The spectral step of ``hit_features`` on its own (one call over the whole record)."""
    from aeproc.detection.features import _Spectral, default_bands, spectrum_convention
    from aeproc.settings import Features

    spec = _Spectral(fs=fs, bands=default_bands(fs), conv=spectrum_convention(Features()),
                     openae=False, rolloff=0.85)
    return lambda: spec(x, w.trigger, w.end - w.trigger + 1)


def load_rev(rev: str):
    """``aeproc/detection/features.py`` of git revision ``rev`` as a module (or None)."""
    out = subprocess.run(["git", "-C", str(REPO), "show", f"{rev}:aeproc/detection/features.py"],
                         capture_output=True, text=True, check=False)
    if out.returncode != 0:
        return None
    path = Path(tempfile.mkdtemp(prefix="bench_features_")) / "features_rev.py"
    path.write_text(out.stdout)
    spec = importlib.util.spec_from_file_location("features_rev", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["features_rev"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def max_rel_diff(a, b) -> dict[str, float]:
    """Largest |a - b| / |b| of each float column (NaN where both are NaN: 0)."""
    out = {}
    for c in a.columns:
        u, v = a[c].to_numpy(), b[c].to_numpy()
        if u.dtype.kind != "f":
            out[c] = 0.0 if np.array_equal(u, v) else float("inf")
            continue
        with np.errstate(invalid="ignore", divide="ignore"):
            r = np.abs(u - v) / np.abs(v)
        r[(u == v) | (np.isnan(u) & np.isnan(v))] = 0.0
        out[c] = float(np.nanmax(r)) if len(r) else 0.0
    return out


def uniform_table(quick: bool, repeat: int, against: str | None) -> list[str]:
    """Table 2: 1024-sample hits, spectral step against the rFFT floor and a NumPy loop."""
    fs, length = 1e6, 1024
    n_hits = 5_000 if quick else 50_000
    x, w = uniform_hits(n_hits, length, np.random.default_rng(1))
    spec = spectral_alone(x, w, fs)
    spec()  # compiled kernels loaded (numba cache) before the clock
    hit_features(x, w, fs=fs, threshold_V=0.03)
    runs = {"rFFT alone (scipy.fft, 256 rows a call, taper untimed)": rfft_alone(x, length),
            "spectral features alone (`_Spectral`)": spec,
            "all features (`hit_features`, defaults)": lambda: hit_features(x, w, fs=fs,
                                                                            threshold_V=0.03)}
    loop_hits = min(n_hits, 5_000)
    runs["per-hit NumPy loop (spectral only)"] = lambda: numpy_loop(x, w.__class__(
        start=w.start[:loop_hits], trigger=w.trigger[:loop_hits], peak=w.peak[:loop_hits],
        end=w.end[:loop_hits]), fs)
    old = load_rev(against) if against else None
    if old is not None:
        old.hit_features(x, w, fs=fs, threshold_V=0.03)
        runs[f"all features, `features.py` of {against}"] = lambda: old.hit_features(
            x, w, fs=fs, threshold_V=0.03)
    times = {}
    for _ in range(repeat):  # interleaved: each round sees the same load
        for k, fn in runs.items():
            t0 = time.perf_counter()
            fn()
            times[k] = min(times.get(k, np.inf), time.perf_counter() - t0)
    hits = {k: (loop_hits if "loop" in k else n_hits) for k in runs}
    ref = times["rFFT alone (scipy.fft, 256 rows a call, taper untimed)"] / n_hits
    rows = [f"| {k} | {hits[k] / t:,.0f} | {t / hits[k] * 1e6:.2f} | {t / hits[k] / ref:.2f} |"
            for k, t in times.items()]
    lines = [
        "",
        f"### {n_hits} hits of {length} samples (float32, nfft = {length}), one core",
        "",
        f"Best of {repeat} interleaved rounds; µs per hit and the ratio to the rFFT alone in "
        "the same run (the machine is shared: the ratios are the comparable numbers). Goal: "
        "spectral features ≥ 100 000 hits/s.",
        "",
        "| run | hits/s | µs per hit | × rFFT alone |",
        "|---|---:|---:|---:|",
        *rows,
    ]
    if old is not None:
        new = hit_features(x, w, fs=fs, threshold_V=0.03)
        d = max_rel_diff(new, old.hit_features(x, w, fs=fs, threshold_V=0.03))
        worst = sorted(d.items(), key=lambda t: -t[1])[:6]
        lines += ["", f"Largest relative differences against {against} (same hits): "
                  + ", ".join(f"`{c}` {v:.1e}" for c, v in worst) + "."]
    return lines


def main(quick: bool = False, repeat: int = 5, against: str | None = None) -> str:
    """Run the benchmark; return its markdown section (``benchmarks/run_all.py``)."""
    fs = 1e6
    x = record(400_000 if quick else 4_000_000, np.random.default_rng(0))
    w = threshold_hits(x, fs=fs, threshold_V=0.06, hdt_s=30e-6)
    n = len(w)
    runs = {"default": lambda: hit_features(x, w, fs=fs, threshold_V=0.06),
            "fixed bands": lambda: hit_features(x, w, fs=fs, threshold_V=0.06,
                                                bands_kHz=FIXED_BANDS_KHZ),
            "openae": lambda: hit_features(x, w, fs=fs, threshold_V=0.06, openae=True)}
    if importlib.util.find_spec("openae") is not None:
        runs["openae-core loop"] = lambda: openae_core_loop(x, w, fs)
    times = {k: best(fn, repeat) for k, fn in runs.items()}
    rows = [f"| {k} | {n / t:,.0f} | {t:.3f} | {times['default'] / t:.2f} |"
            for k, t in times.items()]
    return "\n".join([
        "## Hit features (`hit_features`)",
        "",
        f"{n} hits in {len(x):.0e} samples at 1 MHz, best of {repeat} runs (thread of the "
        "caller; the feature step alone, after detection).",
        "",
        "| run | hits/s | time (s) | throughput vs default |",
        "|---|---:|---:|---:|",
        *rows,
        "",
        f"The OpenAE set adds {times['openae'] - times['default']:.3f} s to the default "
        "features here (vectorised)"
        + (f"; openae-core computes the same set in {times['openae-core loop']:.3f} s, one "
           "Python call per feature and hit" if "openae-core loop" in times else "") + ".",
        "",
        "Recommendation: keep the OpenAE set off unless its features are needed; openae-core "
        "stays a test reference (the vectorised set needs no extra dependency and matches it "
        "to float32 round-off).",
        *uniform_table(quick, repeat, against),
    ])


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="4·10⁵ samples instead of 4·10⁶")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--against", default=None,
                    help="git revision whose features.py is timed and compared too")
    args = ap.parse_args()
    print(main(quick=args.quick, repeat=args.repeat, against=args.against))
