"""A data-acquisition model for every plant: D/A on the commands, noise and A/D on the readings, conversion delays.

:class:`DAQPlant` wraps any object with the :class:`marths.blocks.Plant` contract (the LTI plant, the virtual LBCB,
hardware); it copies the inner plant's declarations and has its own reading arrays. Four channel groups, each
configured by a :class:`Channels` (every per-channel value may be a scalar, broadcast to the group):

* ``command`` (the actuator commands, D/A): resolution, saturation, delay;
* ``lvdt``, ``sensors``, ``load_cells`` (A/D): noise, resolution, saturation, delay.

Each step: q -> saturate(quantize(q)) -> delay -> inner.step; then for each reading group
v = inner reading + noise -> y = clip(LSB * floor(v / LSB + 1/2), lo, hi) -> delay -> reading.

Resolution: ``lsb`` (one least significant bit in engineering units), or ``bits`` with ``full_scale`` (a bipolar
converter over +-full_scale: LSB = 2 full_scale / 2^bits, codes -2^(bits-1) .. 2^(bits-1) - 1, so the default limits
are [-full_scale, full_scale - LSB], as :func:`marths.plant.daq.convert` does). Rounding is to the nearest code (mid
tread), so the error is within +-LSB/2 and a slowly varying signal's error has std LSB / sqrt(12). Saturation
``limits`` (lo, hi per channel, or one pair) are independent of the resolution and replace the converter's range;
quantization comes first, so a saturated reading is exactly the limit.

Noise (readings only), added before the A/D, one of:

* ``noise_std``: white Gaussian noise of that standard deviation;
* ``noise_psd``: white noise of power P as Simulink's Band-Limited White Noise block with sample time dt, i.e.
  sigma = sqrt(P / dt) (the vRTHS benchmark: P = 6.25e-14 m^2 s at 4096 Hz gives 1.6e-5 m);
* ``noise_sequence``: a supplied sequence (array, or a .npy / .csv file): shape (n_samples,) is used on every
  channel of the group, (n_samples, n_channels) per channel. Sample 0 goes with the reading at reset, sample k with
  the reading after the k-th step. A sequence shorter than the run is **cycled** (it restarts from sample 0; its
  period is its length); with ``cycle=False`` the step that would need a sample past the end raises
  :class:`~marths.errors.InterlockError` (the loop stops the run and keeps what was recorded).

The Gaussian noise is seeded (``seed``): each group draws from its own stream spawned from the seed, so the same seed
gives the same noise, and switching one group's noise does not change another's; ``reset()`` re-seeds. Noise is
drawn in chunks of 4096 samples into preallocated buffers: ``step`` allocates nothing.

Delays, in whole samples per channel (``delay``): a command reaches the inner plant ``delay`` steps late (zero before
the first command), a reading is ``delay`` samples old (the reading at reset before the first). The vRTHS
benchmark's one-sample force-feedback delay is ``load_cells=Channels(delay=1)``.

``monitors()`` passes the inner plant's through (for the LTI plant: the true displacement and force); ``lti()`` is
the inner plant's (the converters' quantization, noise and delays are not in it). ``reset()`` resets the inner
plant, the delay lines and the noise.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from ..blocks import Preparable
from ..keys import Key, check_options
from ..errors import ConfigError, InterlockError
from .simulink_random import SimulinkStream
from .wrapper import PlantWrapper, require_plant

__all__ = ["Channels", "DAQPlant", "DAQ_KEYS", "DAQ_MODEL", "daq_from_options", "daq_enabled", "GROUPS"]

_CHUNK = 4096
#: the generators of the Gaussian noise (``[daq] noise_source``)
NOISE_SOURCES = ("numpy", "simulink")
#: reading groups: (attribute of the plant, declaration attribute, option prefix, words)
GROUPS = (("lvdt", "actuators", "lvdt", "LVDT channels"), ("sensors", "sensor_channels", "sensor", "sensor channels"),
          ("load_cells", "load_cell_channels", "load_cell", "load-cell channels"))


@dataclass
class Channels:
    """One channel group's converter: resolution, saturation, noise, delay (None / 0: ideal)."""

    lsb: Any = None
    bits: int | None = None
    full_scale: Any = None
    limits: Any = None
    noise_std: Any = None
    noise_psd: Any = None
    noise_sequence: Any = None
    delay: Any = 0
    cycle: bool = True


