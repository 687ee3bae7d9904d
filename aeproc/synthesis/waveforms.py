"""Waveform templates for :mod:`aeproc.synthesis.synth`: structure × excitation × sensor.

The physics modules are imported where they are used, so a scene that needs no
structure never imports them.

The chain of one AE event at one sensor, all linear::

    force history F(t)                   models.grain.excitation (half-sine collision or 1/f²
    friction)
      → grain motion u(t)               models.grain.response (impulse response of the structure)
      → sensor band                     causal Butterworth (order ``filter_order``)
      → volts                           × coupling × sensitivity × preamp gain
      → sampled at the sensor rate

The chain is linear and time-invariant, so two levels of reuse are available:

- the structure's response to a unit force sample (:attr:`SensorChain.kernels`) is
  computed once per structure × excitation direction × sensor; convolving a force with
  it is exactly what ``models.grain.response.respond`` returns for that force (both treat the
  force as linear between samples), so this reuse costs nothing in accuracy;
- a *template* — the clean waveform of the reference excitation of a reference-energy
  event at distance r0 — is computed once and scaled by each event's amplitude
  (``templates = "shared"``; friction events draw one of a bank of realisations).
  ``templates = "per_event"`` instead builds each event's own force (collision speed
  from its energy, a fresh friction realisation) and convolves it with the kernels. What
  sharing costs in accuracy is measured in ``benchmarks/bench_synth.py``.

Everything is computed at an internal rate ``fs_model = k · fs`` (k a whole number,
``fs_model ≥ MODEL_RATE_HZ``) so that the collision pulse and the structure's modes are
resolved and modes above the sensor's Nyquist frequency are removed by its band (as the
sensor's own roll-off and anti-alias filter do) before the record is decimated by k.
The band filter is causal, so a template starts at its event's onset sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from aeproc.core.budget import check_budget

if TYPE_CHECKING:  # pragma: no cover
    from aeproc.synthesis.scene import Scene, SensorSpec

#: Structures the synthesis can build (index = child stream of the friction bank).
STRUCTURE_NAMES = ("tetrahedron", "force_chain")

#: Internal sampling rate floor (Hz) at which excitations and responses are computed.
MODEL_RATE_HZ = 2e6


@dataclass(frozen=True)
class Template:
    """Clean waveforms (V) of a reference event: ``waveforms[variant, sample]`` at ``fs``."""

    structure: str
    excitation: str
    sensor: str
    fs: float
    waveforms: np.ndarray

    @property
    def n_samples(self) -> int:
        """Length of each variant in samples."""
        return self.waveforms.shape[1]


def oversampling(fs: float) -> int:
    """Whole-number factor k with ``k · fs ≥ MODEL_RATE_HZ``."""
    return max(1, math.ceil(MODEL_RATE_HZ / fs - 1e-9))


def band_sos(band_Hz: tuple[float, float] | None, *, fs: float, order: int) -> np.ndarray | None:
    """Second-order sections of the causal Butterworth band (low-pass when ``lo = 0``)."""
    from scipy.signal import butter

    if band_Hz is None:
        return None
    lo, hi = band_Hz
    hi = min(hi, 0.499 * fs)
    if lo <= 0:
        return butter(order, hi, btype="lowpass", fs=fs, output="sos")
    return butter(order, [lo, hi], btype="bandpass", fs=fs, output="sos")


def build_structure(name: str, scene: Scene) -> Any:
    """The grain structure ``name`` ("tetrahedron" or "force_chain") of the scene."""
    from models.grain import structures

    sigma = scene.load.normal_stress_Pa
    mat = _material(scene)
    kw = {"radius_m": scene.structures.grain_radius_m(scene.material), "material": mat}
    if name == "tetrahedron":
        return structures.paper_tetrahedron(sigma, **kw)
    return structures.paper_force_chain(sigma, **kw)


def _material(scene: Scene) -> Any:
    from models.grain import contact

    m = scene.material
    return contact.Material(E_Pa=m.E_Pa, nu=m.nu, density_kg_m3=m.density_kg_m3)


def force_direction(structure: Any, kind: str) -> tuple[int, np.ndarray]:
    """Particle and unit direction of the force of an excitation ``kind``.

    The force acts on the first free particle at its first contact: along the contact
    normal for a collision (grains collide along their line of centres), along the
    shear direction x projected onto the contact plane for friction (tangential slip).
    """
    p = int(structure.free_particles[0])
    c = int(np.flatnonzero((structure.contacts == p).any(axis=1))[0])
    n = np.asarray(structure.normals[c], dtype=float)
    if kind == "collision":
        return p, n / np.linalg.norm(n)
    for axis in (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])):
        t = axis - (axis @ n) * n
        if np.linalg.norm(t) > 1e-9:
            return p, t / np.linalg.norm(t)
    raise AssertionError("a unit normal is parallel to both x and y")  # pragma: no cover


def io_dofs(structure: Any, kind: str) -> tuple[list[tuple[int, float]], int]:
    """Weighted input DOFs ``[(dof, weight)]`` of the force, and the output DOF.

    The sensor sees the z motion (normal to the shear plane, towards the sensor) of the
    last free particle (in a tetrahedron the same particle that is excited).
    """
    p, d = force_direction(structure, kind)
    inputs = [(structure.dof(p, a), float(d[a])) for a in range(3) if abs(d[a]) > 1e-12]
    out = structure.dof(int(structure.free_particles[-1]), 2)
    return inputs, out


def collision_force(scene: Scene, *, speed_m_s: float, fs: float) -> np.ndarray:
    """Half-sine collision force (N) of two grains of the scene at ``speed_m_s``.

    Hertz contact time from ``models.grain.contact.collision`` (textbook convention); the
    half-sine carries the collision's impulse 2 m* v.
    """
    from models.grain import contact, excitation

    c = contact.collision(radius_m=scene.structures.grain_radius_m(scene.material),
                          material=_material(scene),
                          speed_m_s=speed_m_s)
    return excitation.half_sine(duration_s=c.duration_s, fs=fs, impulse_Ns=c.impulse_Ns)


def friction_forces(scene: Scene, *, rms_force_N: float, fs: float, n: int,
                    rng: np.random.Generator) -> list[np.ndarray]:
    """``n`` independent 1/f² friction force histories (N) of the scene's excitation."""
    from models.grain import excitation

    ex = scene.excitation
    window = None if ex.friction_window == "none" else ex.friction_window
    band = (ex.friction_band_Hz[0], min(ex.friction_band_Hz[1], fs / 2))
    return [
        excitation.friction_force(duration_s=ex.friction_duration_s, fs=fs,
                                  rms_force_N=rms_force_N, band_Hz=band, window=window,
                                  rng=rng)
        for _ in range(n)
    ]


