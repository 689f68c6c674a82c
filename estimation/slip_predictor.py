r"""Slip detection and prediction for one foot (paper, sections 4.1, 4.2 and 5).

Per sample k, :meth:`FootSlipPredictor.update`:

1. checks the sample (finite values, a plausible normal force); a bad sample is counted, the
   state is held and nothing is updated;
2. Step 2: contact is :math:`F_N \ge` ``contact_threshold`` (with the extension
   ``contact_settle_time``: held so for that long); out of contact the estimates hold
   (Eq. 52) and the state is ``no_slip``;
3. Step 3, per axis: the detector of section 4.1 fires when
   :math:`|\ddot p - \text{bias}| \ge T_r`, and the friction force is
   :math:`F_f = F_t - m_f \ddot p` (Eqs. 4-5); or, with ``detector = "sole_force"``
   (section 4.2), it fires when :math:`|F_t - F_f| \ge` ``sole_force_threshold`` with the
   sole's measured friction force :math:`F_f` (Eq. 3); with the extension ``detection_time``
   it must fire that long without a break;
4. classifies the axis by Eq. 51 against :math:`\hat F_c(k-1), F_{suf}(k-1)`; a detected
   slip is ``slipping``; the foot's state is the worst of its axes (with the extension
   ``flag_hold``, at least ``tends_to_slip`` for that long after the stance's last flagged
   sample);
5. updates the estimates: Step 5 (Eqs. 58-61) if the detector fired, else Step 4
   (Eqs. 53-57); with the extension ``slip_statistic = "median"`` (or ``"quantile"``) Step 5
   runs once per detected slip, when it ends, with the median (or ``slip_quantile``) friction
   force of the slip, and with ``slip_merge_time`` once more over the whole episode of runs
   less than that apart, raising F_c to the episode's statistic where its runs took it
   lower; with the extension
   ``sticking_at_rest`` Step 4 skips a sample at which the detector's raw signal fires (an
   impact too short for ``detection_time``: the foot is accelerating, so Eq. 53's
   :math:`F_f = F_t` does not hold);
6. optionally (``recovery_rate > 0``, an extension against lock-in), raises the Coulomb
   estimate towards its prior while the foot is in contact and has not slipped for
   ``recovery_delay`` (:meth:`AxisFrictionEstimator.recover`).

``axes = "xy"`` runs the paper's two independent estimators on the x and y components (foot
frame); ``axes = "norm"`` runs one on the tangential magnitude, which turns the two boxes into
a cone. ``domain = "coefficient"`` divides the tangential and friction forces by the normal
force, so that the estimates are coefficients that survive the load moving between feet.

Log replay: :func:`predict_batch` (:meth:`FootSlipPredictor.update_batch`) runs the same
recursion compiled (:mod:`~slipwalk.estimation.predictor_kernel`, numba, imported on the first
replay), bit-identical to :meth:`FootSlipPredictor.update` sample by sample;
:func:`predict_batch_reference` is that per-sample loop, the reference it is tested against.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from slipwalk.estimation.config import EstimatorConfig
from slipwalk.estimation.friction_estimator import AxisFrictionEstimator, SlipState, classify

if TYPE_CHECKING:
    from slipwalk.estimation.predictor_kernel import KernelParams, KernelState

__all__ = ["FootSlipPredictor", "PredictionLog", "predict_batch", "predict_batch_reference"]

_isfinite = math.isfinite
_sqrt = math.sqrt
_NO_SLIP = int(SlipState.NO_SLIP)
_TENDS = int(SlipState.TENDS_TO_SLIP)
_MAX_SLIP_SAMPLES = 500  # slip_statistic "median", "quantile": a longer slip goes in pieces


def _median(values: list[float]) -> float:
    """Median of the magnitudes of a slip's friction forces."""
    mags = sorted(abs(v) for v in values)
    n = len(mags)
    mid = n // 2
    return mags[mid] if n % 2 else 0.5 * (mags[mid - 1] + mags[mid])


def _quantile(values: list[float], q: float) -> float:
    """Quantile ``q`` of the magnitudes of a slip's friction forces (linear interpolation
    between order statistics, numpy's default)."""
    mags = sorted(abs(v) for v in values)
    position = q * (len(mags) - 1)
    lo = int(position)
    if lo + 1 >= len(mags):
        return mags[-1]
    return mags[lo] + (position - lo) * (mags[lo + 1] - mags[lo])