def _per_channel(value, n: int, name: str, where: str, lo: float | None = None, integer: bool = False,
                 words: str = "channels") -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ConfigError(f"{where}{name} must be a number or a list of numbers") from None
    if arr.size == 1:
        arr = np.full(n, arr[0])
    if arr.size != n:
        raise ConfigError(f"{where}{name} has {arr.size} entries, the plant has {n} {words}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{where}{name} has non-finite entries")
    if lo is not None and np.any(arr < lo):
        raise ConfigError(f"{where}{name} must be >= {lo:g}")
    if integer and np.any(arr != np.round(arr)):
        raise ConfigError(f"{where}{name} must be whole numbers of samples")
    return arr


def _limits(value, n: int, where: str) -> tuple[np.ndarray, np.ndarray]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}limits must be [lo, hi] or one [lo, hi] per channel") from None
    if arr.shape == (2,):
        arr = np.tile(arr, (n, 1))
    if arr.shape != (n, 2):
        raise ConfigError(f"{where}limits has shape {arr.shape}: [lo, hi] or one [lo, hi] for each of {n} channels")
    if np.any(np.isnan(arr)) or np.any(arr[:, 0] >= arr[:, 1]):
        raise ConfigError(f"{where}limits must have lo < hi")
    return arr[:, 0].copy(), arr[:, 1].copy()


def _sequence(value, n: int, where: str) -> np.ndarray:
    if isinstance(value, (str, Path)):
        path = Path(value)
        if not path.is_file():
            raise ConfigError(f"{where}noise file '{path}' not found")
        try:
            if path.suffix.lower() == ".npy":
                arr = np.load(path, allow_pickle=False)
            elif path.suffix.lower() in (".csv", ".txt"):
                try:
                    arr = np.loadtxt(path, delimiter=",", ndmin=2)
                except ValueError:  # a header line
                    arr = np.loadtxt(path, delimiter=",", ndmin=2, skiprows=1)
            else:
                raise ConfigError(f"{where}noise file '{path}': unknown format (.npy or .csv)")
        except ConfigError:
            raise
        except Exception as exc:
            raise ConfigError(f"{where}noise file '{path}' cannot be read ({type(exc).__name__}: {exc})") from None
        what = f"noise file '{path}'"
    else:
        arr = value
        what = "noise sequence"
    try:
        arr = np.asarray(arr, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}{what} must hold numbers") from None
    if arr.ndim == 2 and arr.shape[1] == 1:
        arr = arr[:, 0]
    if arr.ndim == 1:
        arr = np.repeat(arr[:, None], n, axis=1)
    if arr.ndim != 2 or arr.shape[1] != n:
        raise ConfigError(f"{where}{what} has shape {arr.shape}: (n_samples,) or (n_samples, {n})")
    if arr.shape[0] == 0:
        raise ConfigError(f"{where}{what} is empty")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{where}{what} has non-finite values")
    return np.ascontiguousarray(arr)


