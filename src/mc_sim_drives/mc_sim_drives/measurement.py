"""Current-sensor / ADC model: what a drive's current measurement adds to the true current.

A pure, seeded, sequential model (no ROS, no wall clock). Signal chain, per input sample
``x_k`` at the input rate ``f_in`` (``dt_in = 1 / f_in``):

1. **Sensor bandwidth / anti-alias filter** (optional, ``cutoff_hz > 0``): first-order
   low-pass ``T y' + y = x`` with ``T = 1 / (2 pi cutoff_hz)``, discretised exactly for a
   piecewise-linear... no: for a piecewise-constant input (step invariant)::

       a = exp(-dt_in / T);   y_k = a y_{k-1} + (1 - a) x_k,   y_{-1} = x_0

   (the filter starts settled on the first input, as a sensor switched on long before).
2. **Sample and hold** (optional, ``sample_rate`` = ``f_in / d`` with a whole ``d >= 1``):
   the ADC converts every ``d``-th input sample (k = 0, d, 2d, ...); in between, the
   output holds the last conversion (zero-order hold). :meth:`CurrentSensor.decimate`
   returns only the conversions.
3. **Additive Gaussian noise** (``noise_rms`` A rms), drawn once per conversion.
4. **Clipping** to the converter range ``[-full_scale, full_scale - lsb]`` (``full_scale``
   0: no clipping) and **quantisation** to ``lsb`` (mid-tread, ``lsb * round(v / lsb)``,
   round half to even; ``lsb`` 0: none).

Noise is drawn from ``numpy.random.Generator(PCG64(seed))``: one standard-normal number
per conversion, in conversion order, so that :meth:`CurrentSensor.measure` (one sample
per call, as a ROS node applies it per message) and :meth:`CurrentSensor.measure_array`
(offline, whole arrays) return bit-identical results for the same seed and input, also
when an array is fed in several chunks. **Seeds of several channels**: channel ``c``
(0-based index in :data:`CHANNELS`, or in the caller's own channel list) of a run with
seed ``s`` uses ``seed = s + c`` (see :func:`channel_seed`), so channels are independent
and a single run seed reproduces all of them.

**Noise-free mode**: :data:`NOISE_FREE` (all effects off) returns the input unchanged,
bit for bit.

Default values ([PROP], justification per field and in ``config/sensors.yaml``): a
closed-loop Hall-effect current transducer (LEM LA/LF type: bandwidth > 100 kHz; the
measured bandwidth is set by the drive's analogue anti-alias RC filter, typically a
few hundred Hz in front of a 1 kHz current sampling of a monitoring input), feeding a
12-bit ADC whose range is about twice the drive's peak current.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Mapping

import numpy as np

from mc_sim_core.errors import ConfigError
from mc_sim_core.jit import kernel
from mc_sim_core.params import from_mapping, param

# Channels with a sensor model, in seed order (channel c uses seed + c).
CHANNELS: tuple[str, ...] = ("spindle.I_A", "feed_x.I_MF")
#: The five-axis machine's measured channels (paper C): the feed motors' torques (an ideal
#: current loop: torque = K_T times the measured current, so the current sensor's chain in
#: N·m) and the screw axes' motor encoders (quantisation only: ``lsb`` in rad)
FIVE_AXIS_CHANNELS: tuple[str, ...] = ("feed_x.tau", "feed_y.tau_1", "feed_y.tau_2", "feed_z.tau_1", "feed_z.tau_2",
                                       "feed_b.tau", "feed_c.tau", "feed_x.theta_m", "feed_y.theta_m1",
                                       "feed_y.theta_m2", "feed_z.theta_m1", "feed_z.theta_m2")
#: Every channel that can carry a sensor model, in seed order (the MC5's two first; new
#: channels are appended, so that the seeds of the others stay).
SEED_ORDER: tuple[str, ...] = (*CHANNELS, "feed_y.I_MF", "feed_z.I_MF", "spindle.I_S", *FIVE_AXIS_CHANNELS)


@dataclass(frozen=True)
class CurrentSensorParams:
    """One current channel: sensor bandwidth, noise, ADC range and resolution, sampling.

    Every effect is off at 0, so ``CurrentSensorParams()`` is the noise-free sensor.
    """

    cutoff_hz: float = param("Hz", "first-order low-pass cutoff (sensor bandwidth / anti-alias filter); 0: off",
                             ge=0, le=1e6, default=0.0)
    noise_rms: float = param("A", "additive white Gaussian noise, rms, per conversion; 0: off", ge=0, le=1e4,
                             default=0.0)
    lsb: float = param("A", "ADC quantisation step (e.g. 2 full_scale / 2^12 for a 12-bit ADC); 0: off",
                       ge=0, le=1e4, default=0.0)
    full_scale: float = param("A", "ADC range: output clipped to [-full_scale, full_scale - lsb]; 0: no clipping",
                              ge=0, le=1e5, default=0.0)
    sample_rate: float = param("Hz", "ADC sampling rate (sample and hold); must divide the input rate; "
                               "0: every input sample", ge=0, le=1e7, default=0.0)

    def check(self, source: str, prefix: str) -> None:
        """Cross-field checks (called by ``from_mapping``)."""
        key = f"{prefix}.full_scale" if prefix else "full_scale"
        if self.full_scale > 0 and self.lsb >= self.full_scale:
            raise ConfigError(source, key, f"{self.full_scale!r} A must exceed the step lsb = {self.lsb!r} A "
                              "(allowed: (lsb, 1e5], or 0 for no clipping)")

    @property
    def is_noise_free(self) -> bool:
        """True if every effect is off (the output equals the input)."""
        return all(getattr(self, f.name) == 0 for f in fields(self))

    @classmethod
    def adc(cls, bits: int, full_scale: float, **kw: float) -> "CurrentSensorParams":
        """A sensor with a ``bits``-bit bipolar ADC over ``±full_scale`` A (lsb = 2 FS / 2^bits)."""
        return cls(lsb=2.0 * full_scale / 2**bits, full_scale=full_scale, **kw)


NOISE_FREE = CurrentSensorParams()

# [PROP] defaults, see config/sensors.yaml for the derivation.
SPINDLE_I_A_DEFAULT = CurrentSensorParams(cutoff_hz=300.0, noise_rms=0.10, lsb=200.0 / 4096, full_scale=100.0,
                                          sample_rate=1000.0)
FEED_I_MF_DEFAULT = CurrentSensorParams(cutoff_hz=300.0, noise_rms=0.02, lsb=50.0 / 4096, full_scale=25.0,
                                        sample_rate=1000.0)
DEFAULTS: dict[str, CurrentSensorParams] = {"spindle.I_A": SPINDLE_I_A_DEFAULT, "feed_x.I_MF": FEED_I_MF_DEFAULT}


def make_sensor(params: CurrentSensorParams, input_rate: float, run_seed: int, channel: str, *,
                source: str = "sensor", key: str = "") -> "CurrentSensor | None":
    """The sensor of ``channel`` of a run (seed :func:`channel_seed`), or None if noise-free
    (then the measured value is the true one, bit for bit)."""
    if params.is_noise_free:
        return None
    return CurrentSensor(params, input_rate, channel_seed(run_seed, channel), source=source, key=key or channel)


def channel_seed(run_seed: int, channel: int | str) -> int:
    """Seed of channel ``channel`` (index, or a name in :data:`CHANNELS`) of a run: ``run_seed + index``."""
    idx = SEED_ORDER.index(channel) if isinstance(channel, str) else int(channel)
    return int(run_seed) + idx


@kernel
def _measure_block(x, noise, out, state, a, decim, lsb, lo, hi, use_lp, use_q, use_clip):  # pragma: no cover
    """Apply the chain to ``x`` (n,), writing ``out`` (n,); ``noise`` holds one number per
    conversion in this block, in order. ``state``: [y_lp, held, k (input counter), started,
    noise index]. Returns the number of noise values used."""
    y = state[0]
    held = state[1]
    k = int(state[2])
    started = state[3] != 0.0
    j = 0
    for i in range(x.shape[0]):
        v = x[i]
        if use_lp:
            if not started:
                y = v
            else:
                y = a * y + (1.0 - a) * v
            v = y
        started = True
        if k % decim == 0:
            v = v + noise[j]
            j += 1
            if use_clip:
                if v < lo:
                    v = lo
                elif v > hi:
                    v = hi
            if use_q:
                v = lsb * np.rint(v / lsb)
            held = v
        out[i] = held
        k += 1
    state[0] = y
    state[1] = held
    state[2] = float(k)
    state[3] = 1.0 if started else 0.0
    return j


class CurrentSensor:
    """A sequential current measurement with explicit state.

    Args:
        params: sensor parameters (``NOISE_FREE`` for none).
        input_rate: rate of the samples fed in, Hz (1 / the engine's recording period).
        seed: noise seed (channel ``c`` of a run: :func:`channel_seed`).

    Raises:
        ConfigError: ``sample_rate`` does not divide ``input_rate``, or the filter
            cutoff is not below the input Nyquist frequency.
    """

    def __init__(self, params: CurrentSensorParams, input_rate: float, seed: int = 0, *,
                 source: str = "sensor", key: str = "") -> None:
        if not (input_rate > 0 and math.isfinite(input_rate)):
            raise ConfigError(source, key or "input_rate", f"input rate must be a positive number of Hz, got {input_rate!r}")
        self.params = params
        self.input_rate = float(input_rate)
        self.seed = int(seed)
        sr = params.sample_rate
        if sr == 0:
            self.decim = 1
        else:
            ratio = input_rate / sr
            d = int(round(ratio))
            if d < 1 or abs(ratio - d) > 1e-9 * ratio:
                k = f"{key}.sample_rate" if key else "sample_rate"
                raise ConfigError(source, k, f"{sr:g} Hz must divide the input rate {input_rate:g} Hz "
                                  f"(input rate / n for a whole n >= 1)")
            self.decim = d
        if params.cutoff_hz > 0 and not params.cutoff_hz < input_rate / 2:
            k = f"{key}.cutoff_hz" if key else "cutoff_hz"
            raise ConfigError(source, k, f"{params.cutoff_hz:g} Hz must be below the input Nyquist frequency "
                              f"{input_rate / 2:g} Hz (allowed: [0, {input_rate / 2:g}))")
        self._a = math.exp(-2.0 * math.pi * params.cutoff_hz / input_rate) if params.cutoff_hz > 0 else 0.0
        full = params.full_scale
        self._lo = -full
        self._hi = full - params.lsb
        self.reset()

    @property
    def output_rate(self) -> float:
        """Rate of the conversions, Hz."""
        return self.input_rate / self.decim

    def reset(self) -> None:
        """Back to the initial state (filter unstarted, noise stream from the seed's start)."""
        self._rng = np.random.Generator(np.random.PCG64(self.seed))
        self._state = np.zeros(5)
        self._one_in = np.zeros(1)
        self._one_out = np.zeros(1)

    def _noise(self, n_in: int) -> np.ndarray:
        """Noise for the conversions among the next ``n_in`` inputs."""
        k = int(self._state[2])
        first = (-k) % self.decim
        m = 0 if first >= n_in else (n_in - 1 - first) // self.decim + 1
        if self.params.noise_rms == 0 or m == 0:
            return np.zeros(m)
        return self._rng.standard_normal(m) * self.params.noise_rms

    def _run(self, x: np.ndarray, out: np.ndarray) -> None:
        p = self.params
        _measure_block(x, self._noise(x.shape[0]), out, self._state, self._a, self.decim, p.lsb, self._lo, self._hi,
                       p.cutoff_hz > 0, p.lsb > 0, p.full_scale > 0)

    def measure(self, x: float) -> float:
        """Measure one input sample (the next one at the input rate); returns the held ADC output."""
        self._one_in[0] = x
        self._run(self._one_in, self._one_out)
        return float(self._one_out[0])

    def measure_array(self, x: np.ndarray) -> np.ndarray:
        """Measure consecutive input samples; identical to calling :meth:`measure` on each."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        if x.ndim != 1:
            raise ValueError(f"expected a 1-D array of samples, got shape {x.shape}")
        out = np.empty_like(x)
        self._run(x, out)
        return out

    def conversion_mask(self, n: int, k0: int = 0) -> np.ndarray:
        """Boolean mask of the input samples ``k0 .. k0+n-1`` at which the ADC converts."""
        return (np.arange(k0, k0 + n) % self.decim) == 0

    def decimate(self, y: np.ndarray, k0: int = 0) -> np.ndarray:
        """Only the conversions of a held output ``y`` whose first sample is input ``k0``."""
        return np.asarray(y)[self.conversion_mask(len(y), k0)]


def load_sensors(data: Any, source: str, prefix: str = "channels") -> dict[str, CurrentSensorParams]:
    """Sensor parameters per channel from a mapping ``{channel: {param: value}}``.

    A channel value ``noise-free`` (or ``null``) means all effects off; a missing key takes
    the noise-free default 0 of that effect. Unknown channels are refused.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(source, prefix, f"expected a mapping of channel -> sensor parameters, got {type(data).__name__}")
    out: dict[str, CurrentSensorParams] = {}
    for ch, spec in data.items():
        key = f"{prefix}.{ch}"
        if ch not in SEED_ORDER:
            raise ConfigError(source, key, f"unknown channel; allowed: {', '.join(SEED_ORDER)}")
        if spec is None or spec == "noise-free":
            out[ch] = NOISE_FREE
        else:
            out[ch] = from_mapping(CurrentSensorParams, spec, source, key)
    return out
