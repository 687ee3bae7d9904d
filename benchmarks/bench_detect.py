"""Speed, memory and fidelity of hit detection on a long record (aeproc.detection.detector).

Record: 3·10⁸ float32 samples (1 MHz × 300 s; ``--quick``: 30 s), Gaussian noise
with decaying 150 kHz bursts, written once as aeproc HDF5 (``aeproc.io.hdf5``)
and once as MiniSEED (FLOAT32, for the baseline).

Tables:

1. Pipeline throughput and peak memory, each in its own subprocess (peak RSS from
   ``VmHWM`` of the worker, see ``benchmarks._common.peak_rss_mb``): read + recursive STA/LTA +
   onsets + signal strength + spectra of every hit —
   *baseline*: ``obspy.read`` (MiniSEED), ObsPy ``recursive_sta_lta`` and
   ``trigger_onset`` on the whole array, a Python loop over hits (signal strength,
   Hamming-windowed rFFT); *aeproc*: the HDF5 dataset read in blocks by
   :func:`aeproc.detection.stalta.onsets` and :func:`aeproc.detection.features.hit_features`. Also
   the
   constant-threshold detector (:func:`aeproc.detection.hits.threshold_hits` + features).
   Then the command rows (``aeproc detect`` against ObsPy's ``recursive_sta_lta`` alone),
   the whole threshold detection with all features in a warm process against the same
   function in the same process (issue 18: goal ≥ 4×; wall and CPU time), the floor of any
   detector command on that record (interpreter, numpy, h5py, the samples mapped and one
   pass, against ObsPy's function and both ``aeproc detect`` commands, fresh processes, wall
   and CPU time; issue 18, item 3) with the CPU time of each import the command needs, and
   the start-up of ``aeproc detect`` on a small file with the first call of each compiled
   kernel.
2. Fidelity knobs of the STA/LTA (error vs time on a 2·10⁷-sample excerpt): method,
   block warm-up ``warmup_lta``, and the record dtype (float32 vs float64), against
   ObsPy's whole-record function on the float64 samples.

Usage::

    .venv/bin/python benchmarks/bench_detect.py [--quick]
    .venv/bin/python benchmarks/bench_detect.py --startup   # the start-up rows alone
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

FS = 1_000_000.0
NSTA, NLTA = 100, 10_000  # 0.1 ms and 10 ms at 1 MHz
THR_ON, THR_OFF = 4.0, 1.5
THRESHOLD_V = 8e-3  # 8 × the noise σ
NOISE_V = 1e-3
CHUNK = 1 << 22
#: the command-line rows: `aeproc detect` as the issue measures it (50 µs / 1 ms at 1 MHz)
CLI_STA_S, CLI_LTA_S, CLI_RATE_PER_S = 50e-6, 1e-3, 300.0
CLI_ARGS = ["--method", "recursive_stalta", "--sta-s", f"{CLI_STA_S:g}", "--lta-s",
            f"{CLI_LTA_S:g}", "--thr-on", f"{THR_ON:g}", "--thr-off", f"{THR_OFF:g}"]


# ------------------------------------------------------------------ the record


def _generate(n: int, seed: int = 7, dtype: type = np.float32,
              rate_per_s: float = 20.0) -> np.ndarray:
    """Noise with bursts (``rate_per_s`` of them per second), built block by block."""
    rng = np.random.default_rng(seed)
    x = np.empty(n, dtype=dtype)
    step = 10_000_000
    for lo in range(0, n, step):
        hi = min(n, lo + step)
        x[lo:hi] = rng.standard_normal(hi - lo, dtype=dtype) * dtype(NOISE_V)
    t = np.arange(2000) / FS
    burst = (np.sin(2 * np.pi * 150e3 * t) * np.exp(-t / 200e-6)).astype(dtype)
    n_bursts = int(rate_per_s * n / FS)
    for k in rng.integers(NLTA, n - len(t), n_bursts):
        x[k : k + len(t)] += dtype(rng.uniform(0.02, 0.2)) * burst
    return x


def _write(n: int, folder: Path) -> tuple[Path, Path]:
    from obspy import Stream, Trace, UTCDateTime

    x = _generate(n)
    tr = Trace(x, header={"sampling_rate": FS, "station": "AE1", "channel": "HHZ",
                          "starttime": UTCDateTime(2024, 1, 1)})  # fmt: skip
    h5 = folder / "record.h5"
    try:
        from aeproc.io.hdf5 import write_stream

        write_stream(Stream([tr]), h5)
    except ImportError:  # readers not present: a plain dataset
        import h5py

        with h5py.File(h5, "w") as f:
            f.create_dataset("waveforms/00000", data=x)
    ms = folder / "record.mseed"
    Stream([tr]).write(str(ms), format="MSEED", encoding="FLOAT32", reclen=4096)
    return h5, ms


def _write_cli_record(n: int, folder: Path) -> Path:
    """The record of the command-line rows: ~300 bursts per second, aeproc HDF5 only."""
    from obspy import Stream, Trace, UTCDateTime

    from aeproc.io.hdf5 import write_stream

    x = _generate(n, seed=8, rate_per_s=CLI_RATE_PER_S)
    tr = Trace(x, header={"sampling_rate": FS, "station": "AE1", "channel": "HHZ",
                          "starttime": UTCDateTime(2024, 1, 1)})  # fmt: skip
    h5 = folder / "cli.h5"
    write_stream(Stream([tr]), h5)
    return h5


# ------------------------------------------------------------------ workers (subprocesses)


def _preimport() -> None:
    """Import what either pipeline uses before its clock starts (obspy.signal takes seconds)."""
    import h5py  # noqa: F401
    import obspy.signal.trigger  # noqa: F401
    from obspy import read  # noqa: F401

    import aeproc.detection.features
    import aeproc.detection.stalta  # noqa: F401


def _rss_mb() -> float:
    from benchmarks._common import peak_rss_mb

    return peak_rss_mb()


def _worker_baseline(ms: str) -> dict:
    from obspy import read
    from obspy.signal.trigger import recursive_sta_lta, trigger_onset

    t0 = time.perf_counter()
    x = read(ms)[0].data
    t_read = time.perf_counter() - t0
    cf = recursive_sta_lta(x, NSTA, NLTA)
    picks = trigger_onset(cf, THR_ON, THR_OFF)
    ss = []
    peak_f = []
    for on, off in picks:
        seg = x[on : off + 1].astype(np.float64)
        ss.append(np.sum(np.abs(seg)) / FS)
        nfft = 1 << int(np.ceil(np.log2(len(seg))))
        P = np.abs(np.fft.rfft(seg * np.hamming(len(seg)), nfft)) ** 2
        peak_f.append(np.argmax(P) * FS / nfft)
    dt = time.perf_counter() - t0
    return {"n": len(x), "s": dt, "read_s": t_read, "hits": len(picks), "rss_mb": _rss_mb(),
            "onsets": [int(p[0]) for p in picks[:2000]], "ss": ss[:2000]}  # fmt: skip


def _open_h5(h5: str):
    import h5py

    f = h5py.File(h5, "r")
    return f, f["waveforms/00000"]


def _worker_aeproc(h5: str) -> dict:
    from aeproc.detection.features import hit_features
    from aeproc.detection.hits import HitWindows, find_peaks
    from aeproc.detection.stalta import onsets

    t0 = time.perf_counter()
    f, ds = _open_h5(h5)
    with f:
        on, off = onsets(ds, nsta=NSTA, nlta=NLTA, levels=(THR_ON, THR_OFF),
                         method="recursive", chunk_samples=CHUNK)  # fmt: skip
        t_onsets = time.perf_counter() - t0
        w = HitWindows(start=on, trigger=on, peak=find_peaks(ds, on, off), end=off)
        feats = hit_features(ds, w, fs=FS, threshold_V=None)
        n = ds.shape[0]
    dt = time.perf_counter() - t0
    return {"n": n, "s": dt, "onsets_s": t_onsets, "hits": len(on), "rss_mb": _rss_mb(),
            "onsets": on[:2000].tolist(), "ss": feats.signal_strength_Vs[:2000].tolist()}


def _worker_threshold(h5: str) -> dict:
    from aeproc.detection.features import hit_features
    from aeproc.detection.hits import threshold_hits

    t0 = time.perf_counter()
    f, ds = _open_h5(h5)
    with f:
        w = threshold_hits(ds, fs=FS, threshold_V=THRESHOLD_V, hdt_s=200e-6, pretrigger_s=50e-6,
                           chunk_samples=CHUNK)  # fmt: skip
        t_hits = time.perf_counter() - t0
        hit_features(ds, w, fs=FS, threshold_V=THRESHOLD_V)
        n = ds.shape[0]
    dt = time.perf_counter() - t0
    return {"n": n, "s": dt, "hits_s": t_hits, "hits": len(w), "rss_mb": _rss_mb()}


def _worker_fidelity(h5: str) -> dict:
    from obspy.signal.trigger import classic_sta_lta, recursive_sta_lta, trigger_onset

    from aeproc.detection.stalta import characteristic, onsets

    # a float64 excerpt and its float32 rounding (the record dtype knob)
    x64 = _generate(min(int(h5), 20_000_000), seed=11, dtype=np.float64)
    x32 = x64.astype(np.float32)
    rows = []
    for method, ref_fn in (("recursive", recursive_sta_lta), ("classic", classic_sta_lta)):
        t0 = time.perf_counter()
        ref = ref_fn(x64, NSTA, NLTA)
        t_ref = time.perf_counter() - t0
        ref_on = np.asarray(trigger_onset(ref, THR_ON, THR_OFF)).reshape(-1, 2)
        variants = [("whole, float64 (one block; first call: numba start-up)", x64, None, 40.0)]
        warm = (2.0, 5.0, 10.0, 40.0) if method == "recursive" else (40.0,)
        variants += [(f"blocks, warmup {k:g} LTA, float64", x64, CHUNK, k) for k in warm]
        variants += [("blocks, warmup 40 LTA, float32 record", x32, CHUNK, 40.0)]
        for label, x, chunk, k in variants:
            t0 = time.perf_counter()
            cf = characteristic(x, nsta=NSTA, nlta=NLTA, method=method, chunk_samples=chunk,
                                warmup_lta=k)  # fmt: skip
            t = time.perf_counter() - t0
            on, off = onsets(x, nsta=NSTA, nlta=NLTA, levels=(THR_ON, THR_OFF),
                             method=method, chunk_samples=chunk, warmup_lta=k)  # fmt: skip
            same = len(on) == len(ref_on) and np.array_equal(np.column_stack([on, off]), ref_on)
            m = np.arange(len(ref)) >= NLTA  # ObsPy sets the first nlta samples to 0
            err = float(np.max(np.abs(cf[m] / ref[m] - 1)))
            rows.append({"method": method, "variant": label, "err": err, "s": t,
                         "ref_s": t_ref, "onsets_same": bool(same), "n_onsets": len(ref_on)})
    return {"n": len(x32), "rows": rows, "rss_mb": _rss_mb()}


def _worker_obspy_cf(h5: str) -> dict:
    """ObsPy's ``recursive_sta_lta`` alone on the CLI record's samples (read untimed), best of 3."""
    from obspy.signal.trigger import recursive_sta_lta

    f, ds = _open_h5(h5)
    with f:
        x = ds[:]
    nsta, nlta = round(CLI_STA_S * FS), round(CLI_LTA_S * FS)
    best = best_cpu = float("inf")
    for _ in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        cf = recursive_sta_lta(x, nsta, nlta)  # its float64 copy of the float32 samples included
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
        del cf
    return {"n": len(x), "s": best, "cpu_s": best_cpu}


def _worker_warm_detect(h5: str) -> dict:
    """The whole threshold detection with all features, in a warm process, against ObsPy's
    ``recursive_sta_lta`` alone on the same float32 samples: interleaved, best of each.

    aeproc: ``aeproc.read`` (samples memory-mapped) then ``detect`` with the defaults
    (constant threshold at 6 burst-free noise σ, HDT/PDT/HLT, tails, AIC onsets, every
    feature and spectrum); also ``threshold_hits`` + ``hit_features`` alone. ObsPy: its
    function on the samples already in memory (its float64 copy included).
    """
    from obspy.signal.trigger import recursive_sta_lta

    import aeproc
    from aeproc.detection.detector import detect
    from aeproc.detection.features import hit_features
    from aeproc.detection.hits import threshold_hits
    from aeproc.detection.noise import burst_free_sigma

    st = aeproc.read(h5)
    x = st[0].data
    thr = 6 * burst_free_sigma(x)
    nsta, nlta = round(CLI_STA_S * FS), round(CLI_LTA_S * FS)

    def ours():
        return detect(st)

    def parts():
        w = threshold_hits(x, fs=FS, threshold_V=thr, hdt_s=200e-6, pretrigger_s=50e-6)
        return len(hit_features(x, w, fs=FS, threshold_V=thr))

    def obspy():
        return recursive_sta_lta(x, nsta, nlta)

    t_first = time.perf_counter()
    n_hits = len(ours())  # first call: compiled kernels loaded from numba's cache
    t_first = time.perf_counter() - t_first
    parts()
    obspy()
    best = {"detect": np.inf, "parts": np.inf, "obspy": np.inf}
    cpu = dict(best)
    ratios = []
    for _ in range(3):  # interleaved rounds: each sees the same load
        round_t = {}
        for k, fn in (("detect", ours), ("parts", parts), ("obspy", obspy)):
            t0, c0 = time.perf_counter(), time.process_time()
            fn()
            round_t[k] = time.perf_counter() - t0
            best[k] = min(best[k], round_t[k])
            cpu[k] = min(cpu[k], time.process_time() - c0)
        ratios.append(round_t["obspy"] / round_t["detect"])
    return {"n": len(x), "hits": n_hits, "first_s": t_first, "detect_s": best["detect"],
            "parts_s": best["parts"], "obspy_s": best["obspy"], "ratios": ratios,
            "cpu_s": cpu, "rss_mb": _rss_mb()}


#: A fresh process running `aeproc detect` on a small file, the first call of every compiled
#: kernel timed by wrapping numba's dispatcher (what the kernels cost at start-up); CPU
#: (process) time at the end, and which of the heavy modules the command imported.
_STARTUP_CODE = """
import json, sys, time
T = time.perf_counter
t0 = T()
import numba.core.dispatcher as nd
t_numba = T() - t0
loads, orig = {}, nd.Dispatcher._compile_for_args
def wrapped(self, *a, **k):
    t = T()
    try:
        return orig(self, *a, **k)
    finally:
        loads[self.py_func.__module__.rsplit('.', 1)[-1] + '.' + self.py_func.__name__] = T() - t