class FootSlipPredictor:
    """The slip predictor of one foot, updated once per sample (cheap enough for 1 kHz).

    Attributes:
        config: The estimator configuration.
        axis_names: ``("x", "y")`` or ``("norm",)``.
        axes: One :class:`AxisFrictionEstimator` per axis.
        contact: The last valid sample was in contact.
        slip_detected: Step 3's detector fired on some axis at the last valid sample.
        state: Foot state (:class:`SlipState` value) at the last valid sample.
        axis_states: State per axis.
        valid: The last sample was valid.
        invalid_count: Number of invalid samples so far.
        samples: Number of samples so far (valid or not).
    """

    __slots__ = (
        "_bias_x",
        "_bias_y",
        "_coefficient",
        "_contact_samples",
        "_det_counts",
        "_det_samples",
        "_detector_accel",
        "_episode_f_c",
        "_episode_measures",
        "_episodes",
        "_fz_min",
        "_hold_samples",
        "_m_f",
        "_merge_samples",
        "_min_slip_samples",
        "_norm",
        "_per_slip",
        "_quantile",
        "_recovery",
        "_recovery_delay_samples",
        "_rho",
        "_rho_per_sample",
        "_settle_samples",
        "_since_flag",
        "_since_slip",
        "_slip_buffers",
        "_slip_gaps",
        "_stance_peaks",
        "_static_reset",
        "_statistic",
        "_sticking_at_rest",
        "_thr_contact",
        "_thr_force",
        "_tr",
        "axes",
        "axis_names",
        "axis_states",
        "config",
        "contact",
        "invalid_count",
        "samples",
        "slip_detected",
        "state",
        "valid",
    )

    def __init__(self, config: EstimatorConfig) -> None:
        self.config = config
        self._norm = config.axes == "norm"
        self.axis_names: tuple[str, ...] = ("norm",) if self._norm else ("x", "y")
        self._coefficient = config.domain == "coefficient"
        self._detector_accel = config.detector == "accelerometer"
        self._m_f = config.foot_mass
        self._tr = config.accel_threshold
        self._bias_x, self._bias_y = config.accel_bias
        self._thr_force = config.sole_force_threshold
        self._thr_contact = config.contact_threshold
        self._fz_min = config.min_normal_force
        self.axes = tuple(AxisFrictionEstimator(config.prior) for _ in self.axis_names)
        self._recovery = config.recovery_rate * config.sample_period
        self._recovery_delay_samples = round(config.recovery_delay / config.sample_period)
        self._since_slip = self._recovery_delay_samples
        self._settle_samples = round(config.contact_settle_time / config.sample_period)
        self._det_samples = max(1, round(config.detection_time / config.sample_period))
        self._hold_samples = round(config.flag_hold / config.sample_period)
        self._since_flag = self._hold_samples + 1  # samples since the last flagged one
        self._contact_samples = 0
        self._det_counts = [0] * len(self.axis_names)
        self._rho = config.torsion_radius
        self._rho_per_sample = config.torsion_radius_model == "sole_corners"
        self._per_slip = config.slip_statistic != "min"
        self._quantile = config.slip_quantile  # used by "quantile" only
        self._statistic = _median if config.slip_statistic == "median" else self._slip_quantile
        self._slip_buffers: list[list[float]] = [[] for _ in self.axis_names]
        # slip_merge_time: each axis's open slip episode (its friction samples, F_c before it)
        # and the samples since its last detection; 0 samples: no episodes.
        self._merge_samples = round(config.slip_merge_time / config.sample_period)
        self._episode_measures = config.slip_episode_measures
        self._min_slip_samples = round(config.slip_min_duration / config.sample_period)
        self._episodes: list[list[float]] = [[] for _ in self.axis_names]
        self._episode_f_c = [0.0] * len(self.axis_names)
        self._slip_gaps = [0] * len(self.axis_names)
        self._static_reset = config.static_reset_on_slip
        self._sticking_at_rest = config.sticking_at_rest
        self._stance_peaks = [0.0] * len(self.axis_names)
        self.axis_states = [_NO_SLIP] * len(self.axis_names)
        self.contact = False
        self.slip_detected = False
        self.state = _NO_SLIP
        self.valid = True
        self.invalid_count = 0
        self.samples = 0

    def _slip_quantile(self, values: list[float]) -> float:
        return _quantile(values, self._quantile)

    def _slipped(self, i: int, f_f: float) -> None:
        """Step 5 on axis i, then (extension) the static peak of this stance as F_s."""
        est = self.axes[i]
        est.update_slipping(f_f)
        if self._static_reset:
            est.f_s = max(est.f_c, self._stance_peaks[i])
            f_st = est.f_s - est.f_c
            est.f_st = f_st if f_st > 0.0 else 0.0

    def _close_episode(self, i: int) -> None:
        """The extension slip_merge_time, at the end of axis i's slip episode: Step 5 over the
        whole episode, as a correction. Each run of detections has already lowered F_c to its
        own statistic, and Eq. 58 kept the lowest; F_c is raised to the episode's statistic
        where the runs took it lower, never above F_c before the episode (with
        slip_episode_measures: to the episode's statistic, whatever F_c was before it)."""
        episode = self._episodes[i]
        if len(episode) < self._min_slip_samples:  # slip_min_duration: not a slide
            episode.clear()
            return
        target = self._statistic(episode)
        if not self._episode_measures:
            target = min(self._episode_f_c[i], target)
        episode.clear()
        est = self.axes[i]
        if target > est.f_c:
            est.raise_to(target)
        elif self._min_slip_samples and target < est.f_c:
            # slip_min_duration: the episode's short runs took no Step 5; it does now
            self._slipped(i, target)

    def _close_slip(self, i: int) -> None:
        """Step 5 once for axis i's buffered slip, with its statistic (none for a slip
        shorter than slip_min_duration); empty the buffer."""
        buffer = self._slip_buffers[i]
        if len(buffer) >= self._min_slip_samples:
            self._slipped(i, self._statistic(buffer))
        buffer.clear()

    def _close_slips(self) -> None:
        """Apply Step 5 for slips still being collected (the foot left the floor)."""
        for i, buffer in enumerate(self._slip_buffers):
            if buffer:
                self._close_slip(i)
            if self._episodes[i]:
                self._close_episode(i)

    def reset(self) -> None:
        """Back to the initial estimates (Step 1) and zero counters."""
        self.__init__(self.config)  # type: ignore[misc]

    @property
    def needs_sole_force(self) -> bool:
        """True when the detector needs the sole's measured friction force (section 4.2)."""
        return not self._detector_accel

    def update(
        self,
        fx: float,
        fy: float,
        fz: float,
        ax: float,
        ay: float,
        ffx: float = math.nan,
        ffy: float = math.nan,
        mz: float = 0.0,
        rho: float = math.nan,
    ) -> int:
        """Process one sample and return the foot's state (a :class:`SlipState` value).

        Args:
            fx, fy, fz: Force on the foot in the foot frame (N), ``fz > 0`` when loaded.
            ax, ay: Foot accelerometer, x and y, in the foot frame (m/s^2).
            ffx, ffy: Sole friction force in the foot frame (N); needed only by the
                ``sole_force`` detector.
            mz: Yaw moment of the floor on the sole about its centre of pressure (N m,
                :func:`~slipwalk.estimation.torsion.sole_torsion`); used with ``torsion_radius > 0``
                (must then be finite).
            rho: This sample's torsional friction radius (m), used with
                ``torsion_radius_model = "sole_corners"``
                (:func:`~slipwalk.estimation.torsion.corner_torsion_radius`): the larger of it and
                ``torsion_radius`` is taken (NaN: ``torsion_radius``).
        """
        self.samples += 1
        accel = self._detector_accel
        try:
            ok = (
                _isfinite(fx)
                and _isfinite(fy)
                and _isfinite(fz)
                and fz >= self._fz_min
                and (
                    (_isfinite(ax) and _isfinite(ay))
                    if accel
                    else (_isfinite(ffx) and _isfinite(ffy))
                )
                and (self._rho == 0.0 or _isfinite(mz))
            )
        except TypeError:  # None or a non-number: a missing field
            ok = False
        if not ok:
            self.valid = False
            self.invalid_count += 1
            return self.state
        self.valid = True
        if fz >= self._thr_contact:
            self._contact_samples += 1
        else:
            self._contact_samples = 0
        if self._contact_samples <= self._settle_samples:
            # Step 2 / Eq. 52: out of contact (or a touch-down still settling), estimates hold.
            self._det_counts = [0] * len(self._det_counts)
            self._close_slips()
            self._stance_peaks = [0.0] * len(self._stance_peaks)
            self.contact = False
            self.slip_detected = False
            self.state = _NO_SLIP
            self._since_flag = self._hold_samples + 1
            states = self.axis_states
            for i in range(len(states)):
                states[i] = _NO_SLIP
            return _NO_SLIP
        self.contact = True
        m_f = self._m_f
        if accel:
            ax = ax - self._bias_x
            ay = ay - self._bias_y
            # Eq. 5: the friction force is the ankle force minus the foot's inertia.
            ffx = fx - m_f * ax
            ffy = fy - m_f * ay
        t: tuple[float, ...]
        f: tuple[float, ...]
        detected: tuple[bool, ...]
        if self._norm:
            if self._rho > 0.0:
                # Extension: the torsion the sole carries spends friction too (ellipsoidal
                # limit surface); it enters both the tangential and the friction magnitude.
                floor = self._rho
                tz = mz / (rho if self._rho_per_sample and rho > floor else floor)
                tz2 = tz * tz
                t = (_sqrt(fx * fx + fy * fy + tz2),)
                f = (_sqrt(ffx * ffx + ffy * ffy + tz2),)
            else:
                t = (_sqrt(fx * fx + fy * fy),)
                f = (_sqrt(ffx * ffx + ffy * ffy),)
            if accel:
                detected = (_sqrt(ax * ax + ay * ay) >= self._tr,)
            else:
                sx = fx - ffx
                sy = fy - ffy
                detected = (_sqrt(sx * sx + sy * sy) >= self._thr_force,)
        else:
            t = (fx, fy)
            f = (ffx, ffy)
            if accel:
                detected = (abs(ax) >= self._tr, abs(ay) >= self._tr)
            else:
                detected = (
                    abs(fx - ffx) >= self._thr_force,
                    abs(fy - ffy) >= self._thr_force,
                )
        raw = detected
        if self._det_samples > 1:
            # Extension: the detector must fire for detection_time without a break.
            counts = self._det_counts
            persistent = []
            for i, d in enumerate(detected):
                counts[i] = counts[i] + 1 if d else 0
                persistent.append(counts[i] >= self._det_samples)
            detected = tuple(persistent)
        at_rest_only = self._sticking_at_rest
        scale = 1.0 / fz if self._coefficient else 1.0
        worst = _NO_SLIP
        any_detected = False
        states = self.axis_states
        for i, est in enumerate(self.axes):
            f_t = t[i] * scale
            det = detected[i]
            s = classify(abs(f_t), est.f_c, est.f_suf, det)
            states[i] = s
            if s > worst:
                worst = s
            if det:
                any_detected = True
                if self._per_slip:
                    buffer = self._slip_buffers[i]
                    f_f = f[i] * scale
                    if self._merge_samples:
                        episode = self._episodes[i]
                        if not episode:
                            self._episode_f_c[i] = est.f_c
                        episode.append(f_f)
                        self._slip_gaps[i] = 0
                    buffer.append(f_f)
                    if len(buffer) >= _MAX_SLIP_SAMPLES:
                        self._close_slip(i)
                    if self._merge_samples and len(self._episodes[i]) >= _MAX_SLIP_SAMPLES:
                        self._close_episode(i)
                else:
                    self._slipped(i, f[i] * scale)
            else:
                buffer = self._slip_buffers[i]
                if buffer:  # a slip just ended: Step 5 once, with its median friction
                    self._close_slip(i)
                if self._episodes[i]:
                    gaps = self._slip_gaps
                    gaps[i] += 1
                    if gaps[i] > self._merge_samples:  # slip_merge_time without a detection
                        self._close_episode(i)
                if at_rest_only and raw[i]:
                    continue  # Extension sticking_at_rest: an impact, not a sticking sample
                est.update_sticking(f_t)
                a = f_t if f_t >= 0.0 else -f_t
                if a > self._stance_peaks[i]:
                    self._stance_peaks[i] = a
        self.slip_detected = any_detected
        if worst != _NO_SLIP:
            self._since_flag = 0
        elif self._since_flag <= self._hold_samples:
            self._since_flag += 1
            if self._since_flag <= self._hold_samples:
                worst = _TENDS  # flag_hold: within the hold after the last flag
        self.state = worst
        if self._recovery > 0.0:
            if any_detected:
                self._since_slip = 0
            elif self._since_slip >= self._recovery_delay_samples:
                for est in self.axes:
                    est.recover(self._recovery)
            else:
                self._since_slip += 1
        return worst

    def update_batch(self, signals: Mapping[str, npt.ArrayLike]) -> PredictionLog:
        """Process whole arrays with the compiled kernel
        (:mod:`~slipwalk.estimation.predictor_kernel`), from the current state.

        Args:
            signals: The arguments of :meth:`update` by name, equal-length 1-D arrays
                (see :func:`predict_batch`).

        Returns:
            The outputs after each sample; they, and the state the predictor is left in, are
            bit-identical to calling :meth:`update` sample by sample
            (:meth:`update_batch_reference`).
        """
        # numba is imported on the first replay, not by the walking stack's import.
        from slipwalk.estimation import predictor_kernel

        columns = _signal_columns(signals)
        state = self._kernel_state()
        trace = predictor_kernel.advance(
            self._kernel_params(), predictor_kernel.KernelSignals(*columns), state
        )
        self._load_kernel_state(state)
        return PredictionLog(
            axis_names=self.axis_names,
            domain=self.config.domain,
            valid=trace.valid,
            contact=trace.contact,
            slip_detected=trace.slip_detected,
            state=trace.state,
            axis_state=trace.axis_state,
            f_c=trace.estimates[0],
            f_s=trace.estimates[1],
            f_st=trace.estimates[2],
            f_suf=trace.estimates[3],
        )

    def update_batch_reference(self, signals: Mapping[str, npt.ArrayLike]) -> PredictionLog:
        """:meth:`update_batch` by calling :meth:`update` sample by sample (the reference)."""
        cols = [c.tolist() for c in _signal_columns(signals)]
        n = len(cols[0])
        n_axes = len(self.axis_names)
        valid = np.empty(n, dtype=np.bool_)
        contact = np.empty(n, dtype=np.bool_)
        detected = np.empty(n, dtype=np.bool_)
        state = np.empty(n, dtype=np.int8)
        axis_state = np.empty((n, n_axes), dtype=np.int8)
        out = np.empty((4, n, n_axes), dtype=np.float64)
        update = self.update
        axes = self.axes
        states = self.axis_states
        fx, fy, fz, ax, ay, ffx, ffy, mz, rho = cols
        for k in range(n):
            state[k] = update(fx[k], fy[k], fz[k], ax[k], ay[k], ffx[k], ffy[k], mz[k], rho[k])
            valid[k] = self.valid
            contact[k] = self.contact
            detected[k] = self.slip_detected
            for i in range(n_axes):
                e = axes[i]
                out[0, k, i] = e.f_c
                out[1, k, i] = e.f_s
                out[2, k, i] = e.f_st
                out[3, k, i] = e.f_suf
                axis_state[k, i] = states[i]
        return PredictionLog(
            axis_names=self.axis_names,
            domain=self.config.domain,
            valid=valid,
            contact=contact,
            slip_detected=detected,
            state=state,
            axis_state=axis_state,
            f_c=out[0],
            f_s=out[1],
            f_st=out[2],
            f_suf=out[3],
        )

    def _kernel_params(self) -> KernelParams:
        """The constants of this predictor for the kernel, as ``__init__`` derived them."""
        from slipwalk.estimation.predictor_kernel import STATISTIC_CODES, KernelParams

        est = self.axes[0]
        return KernelParams(
            norm=self._norm,
            coefficient=self._coefficient,
            detector_accel=self._detector_accel,
            foot_mass=float(self._m_f),
            accel_threshold=float(self._tr),
            accel_bias_x=float(self._bias_x),
            accel_bias_y=float(self._bias_y),
            sole_force_threshold=float(self._thr_force),
            contact_threshold=float(self._thr_contact),
            min_normal_force=float(self._fz_min),
            torsion_radius=float(self._rho),
            rho_per_sample=self._rho_per_sample,
            detection_samples=self._det_samples,
            settle_samples=self._settle_samples,
            hold_samples=self._hold_samples,
            statistic=STATISTIC_CODES[self.config.slip_statistic],
            slip_quantile=float(self._quantile),
            static_reset=bool(self._static_reset),
            sticking_at_rest=bool(self._sticking_at_rest),
            merge_samples=self._merge_samples,
            episode_measures=bool(self._episode_measures),
            min_slip_samples=self._min_slip_samples,
            recovery_per_sample=float(self._recovery),
            recovery_delay_samples=self._recovery_delay_samples,
            margin=float(est.margin),
            margin_share=float(est.margin_share),
            ceiling=float(est.ceiling),
        )

    def _kernel_state(self) -> KernelState:
        """This predictor's state as the kernel's arrays."""
        from slipwalk.estimation.predictor_kernel import KernelState

        buffer = np.zeros((len(self.axes), _MAX_SLIP_SAMPLES), dtype=np.float64)
        for i, values in enumerate(self._slip_buffers):
            buffer[i, : len(values)] = values
        episodes = np.zeros((len(self.axes), _MAX_SLIP_SAMPLES), dtype=np.float64)
        for i, values in enumerate(self._episodes):
            episodes[i, : len(values)] = values
        axes = self.axes

        def floats(values: list[float]) -> npt.NDArray[np.float64]:
            return np.array(values, dtype=np.float64)

        def ints(*values: int) -> npt.NDArray[np.int64]:
            return np.array(values, dtype=np.int64)

        return KernelState(
            f_c=floats([e.f_c for e in axes]),
            f_s=floats([e.f_s for e in axes]),
            f_st=floats([e.f_st for e in axes]),
            f_suf=floats([e.f_suf for e in axes]),
            stance_peak=floats(self._stance_peaks),
            detection_count=ints(*self._det_counts),
            axis_state=ints(*self.axis_states),
            slip_buffer=buffer,
            slip_length=ints(*(len(values) for values in self._slip_buffers)),
            slip_gap=ints(*self._slip_gaps),
            episode_buffer=episodes,
            episode_length=ints(*(len(values) for values in self._episodes)),
            episode_f_c=floats(self._episode_f_c),
            contact_samples=ints(self._contact_samples),
            since_flag=ints(self._since_flag),
            since_slip=ints(self._since_slip),
            invalid_count=ints(self.invalid_count),
            samples=ints(self.samples),
            contact=np.array([self.contact], dtype=np.bool_),
            slip_detected=np.array([self.slip_detected], dtype=np.bool_),
            valid=np.array([self.valid], dtype=np.bool_),
            state=ints(self.state),
        )

    def _load_kernel_state(self, state: KernelState) -> None:
        """Take the state the kernel left (the inverse of :meth:`_kernel_state`)."""
        for i, est in enumerate(self.axes):
            est.f_c = float(state.f_c[i])
            est.f_s = float(state.f_s[i])
            est.f_st = float(state.f_st[i])
            est.f_suf = float(state.f_suf[i])
        self._stance_peaks = state.stance_peak.tolist()
        self._det_counts = state.detection_count.tolist()
        self.axis_states = state.axis_state.tolist()
        self._slip_buffers = [
            state.slip_buffer[i, :length].tolist()
            for i, length in enumerate(state.slip_length.tolist())
        ]
        self._slip_gaps = state.slip_gap.tolist()
        self._episodes = [
            state.episode_buffer[i, :length].tolist()
            for i, length in enumerate(state.episode_length.tolist())
        ]
        self._episode_f_c = state.episode_f_c.tolist()
        self._contact_samples = int(state.contact_samples[0])
        self._since_flag = int(state.since_flag[0])
        self._since_slip = int(state.since_slip[0])
        self.invalid_count = int(state.invalid_count[0])
        self.samples = int(state.samples[0])
        self.contact = bool(state.contact[0])
        self.slip_detected = bool(state.slip_detected[0])
        self.valid = bool(state.valid[0])
        self.state = int(state.state[0])


