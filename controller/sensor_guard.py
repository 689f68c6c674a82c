"""One sensor channel's samples as the controller uses them: dropouts bridged, spikes gated,
a stuck sensor detected, and every fault counted.

A channel is an array of readings of one kind (the encoders, the two ankle F/T sensors, the
trunk gyro), one row per physical sensor (a 1-D channel is one sensor). Each tick,
:class:`SensorGuard` turns the raw sample into the value the estimators and the walker use:

* **dropouts**: a non-finite element is replaced by its last accepted value (bridged);
* **spikes**: an element that jumps by more than its ``gate`` from its last accepted value
  is held at that value for one tick; if the next *new* sample (not the same one held by a
  slower sensor) lands within the gate of the jump, the jump was real and is accepted (a
  step of the signal costs one tick of delay), else it was a spike (gated). The gate is a
  bound on what the signal can do in one tick, so on clean data it never fires;
* **stuck sensors**: a row whose raw sample repeats bit for bit for ``stuck_time`` (a live
  sensor's noise never does) is stuck until it changes.

A row is *valid* while it is not stuck and none of its elements has been bridged for longer
than ``bridge_time``; :attr:`SensorGuard.row_valid` says which, so that a caller can stop
trusting a sensor that has died rather than use its last value forever. The counters are per
channel, in ticks: ``invalid`` (a sample with a non-finite element), ``gated`` (a sample with a
rejected jump), ``bridged`` (a sample with an element held for either reason) and ``stuck``
(a tick with a stuck row); :attr:`SensorGuard.flags` has the same four for the last tick,
as bits (1, 2, 4, 8).
"""

from __future__ import annotations

import math
import operator
import warnings
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from slipwalk.controller.sensor_checks_config import SensorChecksConfig

__all__ = ["BRIDGED", "GATED", "INVALID", "STUCK", "SensorGuard"]

FloatArray = npt.NDArray[np.float64]

#: Bits of :attr:`SensorGuard.flags`.
INVALID, GATED, BRIDGED, STUCK = 1, 2, 4, 8