class _Group:
    """Resolved per-channel arrays of one group."""

    def __init__(self, spec: Channels | None, n: int, dt: float, where: str, noise: bool, words: str,
                 seq_name: str = "noise_sequence"):
        spec = spec if spec is not None else Channels()
        self.n = n

        def per(value, name, lo=None, integer=False):
            return _per_channel(value, n, name, where, lo, integer, words)

        self.lsb = np.zeros(n)
        self.lo = np.full(n, -np.inf)
        self.hi = np.full(n, np.inf)
        if spec.lsb is not None and (spec.bits is not None or spec.full_scale is not None):
            raise ConfigError(f"{where}lsb: give the resolution as lsb or as bits with full_scale, not both")
        if spec.lsb is not None:
            self.lsb = per(spec.lsb, "lsb", 0.0)
        elif spec.bits is not None or spec.full_scale is not None:
            if spec.bits is None or spec.full_scale is None:
                raise ConfigError(f"{where}{'full_scale' if spec.bits is not None else 'bits'} must be set with "
                                  f"{'bits' if spec.bits is not None else 'full_scale'}")
            bits = int(spec.bits)
            if not 2 <= bits <= 52:
                raise ConfigError(f"{where}bits = {spec.bits} must be in [2, 52]")
            fs = per(spec.full_scale, "full_scale", 0.0)
            if np.any(fs <= 0):
                raise ConfigError(f"{where}full_scale must be > 0")
            self.lsb = 2.0 * fs / 2.0 ** bits
            self.lo, self.hi = -fs, fs - self.lsb
        if spec.limits is not None:
            self.lo, self.hi = _limits(spec.limits, n, where)
        self.delay = per(spec.delay if spec.delay is not None else 0, "delay", 0.0, True).astype(np.int64)
        self.sigma = np.zeros(n)
        self.sequence = None
        self.cycle = bool(spec.cycle)
        given = [k for k in ("noise_std", "noise_psd", "noise_sequence") if getattr(spec, k) is not None]
        given = [seq_name if k == "noise_sequence" else k for k in given]
        if given and not noise:
            raise ConfigError(f"{where}{given[0]}: the commands take no noise (noise is added to the readings)")
        if len(given) > 1:
            raise ConfigError(f"{where}{given[1]}: set one kind of noise per group (also set: {given[0]})")
        if spec.noise_std is not None:
            self.sigma = per(spec.noise_std, "noise_std", 0.0)
        elif spec.noise_psd is not None:
            self.sigma = np.sqrt(per(spec.noise_psd, "noise_psd", 0.0) / dt)
        elif spec.noise_sequence is not None:
            self.sequence = _sequence(spec.noise_sequence, n, f"{where}{seq_name}: ")

    @property
    def gaussian(self) -> bool:
        return bool(np.any(self.sigma > 0))


@njit(cache=True)
def _convert(v, lsb, lo, hi):
    if lsb > 0.0:
        v = np.floor(v / lsb + 0.5) * lsb
    if v > hi:
        v = hi
    elif v < lo:
        v = lo
    return v


@njit(cache=True)
def _command(q, lsb, lo, hi, buf, pos, delay, out):
    L = buf.shape[0]
    for i in range(q.shape[0]):
        v = _convert(q[i], lsb[i], lo[i], hi[i])
        buf[pos, i] = v
        j = pos - delay[i]
        if j < 0:
            j += L
        out[i] = buf[j, i]


@njit(cache=True)
def _read(a, b, c, noise, krow, lsb, lo, hi, buf, pos, delay, fill, out):
    """Readings a, b, c (the three groups, concatenated) + noise -> A/D -> delay -> out."""
    na = a.shape[0]
    nb = b.shape[0]
    L = buf.shape[0]
    for i in range(out.shape[0]):
        if i < na:
            v = a[i]
        elif i < na + nb:
            v = b[i - na]
        else:
            v = c[i - na - nb]
        v = _convert(v + noise[krow, i], lsb[i], lo[i], hi[i])
        if fill:
            for j in range(L):
                buf[j, i] = v
        buf[pos, i] = v
        j = pos - delay[i]
        if j < 0:
            j += L
        out[i] = buf[j, i]


@njit(cache=True)
def _fill_sequence(seq, start, noise, col0, cycle):
    """noise[:, col0:col0+n] = seq[start + j] (cycled, or NaN past the end); returns how many rows are real."""
    N = seq.shape[0]
    n = seq.shape[1]
    valid = noise.shape[0]
    for j in range(noise.shape[0]):
        k = start + j
        if k >= N:
            if cycle:
                k = k % N
            else:
                if valid == noise.shape[0]:
                    valid = j
                for i in range(n):
                    noise[j, col0 + i] = np.nan
                continue
        for i in range(n):
            noise[j, col0 + i] = seq[k, i]
    return valid


class _SimulinkColumns:
    """numpy's ``standard_normal(out=...)`` for Simulink's sequences: column c of ``out`` continues the sequence of
    seed + c (:class:`~marths.plant.simulink_random.SimulinkStream`)."""

    def __init__(self, seed: int, n: int):
        self._streams = [SimulinkStream(seed + c) for c in range(n)]
        self._col = np.zeros(0)

    def standard_normal(self, out: np.ndarray) -> None:
        if self._col.shape[0] != out.shape[0]:
            self._col = np.zeros(out.shape[0])
        for c, stream in enumerate(self._streams):
            stream.fill(self._col)
            out[:, c] = self._col