nd.Dispatcher._compile_for_args = wrapped
from aeproc.cli import main
t_imp = T() - t0
try:
    main(['detect', sys.argv[1], '-o', sys.argv[2]])
except SystemExit:
    pass
print(json.dumps({'total': T() - t0, 'numba': t_numba, 'cli': t_imp, 'loads': loads,
                  'cpu': time.process_time(),
                  'modules': sorted(m for m in STARTUP_MODULES if m in sys.modules)}))
"""

#: Modules whose presence in the `aeproc detect` process the start-up rows report.
STARTUP_MODULES = ("pandas", "pyarrow", "numba", "scipy.fft", "scipy.linalg", "scipy.special",
                   "cffi", "pycparser", "obspy.signal", "matplotlib", "scipy.signal")

#: The start-up budget of `aeproc detect`, in the order the command pays it: the CPU time of
#: each import after the previous ones (``scipy.linalg``: numba's BLAS check when its target
#: loads; ``cffi``: numba's CFFI typing, which parses C declarations with ``pycparser``), then
#: the first dispatch of a cached kernel (numba's registries, LLVM and NRT set-up).
_BUDGET_CODE = """
import json, time
T = time.process_time
out, t0 = {"interpreter (to the first line)": T()}, T()
for name in ("numpy", "pandas", "obspy", "h5py", "numba", "scipy.fft", "scipy.linalg",
             "cffi"):
    __import__(name)
    if name == "cffi":
        import cffi
        cffi.FFI()  # what numba.core.typing.cffi_utils does on import (pycparser)
    t = T(); out["import " + name] = t - t0; t0 = t
