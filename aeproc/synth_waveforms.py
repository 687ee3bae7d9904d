"""Waveform templates for :mod:`aeproc.synth`: structure × excitation × sensor.

The physics modules are imported where they are used, so a scene that needs no
structure never imports them.

The chain of one AE event at one sensor, all linear::

    force history F(t)                   models.excitation (half-sine collision or 1/f² friction)
      → grain motion u(t)               models.response (impulse response of the structure)
      → sensor band                     causal Butterworth (order ``filter_order``)
      → volts                           × coupling × sensitivity × preamp gain
      → sampled at the sensor rate

Because the chain is linear, a *template* — the response to the reference excitation
of a reference-energy event at distance r0 — is computed once and scaled by each
event's amplitude (``templates = "shared"``; friction draws one of a bank of
realisations). ``templates = "per_event"`` recomputes the chain for every event with
its own collision speed (from its energy) and its own friction realisation; the cost
of sharing is measured in ``benchmarks/bench_synth.py``.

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

if TYPE_CHECKING:  # pragma: no cover
    from aeproc.scene import Scene, SensorSpec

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
    from models import structures

    sigma = scene.load.normal_stress_Pa
    mat = _material(scene)
    kw = {"radius_m": scene.structures.grain_radius_m(scene.material), "material": mat}
    if name == "tetrahedron":
        return structures.paper_tetrahedron(sigma, **kw)
    return structures.paper_force_chain(sigma, **kw)


def _material(scene: Scene) -> Any:
    from models import contact

    m = scene.material
    return contact.Material(E_Pa=m.E_Pa, nu=m.nu, density_kg_m3=m.density_kg_m3)


def io_dofs(structure: Any, kind: str) -> tuple[int, int]:
    """Input and output degrees of freedom of an excitation ``kind``.

    The force acts on the first free particle — along z (towards the sensor, normal to
    the shear plane) for a collision, along x (in the shear direction) for friction — and
    the sensor sees the z motion of the last free particle (the same one in a tetrahedron).
    """
    free = structure.free_particles
    inp = structure.dof(free[0], 2 if kind == "collision" else 0)
    out = structure.dof(free[-1], 2)
    return inp, out


def collision_force(scene: Scene, *, speed_m_s: float, fs: float) -> np.ndarray:
    """Half-sine collision force (N) of two grains of the scene at ``speed_m_s``.

    Hertz contact time from ``models.contact.collision`` (textbook convention); the
    half-sine carries the collision's impulse 2 m* v.
    """
    from models import contact, excitation

    c = contact.collision(radius_m=scene.structures.grain_radius_m(scene.material),
                          material=_material(scene),
                          speed_m_s=speed_m_s)
    return excitation.half_sine(duration_s=c.duration_s, fs=fs, impulse_Ns=c.impulse_Ns)


def friction_forces(scene: Scene, *, rms_force_N: float, fs: float, n: int,
                    rng: np.random.Generator) -> list[np.ndarray]:
    """``n`` independent 1/f² friction force histories (N) of the scene's excitation."""
    from models import excitation

    ex = scene.excitation
    window = None if ex.friction_window == "none" else ex.friction_window
    band = (ex.friction_band_Hz[0], min(ex.friction_band_Hz[1], fs / 2))
    return [
        excitation.friction_force(duration_s=ex.friction_duration_s, fs=fs,
                                  rms_force_N=rms_force_N, band_Hz=band, window=window,
                                  rng=rng)
        for _ in range(n)
    ]


class SensorChain:
    """Structure response → band → volts → decimation for one sensor and structure."""

    def __init__(self, structure: Any, sensor: SensorSpec, scene: Scene, kind: str) -> None:
        self.sensor = sensor
        self.k = oversampling(sensor.fs_Hz)
        self.fs_model = self.k * sensor.fs_Hz
        syn = scene.synthesis
        self.n_model = math.ceil(syn.max_template_s * self.fs_model)
        self.sos = band_sos(sensor.band_Hz, fs=self.fs_model, order=syn.filter_order)
        self.scale = sensor.coupling * sensor.sensitivity * sensor.gain
        self.structure = structure
        self.input_dof, self.output_dof = io_dofs(structure, kind)
        self._h: np.ndarray | None = None

    @property
    def impulse(self) -> np.ndarray:
        """Impulse response of the structure at ``fs_model`` (per N·s), computed once."""
        if self._h is None:
            from models import response

            self._h = response.impulse_response(
                self.structure, fs=self.fs_model, n_samples=self.n_model,
                input_dof=self.input_dof, output_dof=self.output_dof,
                quantity=self.sensor.quantity,
            )
        return self._h

    def shared(self, force_N: np.ndarray) -> np.ndarray:
        """Volts at the sensor rate for ``force_N`` by convolution with the impulse response."""
        from scipy.signal import fftconvolve

        motion = fftconvolve(force_N, self.impulse)[: self.n_model] / self.fs_model
        return self._to_volts(motion)

    def exact(self, force_N: np.ndarray) -> np.ndarray:
        """Volts at the sensor rate for ``force_N`` by a fresh response computation."""
        from models import response

        f = np.zeros(self.n_model)
        f[: min(force_N.size, self.n_model)] = force_N[: self.n_model]
        motion = response.respond(
            self.structure, f, fs=self.fs_model, input_dof=self.input_dof,
            output_dof=self.output_dof, quantity=self.sensor.quantity,
        )
        return self._to_volts(np.asarray(motion)[: self.n_model])

    def _to_volts(self, motion: np.ndarray) -> np.ndarray:
        from scipy.signal import sosfilt

        if self.sos is not None:
            motion = sosfilt(self.sos, motion)
        return self.scale * motion[:: self.k]


def trim(waveforms: np.ndarray, *, tol: float) -> np.ndarray:
    """Cut the common tail where every variant stays below ``tol`` × its peak."""
    w = np.atleast_2d(waveforms)
    peak = np.max(np.abs(w), axis=1, keepdims=True)
    above = np.abs(w) > tol * np.where(peak > 0, peak, np.inf)
    cols = np.flatnonzero(above.any(axis=0))
    n = int(cols[-1]) + 1 if cols.size else 1
    return np.ascontiguousarray(w[:, :n])