class DAQPlant(PlantWrapper):
    """A DAQ model around any plant (module docstring).

    Parameters
    ----------
    inner : Plant
        The plant that produces the true readings (any object with the Plant contract).
    command, lvdt, sensors, load_cells : Channels, optional
        The converter of each group (None: ideal, no noise, no delay).
    seed : int
        Seed of the Gaussian noise.
    noise_source : str
        ``"numpy"`` (each group its own stream spawned from the seed) or ``"simulink"`` (Simulink's Random Number
        block, :mod:`marths.plant.simulink_random`: channel c of every group takes the sequence of seed + c, so the
        groups share one sequence as the vRTHS package's two noise blocks with the same seed do).
    where : str
        Prefix of the keys named in messages (``"daq."`` from the option table).
    """

    def __init__(self, inner, *, command: Channels | None = None, lvdt: Channels | None = None,
                 sensors: Channels | None = None, load_cells: Channels | None = None, seed: int = 0,
                 noise_source: str = "numpy", where: str = ""):
        require_plant(inner, where.rstrip('.') or 'the DAQ')
        self.inner = inner
        self.dt = float(inner.dt)
        self.actuators = inner.actuators
        self.sensor_channels = inner.sensor_channels
        self.load_cell_channels = inner.load_cell_channels
        self.seed = int(seed)
        if noise_source not in NOISE_SOURCES:
            raise ConfigError(f"{where}noise_source = {noise_source!r} is not allowed (one of "
                              f"{', '.join(NOISE_SOURCES)})")
        self.noise_source = noise_source
        self.where = where
        n_act = len(inner.actuators)
        prefix = {"command": "command_", "lvdt": "lvdt_", "sensors": "sensor_", "load_cells": "load_cell_"} \
            if where else {"command": "command.", "lvdt": "lvdt.", "sensors": "sensors.", "load_cells": "load_cells."}
        self._cmd = _Group(command, n_act, self.dt, f"{where}{prefix['command']}", False, "actuators")
        sizes = [int(np.size(a)) for a in (inner.lvdt, inner.sensors, inner.load_cells)]   # the order of GROUPS
        specs = {"lvdt": lvdt, "sensors": sensors, "load_cells": load_cells}
        seq = "noise_file" if where else "noise_sequence"
        self._groups = [_Group(specs[g[0]], size, self.dt, f"{where}{prefix[g[0]]}", True, g[3], seq)
                        for g, size in zip(GROUPS, sizes)]
        ntot = sum(sizes)
        self._sizes = sizes
        self._slices = []
        k = 0
        for s in sizes:
            self._slices.append(slice(k, k + s))
            k += s
        cat = lambda attr: np.ascontiguousarray(np.concatenate([getattr(g, attr) for g in self._groups]))  # noqa: E731
        self._lsb, self._lo, self._hi = cat("lsb"), cat("lo"), cat("hi")
        self._delay = cat("delay").astype(np.int64)
        self._rbuf = np.zeros((int(self._delay.max(initial=0)) + 1, ntot))
        self._cbuf = np.zeros((int(self._cmd.delay.max(initial=0)) + 1, n_act))
        self._chunk = _CHUNK
        self._noise = np.zeros((_CHUNK, ntot))
        self._tmp = [np.zeros((_CHUNK, g.n)) if g.gaussian else None for g in self._groups]
        self._q = np.zeros(n_act)
        self._out = np.zeros(ntot)
        self.lvdt = self._out[self._slices[0]]
        self.sensors = self._out[self._slices[1]]
        self.load_cells = self._out[self._slices[2]]
        # compile (or load) the kernels now on scratch arrays, without stepping the inner plant
        _command(np.zeros(n_act), self._cmd.lsb, self._cmd.lo, self._cmd.hi, self._cbuf.copy(), 0, self._cmd.delay,
                 np.zeros(n_act))
        self.reset()

    # ---- noise ---------------------------------------------------------------------------------------------------

    def prepare(self, n_steps: int) -> None:
        """The next run takes at most ``n_steps`` samples: draw all of their noise at reset (no step pays for it; the
        same sequences as drawn in chunks), and let the inner plant prepare too."""
        rows = max(_CHUNK, int(n_steps) + 2)
        if rows != self._chunk:
            self._chunk = rows
            self._noise = np.zeros((rows, self._noise.shape[1]))
            self._tmp = [np.zeros((rows, g.n)) if g.gaussian else None for g in self._groups]
        if isinstance(self.inner, Preparable):
            self.inner.prepare(n_steps)

    def _refill(self) -> None:
        self._valid = self._chunk
        for g, sl, tmp, rng in zip(self._groups, self._slices, self._tmp, self._rngs):
            if g.sequence is not None:
                v = _fill_sequence(g.sequence, self._sample, self._noise, sl.start, g.cycle)
                self._valid = min(self._valid, v)
            elif tmp is not None:
                rng.standard_normal(out=tmp)
                np.multiply(tmp, g.sigma, out=self._noise[:, sl])
        self._row = 0

    # ---- the contract --------------------------------------------------------------------------------------------

    def reset(self) -> None:
        """Reset the inner plant, the delay lines and the noise (re-seeded); take the first reading."""
        ss = np.random.SeedSequence(self.seed)
        self._rngs = [np.random.default_rng(s) for s in ss.spawn(len(GROUPS))]
        if self.noise_source == "simulink":
            self._rngs = [_SimulinkColumns(self.seed, g.n) for g in self._groups]
        self._noise[:] = 0.0
        self._sample = 0
        self._refill()
        self._cpos = 0
        self._rpos = 0
        self._q[:] = 0.0
        self._cbuf[:] = 0.0
        self.inner.reset()
        inner = self.inner
        _read(inner.lvdt, inner.sensors, inner.load_cells, self._noise, 0, self._lsb, self._lo, self._hi, self._rbuf,
              0, self._delay, True, self._out)
        self._row = 1
        self._sample = 1

    def step(self, q: np.ndarray) -> None:
        """D/A and delay the commands, step the inner plant, add noise, A/D and delay its readings."""
        Lc = self._cbuf.shape[0]
        self._cpos = self._cpos + 1 if self._cpos + 1 < Lc else 0
        _command(q, self._cmd.lsb, self._cmd.lo, self._cmd.hi, self._cbuf, self._cpos, self._cmd.delay, self._q)
        inner = self.inner
        inner.step(self._q)
        if self._row >= self._chunk:
            self._refill()
        if self._row >= self._valid:
            name = next(g[0] for g, grp in zip(GROUPS, self._groups) if grp.sequence is not None
                        and not grp.cycle and self._sample >= grp.sequence.shape[0])
            raise InterlockError(f"the {name} noise sequence ({self.where.rstrip('.') or 'daq'}) ended at sample "
                                 f"{self._sample} (set noise_cycle = true, or give a longer one)")
        Lr = self._rbuf.shape[0]
        self._rpos = self._rpos + 1 if self._rpos + 1 < Lr else 0
        _read(inner.lvdt, inner.sensors, inner.load_cells, self._noise, self._row, self._lsb, self._lo, self._hi,
              self._rbuf, self._rpos, self._delay, False, self._out)
        self._row += 1
        self._sample += 1

    @property
    def applied_command(self) -> np.ndarray:
        """The command the inner plant received at the last step (after D/A and delay)."""
        return self._q