class SensorGuard:
    """The guarded value of one channel (module docstring).

    Args:
        shape: Shape of a sample: ``(n,)`` for one sensor of n axes, ``(rows, n)`` for one row
            per sensor.
        gate: Largest change of an element between two ticks that is taken as it comes
            (sensor units); one value for every element, or one per axis (the last
            dimension); ``inf``: no gate.
        dt: Tick period (s).
        bridge_time: How long an element may be held before its row is invalid (s).
        stuck_time: How long a row's raw sample may repeat exactly before it is stuck (s);
            0: never stuck (sensors without noise).
        prediction_gate: The gate on the distance from a ``prediction`` given to
            :meth:`__call__` (default: ``gate``).
    """

    def __init__(
        self,
        shape: int | tuple[int, ...],
        gate: float | npt.ArrayLike = math.inf,
        *,
        dt: float = 0.001,
        bridge_time: float = math.inf,
        stuck_time: float = 0.0,
        prediction_gate: float | npt.ArrayLike | None = None,
    ) -> None:
        shape = (shape,) if isinstance(shape, int) else tuple(shape)
        self.value = np.zeros(shape)
        self._rows = shape[0] if len(shape) > 1 else 1
        self._gate = np.broadcast_to(np.asarray(gate, dtype=np.float64), shape).copy()
        pg = gate if prediction_gate is None else prediction_gate
        self._pgate = np.broadcast_to(np.asarray(pg, dtype=np.float64), shape).copy()
        for g, value in ((self._gate, gate), (self._pgate, pg)):
            if np.any(~(g > 0.0)):
                raise ValueError(f"gate must be > 0, got {value!r}")
        self._gated_on = bool(np.isfinite(self._gate).any())
        self._pgated_on = bool(np.isfinite(self._pgate).any())
        self._gate_list = _gates(self._gate)
        self._pgate_list = _gates(self._pgate)
        self._bridge_ticks = math.inf if not math.isfinite(bridge_time) else bridge_time / dt
        self._stuck_ticks = stuck_time / dt if stuck_time > 0.0 else math.inf
        self._seen = np.zeros(shape, dtype=bool)
        self._pending = np.zeros(shape, dtype=bool)
        self._pending_value = np.zeros(shape)
        self._held_ticks = np.zeros(shape)
        self._last_rows: list[list[float] | None] = [None] * self._rows
        self._repeats = [0] * self._rows
        self._accepted: list[float] = self.value.ravel().tolist()  # the value, as floats
        self._seen_all = False  # every element has had a finite sample
        self._any_held = False  # an element was held at the last tick
        self._all_valid = True  # every row is valid
        #: Per row (sensor): usable (not stuck, nothing bridged beyond ``bridge_time``).
        self.row_valid = np.ones(self._rows, dtype=bool)
        #: The last tick's faults as bits: 1 invalid, 2 gated, 4 bridged, 8 stuck.
        self.flags = 0
        self.invalid_count = 0
        self.gated_count = 0
        self.bridged_count = 0
        self.stuck_count = 0

    @classmethod
    def from_checks(
        cls,
        shape: int | tuple[int, ...],
        checks: SensorChecksConfig,
        dt: float,
        gate: float | tuple[float, ...],
        prediction_gate: float | None = None,
    ) -> SensorGuard:
        """A guard with ``[sensor_checks]``'s bridging and stuck check; ``gate`` and
        ``prediction_gate`` in that section's convention (0: none)."""
        return cls(
            shape,
            _config_gate(gate),
            dt=dt,
            bridge_time=checks.bridge_time,
            stuck_time=checks.stuck_time,
            prediction_gate=None if prediction_gate is None else _config_gate(prediction_gate),
        )

    def start(self, sample: npt.ArrayLike, confirmations: Sequence[npt.ArrayLike]) -> None:
        """Seed the guard, before its first call, with a first sample that more samples of
        the same state confirm (a robot at rest, read a few times before it starts).

        An element of ``sample`` within its gate of the median of all the samples is kept
        as it is; one farther (a spike: the first sample has no history to be gated
        against) or lost takes the median; an element that no sample has stays unseen. The
        first call then gates its sample against the seeded value.
        """
        if not confirmations:
            return
        x = np.asarray(sample, dtype=np.float64)
        samples = np.stack([x, *(np.asarray(c, dtype=np.float64) for c in confirmations)])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # an element lost in every sample
            median = np.nanmedian(samples, axis=0)
        kept = np.abs(x - median) <= self._gate  # False where either is NaN
        value = np.where(kept, x, median)
        seen = np.isfinite(value)
        self.value[seen] = value[seen]
        self._seen |= seen
        self._seen_all = bool(self._seen.all())
        self._accepted = self.value.ravel().tolist()

    @property
    def all_valid(self) -> bool:
        """Every row is valid (:attr:`row_valid`), without a NumPy call."""
        return self._all_valid

    @property
    def counts(self) -> dict[str, int]:
        """The counters (module docstring), in ticks."""
        return {
            "invalid": self.invalid_count,
            "gated": self.gated_count,
            "bridged": self.bridged_count,
            "stuck": self.stuck_count,
        }

    def __call__(self, sample: npt.ArrayLike, prediction: list[float] | None = None) -> FloatArray:
        """The guarded sample (a buffer, overwritten by the next call).

        Args:
            sample: This tick's raw sample.
            prediction: What another sensor says the sample should be (flat, finite), for
                example a joint velocity from the encoders' difference: the gate is then
                applied to the distance from it, and a held element takes its value.
                Without it, the last accepted value plays both parts.
        """
        x = np.asarray(sample, dtype=np.float64)
        raw = x.ravel().tolist()
        stuck = self._check_stuck(raw) if self._stuck_ticks < math.inf else None
        a = self.value
        # The usual tick, on Python floats: every element finite, seen, and within its gate.
        if (
            self._seen_all
            and all(map(math.isfinite, raw))
            and (
                (not self._gated_on or _within(raw, self._accepted, self._gate_list))
                if prediction is None
                else (not self._pgated_on or _within(raw, prediction, self._pgate_list))
            )
        ):
            a[...] = x
            self._accepted = raw
            if self._any_held:
                self._held_ticks[...] = 0.0
                self._pending[...] = False
                self._any_held = False
            if stuck is not None:
                self.row_valid[:] = ~stuck
                self._all_valid = False
                self.flags = STUCK
            else:
                self.flags = 0
                if not self._all_valid:
                    self.row_valid[:] = True
                    self._all_valid = True
            return a
        self._slow(x, stuck, prediction)
        return a

    def _slow(
        self,
        x: FloatArray,
        stuck_rows: npt.NDArray[np.bool_] | None,
        prediction: list[float] | None,
    ) -> None:
        a = self.value
        ref = a if prediction is None else np.reshape(prediction, a.shape)
        gate = self._gate if prediction is None else self._pgate
        finite = np.isfinite(x)
        first = finite & ~self._seen
        jump = finite & self._seen & (np.abs(x - ref) > gate)
        confirmed = (
            jump
            & self._pending
            & (np.abs(x - self._pending_value) <= gate)
            & (x != self._pending_value)
        )
        reject = jump & ~confirmed
        # A rejected jump stays pending while the same sample is held (a slower sensor).
        still = self._pending & finite & (x == self._pending_value)
        accept = finite & ~reject & ~still
        accept |= first
        a[accept] = x[accept]
        self._seen |= first
        self._seen_all = bool(self._seen.all())
        new_pending = reject | still
        self._pending_value[reject] = x[reject]
        self._pending = new_pending
        held = ~accept
        if prediction is not None:
            a[held] = ref[held]
        self._held_ticks[held] += 1.0
        self._held_ticks[accept] = 0.0
        self._any_held = bool(held.any())
        flags = 0
        if not finite.all():
            self.invalid_count += 1
            flags |= INVALID
        if reject.any():
            self.gated_count += 1
            flags |= GATED
        if held.any():
            self.bridged_count += 1
            flags |= BRIDGED
        if stuck_rows is not None:
            flags |= STUCK
        self.flags = flags
        self._accepted = a.ravel().tolist()
        self._update_valid(stuck_rows)

    def _check_stuck(self, raw: list[float]) -> npt.NDArray[np.bool_] | None:
        """Count each row's exact repeats of its last finite sample; the stuck rows, or None
        if none is (Python floats: it runs every tick). A lost sample (a non-finite element)
        neither repeats nor changes a row: a frozen sensor that also drops samples is still
        stuck."""
        rows, limit, repeats, last_rows = (
            self._rows,
            self._stuck_ticks,
            self._repeats,
            self._last_rows,
        )
        n = len(raw) // rows
        stuck = False
        for r in range(rows):
            row = raw if rows == 1 else raw[r * n : (r + 1) * n]
            if all(map(math.isfinite, row)):
                last = last_rows[r]
                last_rows[r] = row
                repeats[r] = repeats[r] + 1 if row == last else 0
            stuck = stuck or repeats[r] >= limit
        if not stuck:
            return None
        self.stuck_count += 1
        return np.array([c >= limit for c in repeats])

    def _update_valid(self, stuck_rows: npt.NDArray[np.bool_] | None) -> None:
        out = (self._held_ticks > self._bridge_ticks).reshape(self._rows, -1).any(axis=1)
        if stuck_rows is not None:
            out |= stuck_rows
        self.row_valid[:] = ~out
        self._all_valid = not out.any()


def _config_gate(gate: float | tuple[float, ...]) -> float | tuple[float, ...]:
    """A ``[sensor_checks]`` gate (0: none) as the guard takes it (none: infinite)."""
    if isinstance(gate, tuple):
        return tuple(g if g > 0.0 else math.inf for g in gate)
    return gate if gate > 0.0 else math.inf


def _gates(gate: FloatArray) -> list[float] | float:
    """The gates as :func:`_within` takes them: one float when every element has the same."""
    values = gate.ravel().tolist()
    return values[0] if len(set(values)) == 1 else values


def _within(raw: list[float], reference: list[float], gates: list[float] | float) -> bool:
    """Every element within its gate of the reference (one gate for all, or one each)."""
    if isinstance(gates, float):
        return max(map(abs, map(operator.sub, raw, reference))) <= gates
    return all(abs(u - v) <= g for u, v, g in zip(raw, reference, gates, strict=True))