from aeproc.detection._feature_kernels import peaks
import numpy as np
peaks(np.zeros(4, np.float32), np.zeros(1, np.int64), np.ones(1, np.int64), -1,
      np.zeros(1, np.int64))
out["first numba dispatch (cached kernel)"] = T() - t0
print(json.dumps(out))
"""


def _startup_rows(folder: Path, repeat: int = 5) -> dict:
    """Start-up of `aeproc detect` on a 2·10⁵-sample file (fresh processes, best of
    ``repeat``): the whole command's wall and CPU time, its import budget (CPU, each import
    after the previous ones), and the first call of each compiled kernel (median)."""
    from obspy import Stream, Trace, UTCDateTime

    from aeproc.io.hdf5 import write_stream

    tiny = folder / "tiny.h5"
    tr = Trace(_generate(200_000, seed=9, rate_per_s=CLI_RATE_PER_S),
               header={"sampling_rate": FS, "starttime": UTCDateTime(2024, 1, 1)})
    write_stream(Stream([tr]), tiny)
    aeproc = str(Path(sys.executable).with_name("aeproc"))
    cmd = [aeproc, "detect", str(tiny), "-o", str(folder / "tiny_cat.h5")]
    _time_cpu(cmd, repeat=1)  # the first run may write numba's caches: not counted
    runs, best, budgets = [], [float("inf"), float("inf")], []
    for _ in range(repeat):  # interleaved: each round sees the same load
        w, c = _time_cpu(cmd, repeat=1)
        best = [min(best[0], w), min(best[1], c)]
        out = subprocess.run([sys.executable, "-c", _STARTUP_CODE.replace(
            "STARTUP_MODULES", repr(STARTUP_MODULES)), str(tiny), str(folder / "tiny_cat.h5")],
            capture_output=True, text=True, check=False)  # fmt: skip
        if out.returncode != 0:
            raise RuntimeError(out.stderr[-3000:])
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
        budgets.append(json.loads(subprocess.run(
            [sys.executable, "-c", _BUDGET_CODE], capture_output=True, text=True,
            check=True).stdout.strip().splitlines()[-1]))  # fmt: skip
    med = lambda vals: float(np.median(list(vals)))  # noqa: E731
    names = sorted({n for r in runs for n in r["loads"]})
    return {"wall": best[0], "cpu": best[1], "total": med(r["total"] for r in runs),
            "numba": med(r["numba"] for r in runs), "cli": med(r["cli"] for r in runs),
            "loads": {n: med(r["loads"].get(n, 0.0) for r in runs) for n in names},
            "budget": {k: min(b[k] for b in budgets) for k in budgets[0]},
            "modules": runs[-1]["modules"], "load": os.getloadavg(),
            "pyc": not os.environ.get("PYTHONDONTWRITEBYTECODE")}


def _absent(step: str, start: dict) -> bool:
    """Whether the budget's ``import X`` step is a module the command did not import."""
    name = step.removeprefix("import ")
    return name in STARTUP_MODULES and name not in start["modules"]