# --------------------------------------------------------------------------------------------------------------------
# option table


def _numbers(lo: float | None = None, integer: bool = False):
    def check(value, full):
        vals = value if isinstance(value, (list, tuple)) else [value]
        if not vals:
            raise ConfigError(f"{full} must be a number or a list of numbers")
        for v in vals:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
                raise ConfigError(f"{full} = {value!r} must be a number or a list of numbers")
            if lo is not None and v < lo:
                raise ConfigError(f"{full} = {value!r} must be >= {lo:g}")
            if integer and float(v) != int(v):
                raise ConfigError(f"{full} = {value!r} must be whole numbers of samples")
        return value
    return check


def _limits_check(value, full):
    ok = isinstance(value, (list, tuple)) and value and (
        (len(value) == 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value))
        or all(isinstance(r, (list, tuple)) and len(r) == 2 and all(isinstance(v, (int, float))
                                                                    and not isinstance(v, bool) for v in r)
               for r in value))
    if not ok:
        raise ConfigError(f"{full} must be [lo, hi] or one [lo, hi] per channel")
    rows = [value] if not isinstance(value[0], (list, tuple)) else value
    if any(not r[0] < r[1] for r in rows):
        raise ConfigError(f"{full} must have lo < hi")
    return value


#: a file key is resolved against the configuration file's folder
_PATH = {"path": True}