def friction_force_rows(scene: Scene, *, rms_force_N: np.ndarray, fs: float,
                        rng: np.random.Generator) -> np.ndarray:
    """One 1/f² friction force history per entry of ``rms_force_N`` (N), as rows.

    Row ``i`` equals, bit for bit, the ``i``-th of as many consecutive
    ``models.grain.excitation.friction_force`` calls with the same ``rng`` (the same
    draws, in the same order; one batched inverse FFT instead of one call per event).
    """
    from models.grain import excitation

    ex = scene.excitation
    window = None if ex.friction_window == "none" else ex.friction_window
    band = (ex.friction_band_Hz[0], min(ex.friction_band_Hz[1], fs / 2))
    rms = np.asarray(rms_force_N, dtype=float)
    if rms.size == 0:
        return np.zeros((0, round(ex.friction_duration_s * fs)))
    # one call checks the arguments exactly as every event's own call would
    excitation.friction_force(duration_s=ex.friction_duration_s, fs=fs,
                              rms_force_N=float(rms.min()), band_Hz=band, window=window,
                              rng=np.random.default_rng(0))
    n = round(ex.friction_duration_s * fs)
    freqs = np.fft.rfftfreq(n, d=1.0 / fs)
    inband = (freqs >= band[0]) & (freqs <= band[1])
    amp = np.zeros(freqs.size)
    amp[inband] = 1.0 / freqs[inband]
    z = rng.standard_normal((rms.size, 2, freqs.size))  # per event: real parts, then imaginary
    coef = amp * (z[:, 0] + 1j * z[:, 1])
    if n % 2 == 0:
        coef[:, -1] = coef[:, -1].real
    x = np.fft.irfft(coef, n=n, axis=-1)
    x *= rms[:, None] / np.sqrt(np.mean(x**2, axis=1, keepdims=True))
    if window == "hamming":
        x *= np.hamming(n)
    return x