def _startup_lines(start: dict) -> list[str]:
    """The markdown of :func:`_startup_rows`."""
    budget = start["budget"]
    return [
        "### Start-up: `aeproc detect` on a 2·10⁵-sample file (numba caches warm)",
        "",
        f"Fresh processes, interleaved, best of 5 (load average {start['load'][0]:.1f}; "
        f"bytecode caches {'written' if start['pyc'] else 'off: PYTHONDONTWRITEBYTECODE'}): "
        f"whole command {start['wall']:.2f} s wall, {start['cpu']:.2f} s CPU. It imports "
        f"{', '.join(f'`{m}`' for m in start['modules'])}.",
        "",
        "| start-up step (CPU, each after the ones above) | CPU (s) |",
        "|---|---:|",
        *(f"| {k}{' (not imported by the command)' if _absent(k, start) else ''} | {v:.3f} |"
          for k, v in budget.items()),
        f"| together (what the command imports) | "
        f"{sum(v for k, v in budget.items() if not _absent(k, start)):.3f} |",
        "",
        f"Median wall times in the command's process: `import numba` {start['numba']:.2f} s, "
        f"`import aeproc.cli` (numba included) {start['cli']:.2f} s, the whole command "
        f"{start['total']:.2f} s. First call of each compiled kernel (the first pays numba's "
        "one-off target set-up):",
        "",
        "| kernel | first call (s) |",
        "|---|---:|",
        *(f"| `{k}` | {v:.3f} |" for k, v in sorted(start["loads"].items(),
                                                    key=lambda t: -t[1])),
        "",
    ]


