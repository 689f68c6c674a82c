"""Rate, noise, bias and faults of every sensor channel, applied in one vectorized pass.

A channel measures an array of shape (groups, dim): one row per physical sensor of the same
kind (the two feet), ``dim`` axes each. :class:`SensorBank` lays every channel out in one flat
vector, so that one tick costs a handful of NumPy operations whatever the number of sensors.
At a channel's sample (every ``round(1 / (rate * dt_physics))`` physics steps, counted from
the reset) its reading is

1. ``true + bias + noise_std * N(0, 1)`` per axis;
2. plus, per axis with probability ``spike_probability``, a spike of ``+-spike_magnitude``;
3. clipped to ``+-saturation`` (axes with a saturation of 0 are not clipped);
4. while ``stuck_start <= t < stuck_start + stuck_duration``: frozen on its last sample before
   it stuck (before dropouts), on every group;
5. per group with probability ``dropout_probability``: lost, every axis of that row NaN;
6. the groups in ``dead_sensors``: NaN at every sample (no random number drawn for it).

Between samples the last reading is held. The random numbers come from the one
``numpy.random.Generator`` given to the bank, drawn in a fixed amount every tick (whether a
channel samples or not), so a seed gives the same readings bit for bit.

The returned arrays are read-only and, by default, never written again (a reading stays valid
after later ticks; a channel that holds its sample returns the same array object as at its
last sample). With ``reuse_buffers=True`` every tick returns the same arrays, overwritten in
place by the next measurement: cheaper, but a reading must be used or copied before the next
tick. For the 1 kHz loop, the true values can be written straight into
:attr:`SensorBank.buffer` (or with :meth:`SensorBank.pack`) before
:meth:`SensorBank.measure_buffer`, and :meth:`SensorBank.due` tells which channels sample at
a step (the values of the others are not used).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from slipwalk.sim.config import ChannelConfig

__all__ = ["ChannelSpec", "SensorBank"]

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ChannelSpec:
    """Layout of one channel in the bank.

    Attributes:
        name: Channel name.
        config: Its ``[sensors.<name>]`` section.
        groups: Number of physical sensors (rows).
        dim: Axes per row.
        axes: Number of axes the config's per-axis tuples refer to (3 for a sole point, whose
            row holds l points x 3 axes); default ``dim``.
        shape: Shape of the returned reading (``groups * dim`` numbers, C order); default
            ``(groups, dim)``.
    """

    name: str
    config: ChannelConfig
    groups: int
    dim: int
    axes: int = 0
    shape: tuple[int, ...] = ()


def _per_axis(values: tuple[float, ...], dim: int, axes: int) -> Array:
    v = np.asarray(values, dtype=np.float64)
    if v.size == 1:
        return np.full(dim, float(v[0]))
    if v.size != axes or dim % axes != 0:
        raise ValueError(f"{v.size} values for {dim} axes")  # guarded by SensorsConfig
    return np.tile(v, dim // axes)


#: Longest cycle of the channels' sample pattern that is tabulated (else computed per step).
_MAX_CYCLE = 4096


class SensorBank:
    """Every channel's measurement model (see the module docstring).

    Args:
        channels: The channels, in the order of the values given to :meth:`measure`.
        dt_physics: Physics step (s).
        rng: Generator of the noise and faults (owned by the bank from now on).
        reuse_buffers: Return the same (read-only) arrays every tick, overwritten by the next
            measurement, instead of new ones (see the module docstring).

    Attributes:
        specs: The channels.
        periods: Physics steps between two samples, per channel.
        reuse_buffers: The option above.
    """

    def __init__(
        self,
        channels: list[ChannelSpec],
        dt_physics: float,
        rng: np.random.Generator,
        reuse_buffers: bool = False,
    ) -> None:
        self.specs = tuple(channels)
        self.reuse_buffers = reuse_buffers
        self._rng = rng
        bias: list[Array] = []
        std: list[Array] = []
        mag: list[Array] = []
        sat: list[Array] = []
        spike_p: list[Array] = []
        drop_p: list[float] = []
        group_sizes: list[int] = []
        slices: list[slice] = []
        shapes: list[tuple[int, ...]] = []
        start = 0
        for ch in channels:
            axes = ch.axes or ch.dim
            f = ch.config.faults
            for values, out in (
                (ch.config.bias, bias),
                (ch.config.noise_std, std),
                (f.spike_magnitude, mag),
                (f.saturation, sat),
            ):
                out.append(np.tile(_per_axis(values, ch.dim, axes), ch.groups))
            size = ch.groups * ch.dim
            spike_p.append(np.full(size, f.spike_probability))
            drop_p += [f.dropout_probability] * ch.groups
            group_sizes += [ch.dim] * ch.groups
            slices.append(slice(start, start + size))
            shape = ch.shape or (ch.groups, ch.dim)
            if math.prod(shape) != size:
                raise ValueError(f"{ch.name}: shape {shape} does not hold {size} values")
            shapes.append(shape)
            start += size
        self._size = start
        self._slices = tuple(slices)
        self._shapes = tuple(shapes)
        # A 1-D reading is the slice itself; others are reshaped.
        self._reshape = tuple(len(shape) > 1 for shape in shapes)
        self.periods = tuple(max(1, round(1.0 / (ch.config.rate * dt_physics))) for ch in channels)
        # Which channels sample at step k depends on k modulo the periods' lcm: tabulated.
        cycle = math.lcm(*self.periods) if self.periods else 1
        self._cycle = cycle if cycle <= _MAX_CYCLE else 0
        self._due_table = tuple(self._due_at(k) for k in range(self._cycle))
        self._bias = np.concatenate(bias)
        self._has_bias = bool(np.any(self._bias != 0.0))
        std_all = np.concatenate(std)
        self._std = std_all if np.any(std_all > 0.0) else None
        self._spike_p = np.concatenate(spike_p)
        self._spike_mag = np.concatenate(mag)
        self._has_spikes = bool(np.any(self._spike_p > 0.0))
        sat_all = np.concatenate(sat)
        self._saturates = bool(np.any(sat_all > 0.0))
        self._sat = np.where(sat_all > 0.0, sat_all, np.inf)
        self._neg_sat = -self._sat
        self._drop_p = np.asarray(drop_p)
        self._has_dropout = bool(np.any(self._drop_p > 0.0))
        self._group_sizes = np.asarray(group_sizes)
        dead = np.zeros(self._size, dtype=bool)
        for ch, s in zip(channels, slices, strict=True):
            for g in ch.config.faults.dead_sensors:
                if g >= ch.groups:
                    raise ValueError(f"{ch.name}: no sensor {g} (it has {ch.groups})")
                dead[s.start + g * ch.dim : s.start + (g + 1) * ch.dim] = True
        self._dead = dead if dead.any() else None
        stuck = []
        for k, ch in enumerate(channels):
            f = ch.config.faults
            if f.stuck_duration > 0.0:
                stuck.append((k, f.stuck_start, f.stuck_start + f.stuck_duration))
        self._stuck = tuple(stuck)
        self._buffer = np.empty(self._size)
        self._buffer_view = self._buffer.data  # a writable memoryview of the buffer
        self._noise = np.empty(self._size)
        self._packer = struct.Struct(f"{self._size}d")
        # reuse_buffers: the readings are read-only views of one array the bank writes into.
        self._out: Array | None = None
        if reuse_buffers:
            self._out = np.full(self._size, np.nan)
            self._out_views = self._make_views(self._out)
            for v in self._out_views:
                v.flags.writeable = False
        self.reset()

    @property
    def size(self) -> int:
        """Number of values of all channels together."""
        return self._size

    @property
    def slices(self) -> tuple[slice, ...]:
        """Where each channel's values sit in :attr:`buffer`."""
        return self._slices

    @property
    def buffer(self) -> Array:
        """The bank's input: the true values of every channel, flat, channels in order.

        :meth:`measure` fills it; write into it and call :meth:`measure_buffer` to skip the
        copy. It is overwritten by the next measurement (the readings never alias it).
        """
        return self._buffer

    def pack(self, values: Sequence[float]) -> None:
        """Write :attr:`size` floats (every channel, flat, in order) into :attr:`buffer`."""
        self._packer.pack_into(self._buffer_view, 0, *values)

    def _due_at(self, step: int) -> tuple[tuple[bool, ...], bool, tuple[slice, ...]]:
        """Which channels sample, whether any does, and the slices of those that hold."""
        due = tuple(step % p == 0 for p in self.periods)
        hold = tuple(s for s, d in zip(self._slices, due, strict=True) if not d)
        return due, any(due), hold

    def due(self, step: int) -> tuple[bool, ...]:
        """Which channels take a new sample at physics step ``step`` (the others hold)."""
        return (self._due_table[step % self._cycle] if self._cycle else self._due_at(step))[0]

    def reset(self) -> None:
        """Forget the held and stuck readings (the random stream goes on)."""
        if self._out is not None:
            self._out[:] = np.nan
            self._views = self._out_views
        else:
            held = np.full(self._size, np.nan)
            held.flags.writeable = False
            self._views = self._make_views(held)
        self._last_clean: dict[int, Array] = {}
        self._stuck_values: dict[int, Array] = {}

    def _make_views(self, held: Array) -> list[Array]:
        return [self._view(held, k) for k in range(len(self._slices))]

    def _view(self, held: Array, k: int) -> Array:
        v = held[self._slices[k]]
        return v.reshape(self._shapes[k]) if self._reshape[k] else v

    def measure(self, step: int, time: float, values: list[Array]) -> list[Array]:
        """The readings at physics step ``step`` (time ``time``, s) of the true ``values``.

        Args:
            step: Physics step since the reset (0 at the reset).
            time: Simulation time (s).
            values: One array per channel, of ``groups * dim`` numbers each (any shape).

        Returns:
            One read-only array per channel (shape ``ChannelSpec.shape``, default
            ``(groups, dim)``); a channel not due returns its last sample.
        """
        x = self._buffer
        for s, v in zip(self._slices, values, strict=True):
            x[s] = v.ravel()
        return self.measure_buffer(step, time)

    def measure_apart(self, step: int, time: float, rng: np.random.Generator) -> list[Array]:
        """The last :meth:`measure_buffer`'s true values measured again, with noise and faults
        drawn from ``rng``, as copies, leaving the bank as it was (its own random stream, its
        held and stuck samples, its returned arrays): extra samples of one state, for example
        of a robot at rest before it starts, that change nothing the bank returns afterwards."""
        own_rng, views = self._rng, self._views
        out = None if self._out is None else self._out.copy()
        last_clean, stuck = dict(self._last_clean), dict(self._stuck_values)
        buffer = self._buffer.copy()
        if self._has_bias:  # the last measure added it to the true values in place
            self._buffer -= self._bias
        self._rng = rng
        try:
            return [np.array(v) for v in self.measure_buffer(step, time)]
        finally:
            self._rng, self._views = own_rng, views
            if out is not None and self._out is not None:
                self._out[:] = out
            self._last_clean, self._stuck_values = last_clean, stuck
            self._buffer[:] = buffer

    def measure_buffer(self, step: int, time: float) -> list[Array]:
        """:meth:`measure` of the true values already written into :attr:`buffer`."""
        rng = self._rng
        x = self._buffer
        due, any_due, hold = (
            self._due_table[step % self._cycle] if self._cycle else self._due_at(step)
        )
        # y: this tick's sample. By default a new array (it becomes the readings' data); with
        # reuse_buffers the readings' own array, the channels that hold set aside meanwhile.
        out = self._out if any_due else None
        kept = [(s, out[s].copy()) for s in hold] if out is not None else ()
        if self._has_bias:
            x += self._bias
        if self._std is not None:
            noise = rng.standard_normal(out=self._noise)
            noise *= self._std
            y = x + noise if out is None else np.add(x, noise, out=out)
        elif out is None:
            y = x.copy()
        else:
            y = out
            y[:] = x
        if self._has_spikes:
            hit = rng.random(self._size) < self._spike_p
            sign = rng.random(self._size) < 0.5
            y += np.where(sign, -self._spike_mag, self._spike_mag) * hit
        if self._saturates:  # (-sat <= sat: the same as a minimum then a maximum)
            np.clip(y, self._neg_sat, self._sat, out=y)
        for k, t0, t1 in self._stuck:
            if not due[k]:
                continue
            s = self._slices[k]
            if t0 <= time < t1:
                if k not in self._stuck_values:
                    self._stuck_values[k] = self._last_clean.get(k, y[s].copy())
                y[s] = self._stuck_values[k]
            else:
                self._last_clean[k] = y[s].copy()
        if self._has_dropout:
            lost = rng.random(self._drop_p.size) < self._drop_p
            if lost.any():
                y[np.repeat(lost, self._group_sizes)] = np.nan
        if self._dead is not None:
            y[self._dead] = np.nan
        if not any_due:
            return self._views
        if out is not None:
            for s, v in kept:
                out[s] = v
            return self._views
        # Read-only from now on; channels that hold keep their last array (read-only, never
        # written either), so readings stay valid after later steps.
        y.flags.writeable = False
        views = list(self._views)
        slices, shapes, reshape = self._slices, self._shapes, self._reshape
        for k, d in enumerate(due):
            if d:
                v = y[slices[k]]
                views[k] = v.reshape(shapes[k]) if reshape[k] else v
        self._views = views
        return views