@dataclass(frozen=True)
class PredictionLog:
    """Outputs of :func:`predict_batch`, one row per input sample.

    Attributes:
        axis_names: Names of the estimator axes (``("x", "y")`` or ``("norm",)``).
        domain: ``"force"`` (estimates in N) or ``"coefficient"`` (unit 1).
        valid, contact, slip_detected: Boolean arrays, shape (n,).
        state: Foot state (:class:`SlipState` values), int8, shape (n,).
        axis_state: State per axis, int8, shape (n, n_axes).
        f_c, f_s, f_st, f_suf: Estimates after each sample, shape (n, n_axes).
    """

    axis_names: tuple[str, ...]
    domain: str
    valid: npt.NDArray[np.bool_]
    contact: npt.NDArray[np.bool_]
    slip_detected: npt.NDArray[np.bool_]
    state: npt.NDArray[np.int8]
    axis_state: npt.NDArray[np.int8]
    f_c: npt.NDArray[np.float64]
    f_s: npt.NDArray[np.float64]
    f_st: npt.NDArray[np.float64]
    f_suf: npt.NDArray[np.float64]

    @property
    def invalid_count(self) -> int:
        """Number of invalid samples."""
        return int(np.count_nonzero(~self.valid))


_SIGNAL_NAMES = ("fx", "fy", "fz", "ax", "ay", "ffx", "ffy", "mz", "rho")
_KERNEL_MODULE = "slipwalk.estimation.predictor_kernel"
#: Below this many samples :func:`predict_batch` runs the Python loop if the kernel is not
#: loaded yet: the break-even against numba's start-up, measured at 100 000-150 000.
KERNEL_MIN_SAMPLES = 100_000