def _time_command(argv: list[str], repeat: int = 3) -> tuple[float, str]:
    """Best wall time of ``argv`` in fresh processes, and its last stdout line."""
    best, last = float("inf"), ""
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = subprocess.run(argv, capture_output=True, text=True, check=False)
        best = min(best, time.perf_counter() - t0)
        if out.returncode != 0:
            raise RuntimeError(f"{argv[:3]} failed:\n{out.stderr[-3000:]}")
        last = (out.stdout.strip().splitlines() or [""])[-1]
    return best, last


def _cli_rows(h5: Path, folder: Path) -> dict:
    """`aeproc detect` (fresh process, reading included) against ObsPy's function alone."""
    aeproc = str(Path(sys.executable).with_name("aeproc"))
    res = {}
    res["help_s"], _ = _time_command([aeproc, "detect", "--help"])
    res["import_s"], _ = _time_command([sys.executable, "-c", "import aeproc.cli"])
    rows = []
    for _ in range(3):  # interleaved: each pair sees the same load on the shared machine
        cmd = [aeproc, "detect", str(h5), "-o", str(folder / "cli_catalog.h5"), *CLI_ARGS]
        t_cli, line = _time_command(cmd, repeat=1)
        ref = _run_worker("obspy_cf", h5)
        rows.append((t_cli, ref["s"], line))
    res["cli_s"] = min(r[0] for r in rows)
    res["obspy_s"] = min(r[1] for r in rows)
    res["ratios"] = [r[1] / r[0] for r in rows]
    res["line"], res["n"] = rows[-1][2], ref["n"]
    return res


#: The floor of any detector command on the CLI record, in a fresh process (issue 18, item 3):
#: interpreter start-up, numpy and h5py, the float32 samples mapped from the page cache and
#: one pass over them (their maximum) — nothing a detector could skip.
_FLOOR_CODE = """
import sys
import numpy as np, h5py
with h5py.File(sys.argv[1], "r") as f:
    ds = f["waveforms/00000"]
    off, n, dt = ds.id.get_offset(), ds.shape[0], ds.dtype
x = np.memmap(sys.argv[1], dtype=dt, mode="r", offset=off, shape=(n,))
print(float(x.max()))
"""
#: ObsPy's function as a command: the same, with ``obspy.signal.trigger`` imported and
#: ``recursive_sta_lta`` on the samples (its float64 copy included).
_OBSPY_CODE = _FLOOR_CODE.replace(
    "print(float(x.max()))",
    "from obspy.signal.trigger import recursive_sta_lta\n"
    f"print(float(recursive_sta_lta(np.asarray(x), {round(CLI_STA_S * FS)}, "
    f"{round(CLI_LTA_S * FS)}).max()))")
#: The imports every aeproc detect command needs, each timed (CPU), then the first
#: dispatch of a cached numba kernel (numba's one-off set-up).
_IMPORTS_CODE = """
import json, time
T = time.process_time
out, t0 = {}, T()
for name in ("numpy", "h5py", "obspy", "pandas", "numba", "scipy.fft"):
    __import__(name)
    t = T(); out[name] = t - t0; t0 = t
from aeproc.detection._feature_kernels import peaks
import numpy as np
peaks(np.zeros(4, np.float32), np.zeros(1, np.int64), np.ones(1, np.int64), -1,
      np.zeros(1, np.int64))
out["first numba dispatch (cached kernel)"] = T() - t0
print(json.dumps(out))
"""