#: Complex FFT bins a batch of :meth:`SensorChain.shared_rows` holds at once (bounds memory).
_BATCH_BINS = 1 << 21

#: Rows a batch of FFTs holds at most: a batch stays in the cache (64 rows of the sample's
#: piezo took 0.75× the time of 850, ``benchmarks/bench_synth.py``; the same bits).
_BATCH_ROWS = 64

#: ``convolution = "auto"`` takes the direct sums when their multiply-adds are at most this
#: many times ``nfft log2 nfft`` (a direct multiply-add cost ~0.3 of that unit of the two
#: FFTs on the benchmark machine, measured on the sample scene's batches).
_AUTO_DIRECT_PER_FFT = 7.0


def _fft_len(n: int) -> int:
    """``scipy.signal.fftconvolve``'s FFT length for a full convolution of ``n`` samples."""
    from scipy import fft

    return fft.next_fast_len(n, True)


#: Bytes per template sample at least held at once (four float64 arrays).
_TEMPLATE_BYTES_PER_SAMPLE = 32


class SensorChain:
    """Structure response → band → volts → decimation for one sensor and structure."""

    def __init__(self, structure: Any, sensor: SensorSpec, scene: Scene, kind: str, *,
                 cache: dict | None = None) -> None:
        self.sensor = sensor
        self.k = oversampling(sensor.fs_Hz)
        self.fs_model = self.k * sensor.fs_Hz
        syn = scene.synthesis
        self.n_model = math.ceil(syn.max_template_s * self.fs_model)
        # a lower bound: the force, its response and the two impulse kernels, float64
        check_budget("synthesis.max_template_s", syn.max_template_s,
                     _TEMPLATE_BYTES_PER_SAMPLE * self.n_model,
                     what=f"template buffers at the model rate {self.fs_model:g} Hz")
        self.sos = band_sos(sensor.band_Hz, fs=self.fs_model, order=syn.filter_order)
        self.scale = sensor.coupling * sensor.sensitivity * sensor.gain
        self.tol = syn.template_tol
        self.structure = structure
        self.inputs, self.output_dof = io_dofs(structure, kind)
        self._cache = {} if cache is None else cache

    def _respond(self, force_N: np.ndarray, dof: int) -> np.ndarray:
        """Motion at the output DOF for ``force_N`` (length ``n_model``) at input ``dof``."""
        from models.grain import response

        return np.asarray(response.respond(
            self.structure, force_N, fs=self.fs_model, input_dof=dof,
            output_dof=self.output_dof, quantity=self.sensor.quantity,
        ))[: self.n_model]

    def _dof_kernels(self, dof: int) -> tuple[np.ndarray, np.ndarray]:
        key = ("kernels", id(self.structure), self.fs_model, self.n_model, dof,
               self.output_dof, self.sensor.quantity)
        if key not in self._cache:
            e = np.zeros(self.n_model)
            e[0] = 1.0
            g0 = self._respond(e, dof)
            e[0], e[1] = 0.0, 1.0
            self._cache[key] = (g0, self._respond(e, dof))
        return self._cache[key]

    @property
    def kernels(self) -> tuple[np.ndarray, np.ndarray]:
        """Responses to a unit force sample at index 0 and at index 1 along the direction.

        ``models.grain.response.respond`` is exact for a force linear between samples, so the
        response to any sampled force ``f`` is ``f[0] g0 + Σ_{k≥1} f[k] g1[n − k + 1]``:
        a convolution with a reused kernel, as exact as a fresh ``respond`` call. The
        per-DOF kernels are computed once (shared by collision and friction through
        ``cache``).
        """
        parts = [(w, self._dof_kernels(dof)) for dof, w in self.inputs]
        return (sum(w * g[0] for w, g in parts), sum(w * g[1] for w, g in parts))

    @property
    def band_kernels(self) -> tuple[np.ndarray, np.ndarray]:
        """:attr:`kernels` through the sensor band, in volts per N (computed once).

        The band filter is linear, causal and starts at rest, so filtering the kernels
        once equals filtering every convolved response (to round-off).
        """
        if not hasattr(self, "_band_kernels"):
            g = np.stack([self._band(g) * self.scale for g in self.kernels])
            # drop the tail below template_tol / 100 (no taper: a kernel that has not decayed
            # keeps its full length, as a fresh response would)
            g = trim(g, tol=1e-2 * self.tol, taper=False)
            self._band_kernels = (g[0], g[1])
        return self._band_kernels

    def shared(self, force_N: np.ndarray) -> np.ndarray:
        """Volts at the sensor rate for ``force_N``, by convolution with the reused kernels."""
        from scipy.signal import fftconvolve

        g0, g1 = self.band_kernels
        f = np.asarray(force_N, dtype=float)[: self.n_model]
        volts = np.zeros(self.n_model)
        volts[: g0.size] = f[0] * g0
        if f.size > 1:
            y = fftconvolve(f[1:], g1)[: self.n_model]
            volts[: y.size] += y
        return volts[:: self.k]

    def shared_rows(self, forces_N: np.ndarray, *, convolution: str = "fft",
                    workers: int = 1) -> np.ndarray:
        """:meth:`shared` of every row of ``forces_N`` (forces of one length), as rows.

        Only the samples the convolution can reach are returned: the columns beyond
        ``out.shape[1]`` of :meth:`shared`'s output are zeros. ``convolution``:

        - ``"fft"``: :meth:`shared`'s own algorithm, bit for bit — the kernel's spectrum
          computed once per FFT length, the rows' FFTs as one batch (the same pocketfft
          transforms as ``scipy.signal.fftconvolve`` row by row) on ``workers`` threads;
        - ``"direct"``: the sums ``Σ_j f[j] g[m k − j]`` at the kept samples only
          (compiled, :mod:`aeproc.synthesis._conv_kernels`): no FFT round-off, which
          ``"fft"`` spreads over every sample at ~1e-16 of the waveform's peak; it skips
          the ``k − 1`` samples of ``k`` that the decimation drops;
        - ``"auto"`` (the scene's default): per batch, the direct sums when their
          multiply-adds are at most :data:`_AUTO_DIRECT_PER_FFT` × ``nfft log2 nfft``, else
          the FFTs (on the sample scene every batch takes the direct sums).
        """
        g0, g1 = self.band_kernels
        f = np.asarray(forces_N, dtype=float)[:, : self.n_model]
        m, size = f.shape
        conv = size - 1 + g1.size - 1 if size > 1 else 0
        support = min(self.n_model, max(g0.size, conv))
        k = self.k
        # only the samples kept by the decimation: the same sums as shared()'s, at those samples
        volts = np.zeros((m, len(range(0, support, k))))
        volts[:, : len(range(0, g0.size, k))] = f[:, :1] * g0[::k]
        if size > 1:
            reach = min(conv, self.n_model)
            n_out = len(range(0, reach, k))
            nfft = _fft_len(conv)
            if convolution == "auto":  # multiply-adds of the direct sums vs the two FFTs
                direct = (size - 1) * n_out <= _AUTO_DIRECT_PER_FFT * nfft * math.log2(nfft)
                convolution = "direct" if direct else "fft"
            if convolution == "direct":
                volts[:, :n_out] += self._direct(f[:, 1:], n_out)
            else:
                volts[:, :n_out] += self._fft(f[:, 1:], nfft, reach, workers)
        return volts

    def _direct(self, f1: np.ndarray, n_out: int) -> np.ndarray:
        from aeproc.synthesis import _conv_kernels

        tables = self.__dict__.setdefault("_phase_tables", {})
        if n_out not in tables:
            tables[n_out] = _conv_kernels.phases(self.band_kernels[1], self.k, n_out)
        return _conv_kernels.decimated(np.ascontiguousarray(f1), tables[n_out], self.k, n_out)

    def _fft(self, f1: np.ndarray, nfft: int, reach: int, workers: int) -> np.ndarray:
        from scipy import fft

        specs = self.__dict__.setdefault("_kernel_ffts", {})
        if nfft not in specs:
            specs[nfft] = fft.rfft(self.band_kernels[1], nfft)
        spec = specs[nfft]
        step = max(1, min(_BATCH_ROWS, _BATCH_BINS // spec.size))
        out = np.empty((f1.shape[0], len(range(0, reach, self.k))))
        for i in range(0, f1.shape[0], step):
            spec_f = fft.rfft(f1[i:i + step], nfft, axis=-1, workers=workers)
            spec_f *= spec  # in place: the same products as ``rfft(...) * spec``
            out[i:i + step] = fft.irfft(spec_f, nfft, axis=-1, workers=workers,
                                        overwrite_x=True)[:, :reach:self.k]
        return out

    @property
    def n_out(self) -> int:
        """Samples of :meth:`shared`'s output (``n_model`` decimated by ``k``)."""
        return len(range(0, self.n_model, self.k))

    def exact(self, force_N: np.ndarray) -> np.ndarray:
        """Volts at the sensor rate for ``force_N`` by a fresh ``respond`` computation.

        The reference that :meth:`shared` is measured against (equal to round-off).
        """
        f = np.zeros(self.n_model)
        f[: min(force_N.size, self.n_model)] = force_N[: self.n_model]
        return self._to_volts(sum(w * self._respond(f, dof) for dof, w in self.inputs))

    def _band(self, motion: np.ndarray) -> np.ndarray:
        from scipy.signal import sosfilt

        return sosfilt(self.sos, motion) if self.sos is not None else np.asarray(motion)

    def _to_volts(self, motion: np.ndarray) -> np.ndarray:
        return self.scale * self._band(motion)[:: self.k]


def trim(waveforms: np.ndarray, *, tol: float, taper: bool = True) -> np.ndarray:
    """Cut the common tail where every variant stays below ``tol`` × its peak.

    A waveform that has not decayed to ``tol`` within its length (``max_template_s``)
    gets a half-cosine taper over its last 10 % instead of a step at the cut (unless
    ``taper`` is False).
    """
    w = np.atleast_2d(waveforms)
    peak = np.max(np.abs(w), axis=1, keepdims=True)
    above = np.abs(w) > tol * np.where(peak > 0, peak, np.inf)
    cols = np.flatnonzero(above.any(axis=0))
    n = int(cols[-1]) + 1 if cols.size else 1
    out = np.array(w[:, :n], dtype=float)
    if taper and n == w.shape[1] and n >= 10:
        m = n // 10
        out[:, n - m:] *= 0.5 * (1.0 + np.cos(np.pi * np.arange(1, m + 1) / m))
    return out


def trim_rows(waveforms: np.ndarray, *, tol: float, n_full: int) -> list[np.ndarray]:
    """:func:`trim` of each row on its own (bit for bit), as a list of arrays.

    ``n_full`` is the length the rows stand for (columns beyond ``waveforms.shape[1]`` are
    zeros): a row whose cut falls there is tapered as :func:`trim` tapers it. The rows are
    views of one copy of ``waveforms`` (no copy per row).
    """
    w = np.array(waveforms, dtype=float)
    if w.shape[0] == 0:
        return []
    a = np.abs(w)
    peak = np.max(a, axis=1, keepdims=True)
    above = a > tol * np.where(peak > 0, peak, np.inf)
    last = w.shape[1] - np.argmax(above[:, ::-1], axis=1)
    lengths = np.where(above.any(axis=1), last, 1)
    out = []
    for row, n in zip(w, lengths.tolist(), strict=True):
        r = row[:n]
        if n == n_full and n >= 10:
            m = n // 10
            r[n - m:] *= 0.5 * (1.0 + np.cos(np.pi * np.arange(1, m + 1) / m))
        out.append(r)
    return out
