# ruff: noqa: N815  (field names carry their SI unit: drops_Pa)
"""A small synthetic shear experiment on disk, with its truth (for pipeline/report/CLI tests).

Force: stick-slip sawtooth stress at 1620 Hz (the paper's rate) in volts, with known jumps.
LF: 5 kHz decaying bursts at each jump (accelerometer, 50 kHz sampling).
HF: 40 kHz decaying bursts, Poisson background plus a precursory burst rate in the second
before each jump (piezo, 200 kHz sampling). Written as MiniSEED plus an experiment TOML.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tomli_w
from obspy import Trace, UTCDateTime

T0 = UTCDateTime(2014, 6, 26, 12)
FS_FORCE, FS_LF, FS_HF = 1620.0, 50e3, 200e3
AREA_M2, CAL_N_PER_V, RATE = 0.0225, 200.0, 3.3e-5
NOISE_PA = 5.0


@dataclass
class Truth:
    toml: Path
    jump_s: np.ndarray
    drops_Pa: np.ndarray
    lf_s: np.ndarray
    hf_s: np.ndarray
    hf_background_per_s: float
    hf_precursor_per_s: float
    files: list[Path]


def _bursts(n: int, fs: float, onsets_s: np.ndarray, amps: np.ndarray, *, f_Hz: float,
            tau_s: float, noise_V: float, rng: np.random.Generator) -> np.ndarray:
    x = rng.normal(0, noise_V, n)
    m = int(8 * tau_s * fs)
    t = np.arange(m) / fs
    wave = np.sin(2 * np.pi * f_Hz * t) * np.exp(-t / tau_s)
    for t0, a in zip(onsets_s, amps, strict=True):
        k = round(float(t0) * fs)
        seg = min(m, n - k)
        if seg > 0:
            x[k : k + seg] += a * wave[:seg]
    return x.astype(np.float32)


def make_experiment(folder: Path, rng: np.random.Generator, *, duration_s: float = 40.0,
                    calibrated: bool = True, with_force: bool = True) -> Truth:
    folder.mkdir(parents=True, exist_ok=True)
    n = int(duration_s * FS_FORCE)
    t = np.arange(n) / FS_FORCE
    jump_s = np.cumsum(rng.uniform(2.5, 3.5, int(duration_s / 2.5)))
    jump_s = jump_s[(jump_s > 2.0) & (jump_s < duration_s - 2.0)]
    drops = rng.uniform(200, 500, jump_s.size)
    idx = np.searchsorted(jump_s, t, side="right")
    # continuous sawtooth: load at 150 Pa/s, drop by drops[i] at jump i, reload
    level = 30e3 + np.r_[0.0, np.cumsum(150.0 * np.diff(np.r_[0.0, jump_s]) - drops)][idx]
    stress = level + 150.0 * (t - np.r_[0.0, jump_s][idx]) + rng.normal(0, NOISE_PA, n)
    volts = stress * AREA_M2 / CAL_N_PER_V
    channels = []
    files = []
    if with_force:
        tr = Trace(volts, header={"sampling_rate": FS_FORCE, "starttime": T0, "network": "XX",
                                  "station": "FRC", "channel": "BNX"})
        f = folder / "force.mseed"
        tr.write(str(f), format="MSEED", encoding="FLOAT64")
        ch = {"file": f.name, "role": "force"}
        if calibrated:
            ch["calibration_N_per_V"] = CAL_N_PER_V
        channels.append(ch)
        files.append(f)
    lf_s = jump_s + rng.uniform(0, 2e-3, jump_s.size)
    n_lf = int(duration_s * FS_LF)
    lf = _bursts(n_lf, FS_LF, lf_s, rng.uniform(0.05, 0.2, lf_s.size), f_Hz=5e3, tau_s=1e-3,
                 noise_V=1e-3, rng=rng)
    bg, pre = 2.0, 8.0  # HF hits per second: background, and extra in the 1 s before a jump
    hf_s = np.r_[rng.uniform(0.05, duration_s - 0.05, rng.poisson(bg * duration_s)),
                 np.concatenate([rng.uniform(j - 1.0, j, rng.poisson(pre)) for j in jump_s])]
    hf_s = np.sort(hf_s)
    hf_s = hf_s[np.r_[True, np.diff(hf_s) > 5e-3]]  # 5 ms apart: one hit per burst
    n_hf = int(duration_s * FS_HF)
    hf = _bursts(n_hf, FS_HF, hf_s, 0.02 * (1 + rng.pareto(1.5, hf_s.size)), f_Hz=40e3,
                 tau_s=2e-4, noise_V=1e-3, rng=rng)
    for name, x, fs, role, cha in (("accelerometer", lf, FS_LF, "lf", "HNZ"),
                                   ("piezo", hf, FS_HF, "hf", "HHZ")):
        tr = Trace(x, header={"sampling_rate": fs, "starttime": T0, "network": "XX",
                              "station": role.upper(), "channel": cha})
        f = folder / f"{name}.mseed"
        tr.write(str(f), format="MSEED", encoding="FLOAT32")
        channels.append({"file": f.name, "role": role})
        files.append(f)
    doc = {"experiment": {"name": "synthetic-stick-slip", "normal_stress_Pa": 45e3,
                          "displacement_rate_m_per_s": RATE, "shear_area_m2": AREA_M2},
           "channels": channels}
    toml = folder / "experiment.toml"
    toml.write_text(tomli_w.dumps(doc), encoding="utf-8")
    return Truth(toml, jump_s, drops, lf_s, hf_s, bg, pre, [toml, *files])