def _time_cpu(argv: list[str], repeat: int = 5) -> tuple[float, float]:
    """Best wall and best CPU (user + system, children) time of ``argv`` in fresh processes."""
    best_wall, best_cpu = float("inf"), float("inf")
    for _ in range(repeat):
        c0 = os.times()
        t0 = time.perf_counter()
        out = subprocess.run(argv, capture_output=True, text=True, check=False)
        wall = time.perf_counter() - t0
        c1 = os.times()
        if out.returncode != 0:
            raise RuntimeError(f"{argv[:3]} failed:\n{out.stderr[-3000:]}")
        best_wall = min(best_wall, wall)
        best_cpu = min(best_cpu, (c1.children_user - c0.children_user)
                       + (c1.children_system - c0.children_system))
    return best_wall, best_cpu


def _floor_rows(h5: Path, folder: Path, repeat: int = 5) -> dict:
    """Issue 18, item 3: the lower bound of a detector command against ObsPy's function.

    Fresh processes, interleaved (each round runs every command once), best of ``repeat``
    wall and CPU times; the record is read once before, so it is in the page cache.
    """
    aeproc = str(Path(sys.executable).with_name("aeproc"))
    py = sys.executable
    cmds = {
        "python -c pass": [py, "-c", "pass"],
        "python -c 'import numpy'": [py, "-c", "import numpy"],
        "floor: numpy + h5py + map the samples + one pass": [py, "-c", _FLOOR_CODE, str(h5)],
        "ObsPy command: floor + recursive_sta_lta": [py, "-c", _OBSPY_CODE, str(h5)],
        "aeproc detect (STA/LTA, all features)": [
            aeproc, "detect", str(h5), "-o", str(folder / "floor_cat.h5"), *CLI_ARGS],
        "aeproc detect (threshold, defaults)": [
            aeproc, "detect", str(h5), "-o", str(folder / "floor_cat2.h5")],
    }
    _time_cpu(cmds["floor: numpy + h5py + map the samples + one pass"], repeat=1)  # cache it
    best = {k: [float("inf"), float("inf")] for k in cmds}
    for _ in range(repeat):
        for k, argv in cmds.items():
            w, c = _time_cpu(argv, repeat=1)
            best[k] = [min(best[k][0], w), min(best[k][1], c)]
    imports = [json.loads(subprocess.run([py, "-c", _IMPORTS_CODE], capture_output=True,
                                         text=True, check=True).stdout.strip().splitlines()[-1])
               for _ in range(repeat)]
    imp = {k: min(r[k] for r in imports) for k in imports[0]}
    cf = _run_worker("obspy_cf", h5)
    return {"rows": best, "imports": imp, "cf_s": cf["s"], "cf_cpu_s": cf["cpu_s"],
            "n": cf["n"]}


WORKERS = {"obspy_cf": _worker_obspy_cf, "baseline": _worker_baseline, "aeproc": _worker_aeproc,
           "threshold": _worker_threshold, "fidelity": _worker_fidelity,
           "warm_detect": _worker_warm_detect}  # fmt: skip