def _group_keys(prefix: str, words: str, noise: bool) -> dict:
    keys = {
        f"{prefix}_lsb": Key("any", None, f"{words}: resolution, one LSB in engineering units (one, or per channel)",
                             optional=True, validate=_numbers(0.0)),
        f"{prefix}_bits": Key("int", None, f"{words}: converter bits (with {prefix}_full_scale)", 2, 52,
                              optional=True),
        f"{prefix}_full_scale": Key("any", None, f"{words}: converter full scale +-FS in engineering units (with "
                                    f"{prefix}_bits; also the default limits)", optional=True,
                                    validate=_numbers(0.0)),
        f"{prefix}_limits": Key("any", None, f"{words}: saturation [lo, hi] (or one per channel)", optional=True,
                                validate=_limits_check),
        f"{prefix}_delay": Key("any", 0, f"{words}: conversion delay in whole samples (one, or per channel)",
                               validate=_numbers(0.0, integer=True)),
    }
    if noise:
        keys.update({
            f"{prefix}_noise_std": Key("any", None, f"{words}: white Gaussian noise, standard deviation", optional=True,
                                       validate=_numbers(0.0)),
            f"{prefix}_noise_psd": Key("any", None, f"{words}: band-limited white noise power P (Simulink), sigma = "
                                       "sqrt(P / dt)", optional=True, validate=_numbers(0.0)),
            f"{prefix}_noise_file": Key("str", None, f"{words}: noise sequence file (.npy or .csv; one column for "
                                        "every channel, or one per channel)", optional=True, **_PATH),
        })
    return keys


#: the name this model is registered under (``[daq] model``, marths.assembly.builtins)
DAQ_MODEL = "converters"

DAQ_KEYS: dict[str, Key] = {
    **_group_keys("command", "commands (D/A)", False),
    **_group_keys("lvdt", "LVDTs (A/D)", True),
    **_group_keys("sensor", "external sensors (A/D)", True),
    **_group_keys("load_cell", "load cells (A/D); load_cell_delay = 1 is the one-sample force-feedback delay", True),
    "noise_cycle": Key("bool", True, "cycle a noise sequence shorter than the run (false: stop the run when it ends)"),
    "seed": Key("int", None, "seed of the DAQ noise (default: loop.seed)", 0, 2**32 - 1, optional=True),
    "noise_source": Key("str", "numpy", "the Gaussian noise's generator: numpy (a stream per group spawned from the "
                        "seed) or simulink (Simulink's Random Number block: channel c of every group takes the "
                        "sequence of seed + c, as the vRTHS benchmark's package does)", choices=("numpy", "simulink")),
}


def daq_from_options(inner, options: dict, seed: int = 0) -> DAQPlant:
    """A :class:`DAQPlant` around ``inner`` from the [daq] table (DAQ_KEYS); ``seed``: the loop's seed, used unless
    daq.seed is set."""
    opts = check_options(DAQ_KEYS, options if options is not None else {}, "daq")
    groups = {}
    for attr, prefix, noise in (("command", "command", False), ("lvdt", "lvdt", True), ("sensors", "sensor", True),
                                ("load_cells", "load_cell", True)):
        kw = dict(lsb=opts[f"{prefix}_lsb"], bits=opts[f"{prefix}_bits"], full_scale=opts[f"{prefix}_full_scale"],
                  limits=opts[f"{prefix}_limits"], delay=opts[f"{prefix}_delay"], cycle=opts["noise_cycle"])
        if noise:
            kw.update(noise_std=opts[f"{prefix}_noise_std"], noise_psd=opts[f"{prefix}_noise_psd"],
                      noise_sequence=opts[f"{prefix}_noise_file"])
        groups[attr] = Channels(**kw)
    s = opts["seed"] if opts["seed"] is not None else seed
    return DAQPlant(inner, seed=s, noise_source=opts["noise_source"], where="daq.", **groups)


def daq_enabled(cfg: dict) -> bool:
    """Whether a run of the configuration ``cfg`` wraps its plant in the DAQ model of its [daq] table: ``enabled``
    when set, else whether any other [daq] key differs from its default (``model``: another than
    :data:`DAQ_MODEL`)."""
    d = cfg["daq"]
    if d.get("enabled") is not None:
        return bool(d["enabled"])
    return d.get("model", DAQ_MODEL) != DAQ_MODEL or any(v != DAQ_KEYS[k].default for k, v in d.items()
                                                         if k in DAQ_KEYS)