def _signal_columns(signals: Mapping[str, npt.ArrayLike]) -> list[npt.NDArray[np.float64]]:
    """The arguments of ``update`` as arrays, in its order: float64, C-contiguous, writeable;
    an absent signal is NaN (``mz``: 0), as ``update``'s defaults."""
    given: dict[str, npt.NDArray[np.float64]] = {}
    n = -1
    for name in _SIGNAL_NAMES:
        if name in signals:
            arr = np.asarray(signals[name], dtype=np.float64)
            if arr.ndim != 1 or (n >= 0 and arr.shape[0] != n):
                raise ValueError(f"signal {name!r} must be 1-D and as long as the others")
            n = arr.shape[0]
            if not (arr.flags.c_contiguous and arr.flags.writeable):
                arr = arr.copy()  # one compiled signature for the kernel
            given[name] = arr
    if n < 0:
        raise ValueError("no signals given")
    return [
        given[name] if name in given else np.full(n, 0.0 if name == "mz" else math.nan)
        for name in _SIGNAL_NAMES
    ]


def predict_batch(config: EstimatorConfig, signals: Mapping[str, npt.ArrayLike]) -> PredictionLog:
    """Run :class:`FootSlipPredictor` over whole arrays (log replay), compiled.

    Args:
        config: The estimator configuration.
        signals: ``fx, fy, fz`` (N) and ``ax, ay`` (m/s^2), ``ffx, ffy`` (N) for the
            ``sole_force`` detector, and ``mz`` (N m, the sole's torsion about its centre of
            pressure, zero if absent) for ``torsion_radius > 0`` and ``rho`` (m, the
            sample's torsional friction radius, ``torsion_radius`` if absent); equal-length
            1-D arrays.

    Returns:
        The per-sample outputs; bit-identical to calling ``update`` sample by sample
        (:func:`predict_batch_reference`).

    A log shorter than :data:`KERNEL_MIN_SAMPLES` replays through ``update`` unless the
    kernel is already loaded in this process: numba's start-up (about 1 s) costs more than
    the Python loop takes for it. The bits are the same either way.

    Raises:
        ValueError: no signals, or signals not 1-D or of different lengths.
    """
    predictor = FootSlipPredictor(config)
    if _KERNEL_MODULE not in sys.modules:
        n = max((np.size(signals[name]) for name in _SIGNAL_NAMES if name in signals), default=0)
        if n < KERNEL_MIN_SAMPLES:
            return predictor.update_batch_reference(signals)
    return predictor.update_batch(signals)


def predict_batch_reference(
    config: EstimatorConfig, signals: Mapping[str, npt.ArrayLike]
) -> PredictionLog:
    """:func:`predict_batch` by calling ``update`` sample by sample: the slow, obvious
    reference of the compiled replay."""
    return FootSlipPredictor(config).update_batch_reference(signals)
