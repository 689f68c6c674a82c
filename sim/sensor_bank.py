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
5. per group with probability ``dropout_probability``: lost, every axis of that row NaN.

Between samples the last reading is held. The random numbers come from the one
``numpy.random.Generator`` given to the bank, drawn in a fixed amount every tick (whether a
channel samples or not), so a seed gives the same readings bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sim.config import ChannelConfig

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
    """

    name: str
    config: ChannelConfig
    groups: int
    dim: int
    axes: int = 0


def _per_axis(values: tuple[float, ...], dim: int, axes: int) -> Array:
    v = np.asarray(values, dtype=np.float64)
    if v.size == 1:
        return np.full(dim, float(v[0]))
    if v.size != axes or dim % axes != 0:
        raise ValueError(f"{v.size} values for {dim} axes")  # guarded by SensorsConfig
    return np.tile(v, dim // axes)


class SensorBank:
    """Every channel's measurement model (see the module docstring).

    Args:
        channels: The channels, in the order of the values given to :meth:`measure`.
        dt_physics: Physics step (s).
        rng: Generator of the noise and faults (owned by the bank from now on).

    Attributes:
        specs: The channels.
        periods: Physics steps between two samples, per channel.
    """

    def __init__(
        self, channels: list[ChannelSpec], dt_physics: float, rng: np.random.Generator
    ) -> None:
        self.specs = tuple(channels)
        self._rng = rng
        bias: list[Array] = []
        std: list[Array] = []
        mag: list[Array] = []
        sat: list[Array] = []
        spike_p: list[Array] = []
        drop_p: list[float] = []
        group_sizes: list[int] = []
        slices: list[slice] = []
        shapes: list[tuple[int, int]] = []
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
            shapes.append((ch.groups, ch.dim))
            start += size
        self._size = start
        self._slices = tuple(slices)
        self._shapes = tuple(shapes)
        self.periods = tuple(max(1, round(1.0 / (ch.config.rate * dt_physics))) for ch in channels)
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
        stuck = []
        for k, ch in enumerate(channels):
            f = ch.config.faults
            if f.stuck_duration > 0.0:
                stuck.append((k, f.stuck_start, f.stuck_start + f.stuck_duration))
        self._stuck = tuple(stuck)
        self._buffer = np.empty(self._size)
        self.reset()

    def reset(self) -> None:
        """Forget the held and stuck readings (the random stream goes on)."""
        self._held = np.full(self._size, np.nan)
        self._held.flags.writeable = False
        self._views = self._make_views(self._held)
        self._last_clean: dict[int, Array] = {}
        self._stuck_values: dict[int, Array] = {}

    def _make_views(self, held: Array) -> list[Array]:
        return [held[s].reshape(shape) for s, shape in zip(self._slices, self._shapes, strict=True)]

    def measure(self, step: int, time: float, values: list[Array]) -> list[Array]:
        """The readings at physics step ``step`` (time ``time``, s) of the true ``values``.

        Args:
            step: Physics step since the reset (0 at the reset).
            time: Simulation time (s).
            values: One array per channel, of ``groups * dim`` numbers each (any shape).

        Returns:
            One read-only (groups, dim) array per channel; a channel not due holds its last.
        """
        rng = self._rng
        x = self._buffer
        for s, v in zip(self._slices, values, strict=True):
            x[s] = v.ravel()
        if self._has_bias:
            x += self._bias
        if self._std is not None:
            x += self._std * rng.standard_normal(self._size)
        if self._has_spikes:
            hit = rng.random(self._size) < self._spike_p
            sign = rng.random(self._size) < 0.5
            x += np.where(sign, -self._spike_mag, self._spike_mag) * hit
        if self._saturates:
            np.minimum(x, self._sat, out=x)
            np.maximum(x, self._neg_sat, out=x)
        due = [step % p == 0 for p in self.periods]
        for k, t0, t1 in self._stuck:
            if not due[k]:
                continue
            s = self._slices[k]
            if t0 <= time < t1:
                if k not in self._stuck_values:
                    self._stuck_values[k] = self._last_clean.get(k, x[s].copy())
                x[s] = self._stuck_values[k]
            else:
                self._last_clean[k] = x[s].copy()
        if self._has_dropout:
            lost = rng.random(self._drop_p.size) < self._drop_p
            if lost.any():
                x[np.repeat(lost, self._group_sizes)] = np.nan
        if not any(due):
            return self._views
        if all(due):
            held = x.copy()
        else:
            held = self._held.copy()
            for s, d in zip(self._slices, due, strict=True):
                if d:
                    held[s] = x[s]
        held.flags.writeable = False
        self._held = held
        self._views = self._make_views(held)
        return self._views