def _run_worker(kind: str, path: Path | str) -> dict:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1"}  # fmt: skip
    out = subprocess.run(
        [sys.executable, __file__, "--worker", kind, str(path)],
        capture_output=True, text=True, env=env, check=False,
    )  # fmt: skip
    if out.returncode != 0:
        raise RuntimeError(f"worker {kind} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


# ------------------------------------------------------------------ report


def _floor_lines(floor: dict) -> list[str]:
    """The markdown of :func:`_floor_rows`."""
    cf, cf_cpu, n = floor["cf_s"], floor["cf_cpu_s"], floor["n"]
    lines = [
        "### The floor of a detector command (issue 18, item 3)",
        "",
        f"The CLI record ({n:.3g} float32 samples, in the page cache), each command in a fresh "
        "process, interleaved rounds, best of 5 wall and CPU (user + system) times. "
        f"ObsPy's `recursive_sta_lta` alone on the samples in memory: {cf:.3f} s wall, "
        f"{cf_cpu:.3f} s CPU. The last columns are those times over the command's (a ratio "
        "≥ 1 is the STA/LTA goal, ≥ 4 the threshold goal).",
        "",
        "| command | wall (s) | CPU (s) | ObsPy function / command (wall) | (CPU) |",
        "|---|---:|---:|---:|---:|",
    ]
    for k, (w, c) in floor["rows"].items():
        lines.append(f"| {k} | {w:.3f} | {c:.3f} | {cf / w:.2f} | {cf_cpu / max(c, 1e-3):.2f} |")
    lines += [
        "",
        "CPU time of each import the `aeproc detect` process needs (in this order, each "
        "after the previous ones): " + ", ".join(f"{k} {v:.3f} s"
                                                  for k, v in floor["imports"].items())
        + f"; together {sum(floor['imports'].values()):.2f} s.",
        "",
    ]
    return lines


def main(quick: bool = False) -> str:
    """Run the benchmark and return its markdown section."""
    n = 30_000_000 if quick else 300_000_000
    with tempfile.TemporaryDirectory(prefix="bench_detect_") as tmp:
        folder = Path(tmp)
        t0 = time.perf_counter()
        gen = subprocess.run([sys.executable, __file__, "--generate", str(n), str(folder)],
                             capture_output=True, text=True, check=False)  # fmt: skip
        if gen.returncode != 0:
            raise RuntimeError(gen.stderr[-3000:])
        t_gen = time.perf_counter() - t0
        h5, ms = folder / "record.h5", folder / "record.mseed"
        base = _run_worker("baseline", ms)
        ours = _run_worker("aeproc", h5)
        thr = _run_worker("threshold", h5)
        fid = _run_worker("fidelity", str(n))
        sizes = (h5.stat().st_size / 1e6, ms.stat().st_size / 1e6)
        gen = subprocess.run([sys.executable, __file__, "--generate-cli", str(n), str(folder)],
                             capture_output=True, text=True, check=False)  # fmt: skip
        if gen.returncode != 0:
            raise RuntimeError(gen.stderr[-3000:])
        cli = _cli_rows(folder / "cli.h5", folder)
        warm = _run_worker("warm_detect", folder / "cli.h5")
        floor = _floor_rows(folder / "cli.h5", folder)
        start = _startup_rows(folder)

    same_onsets = base["onsets"] == ours["onsets"]
    ss_rel = (
        float(np.max(np.abs(np.array(ours["ss"]) / np.array(base["ss"]) - 1)))
        if same_onsets and base["ss"] else float("nan")
    )  # fmt: skip
    mss = lambda r: r["n"] / r["s"] / 1e6  # noqa: E731
    lines = [
        "## Detection (`aeproc.detection.detector`)",
        "",
        f"Record: {n:.3g} float32 samples at 1 MHz ({n / FS:.0f} s), noise σ = 1 mV with "
        f"{int(20 * n / FS)} decaying 150 kHz bursts; HDF5 {sizes[0]:.0f} MB, MiniSEED "
        f"{sizes[1]:.0f} MB (written in {t_gen:.0f} s). Recursive STA/LTA {NSTA}/{NLTA} "
        f"samples, on/off {THR_ON:g}/{THR_OFF:g}; blocks of {CHUNK} samples. One process "
        "each, single-threaded BLAS; peak RSS of the whole process.",
        "",
        "| pipeline | time (s) | throughput (MS/s) | ratio to baseline | peak RSS (MB) | hits |",
        "|---|---:|---:|---:|---:|---:|",
        f"| baseline: obspy.read MiniSEED + ObsPy STA/LTA + trigger_onset + loop over hits "
        f"| {base['s']:.1f} | {mss(base):.1f} | 1.00 | {base['rss_mb']:.0f} | {base['hits']} |",
        f"| aeproc: HDF5 blocks → `onsets` → `hit_features` (all features + spectra) "
        f"| {ours['s']:.1f} | {mss(ours):.1f} | {mss(ours) / mss(base):.2f} | "
        f"{ours['rss_mb']:.0f} | {ours['hits']} |",
        f"| aeproc threshold detector: `threshold_hits` + `hit_features` "
        f"| {thr['s']:.1f} | {mss(thr):.1f} | {mss(thr) / mss(base):.2f} | "
        f"{thr['rss_mb']:.0f} | {thr['hits']} |",
        "",
        f"Same onsets as the baseline (first 2000): {'yes' if same_onsets else 'NO'}; "
        f"signal strength max relative difference {ss_rel:.1e}. Baseline read alone "
        f"{base['read_s']:.1f} s; aeproc onsets alone {ours['onsets_s']:.1f} s; threshold "
        f"hits alone {thr['hits_s']:.1f} s ({n / thr['hits_s'] / 1e6:.0f} MS/s). The baseline's "
        "memory grows with the record (float32 samples + float64 copy + float64 function: "
        "20 bytes/sample); aeproc's is set by the block length.",
        "",
        "### The command: `aeproc detect` against ObsPy's characteristic function alone",
        "",
        f"Record: {cli['n']:.3g} float32 samples at 1 MHz, ~{CLI_RATE_PER_S:g} bursts/s, aeproc "
        f"HDF5. `aeproc detect cli.h5 -o cat.h5 {' '.join(CLI_ARGS)}` (frozen LTA, the "
        "default) in a fresh process: start-up, reading, detection, features, catalog "
        "written. Against ObsPy's `recursive_sta_lta` alone on the same float32 samples "
        "(already in memory; its float64 copy included), in its own process. Three "
        "interleaved pairs (the machine is shared), best of each side.",
        "",
        "| what | time (s) | throughput (MS/s) |",
        "|---|---:|---:|",
        f"| `aeproc detect` (whole command) | {cli['cli_s']:.2f} | "
        f"{cli['n'] / cli['cli_s'] / 1e6:.0f} |",
        f"| ObsPy `recursive_sta_lta` alone | {cli['obspy_s']:.2f} | "
        f"{cli['n'] / cli['obspy_s'] / 1e6:.0f} |",
        f"| ratio ObsPy function / whole command (goal ≥ 1) | "
        f"{cli['obspy_s'] / cli['cli_s']:.2f} | pairs: "
        f"{', '.join(f'{r:.2f}' for r in cli['ratios'])} |",
        f"| `aeproc detect --help` (start-up) | {cli['help_s']:.2f} | |",
        f"| `python -c 'import aeproc.cli'` | {cli['import_s']:.2f} | |",
        "",
        f"Output: {cli['line']}",
        "",
        "### Threshold detection with all features against ObsPy's `recursive_sta_lta` alone "
        "(warm process)",
        "",
        f"The same record ({warm['n']:.3g} float32 samples, ~{CLI_RATE_PER_S:g} bursts/s) read "
        "with `aeproc.read` (memory-mapped) in one process; `detect(st)` with the defaults "
        "(constant threshold at 6 burst-free noise σ, HDT/PDT/HLT, tails, every feature and "
        "spectrum) against ObsPy's `recursive_sta_lta` on the same samples (its float64 copy "
        "included), timed in the same process, three interleaved rounds, best of each. "
        "Goal: ratio ≥ 4.",
        "",
        "| what | time (s) | throughput (MS/s) |",
        "|---|---:|---:|",
        f"| `detect(st)` (threshold, all features; {warm['hits']} hits) | "
        f"{warm['detect_s']:.3f} | {warm['n'] / warm['detect_s'] / 1e6:.0f} |",
        f"| `threshold_hits` + `hit_features` alone | {warm['parts_s']:.3f} | "
        f"{warm['n'] / warm['parts_s'] / 1e6:.0f} |",
        f"| ObsPy `recursive_sta_lta` alone | {warm['obspy_s']:.3f} | "
        f"{warm['n'] / warm['obspy_s'] / 1e6:.0f} |",
        f"| ratio ObsPy / `detect` (goal ≥ 4) | {warm['obspy_s'] / warm['detect_s']:.2f} | "
        f"rounds: {', '.join(f'{r:.2f}' for r in warm['ratios'])} |",
        f"| first `detect` of the process (kernels loaded) | {warm['first_s']:.3f} | |",
        "",
        f"CPU time (user + system, best of 3; steadier than wall time on a shared machine): "
        f"`detect` {warm['cpu_s']['detect']:.3f} s, `threshold_hits` + `hit_features` "
        f"{warm['cpu_s']['parts']:.3f} s, ObsPy {warm['cpu_s']['obspy']:.3f} s (ratio "
        f"{warm['cpu_s']['obspy'] / warm['cpu_s']['detect']:.2f}).",
        "",
        *_floor_lines(floor),
        *_startup_lines(start),
        f"### STA/LTA fidelity ({fid['n']:.2g}-sample excerpt; error = max |cf/cf_ref − 1| "
        "against ObsPy on the whole float64 excerpt)",
        "",
        "| method | variant | max rel. error | time (s) | time / ObsPy whole | onsets identical |",
        "|---|---|---:|---:|---:|:---:|",
    ]
    for r in fid["rows"]:
        lines.append(
            f"| {r['method']} | {r['variant']} | {r['err']:.1e} | {r['s']:.2f} | "
            f"{r['s'] / r['ref_s']:.2f} | {'yes' if r['onsets_same'] else 'no'} |"
        )
    lines += [
        "",
        "The kernels carry the filters' state across blocks, so every warm-up gives the "
        "whole-record function (`warmup_lta` is unused). Store records as float32 "
        "(half the I/O; the function then differs by the float32 rounding of the samples, "
        "~1e-7, which can move an onset only where cf touches a threshold).",
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    if len(sys.argv) >= 2 and sys.argv[1] == "--worker":
        _preimport()
        print(json.dumps(WORKERS[sys.argv[2]](sys.argv[3])))
    elif len(sys.argv) >= 2 and sys.argv[1] == "--generate-cli":
        _write_cli_record(int(sys.argv[2]), Path(sys.argv[3]))
    elif len(sys.argv) >= 2 and sys.argv[1] == "--generate":
        _write(int(sys.argv[2]), Path(sys.argv[3]))
    elif len(sys.argv) >= 2 and sys.argv[1] == "--startup":  # the start-up rows alone
        with tempfile.TemporaryDirectory(prefix="bench_detect_") as tmp:
            print("\n".join(_startup_lines(_startup_rows(Path(tmp)))))
    else:
        print(main(quick="--quick" in sys.argv))
