r"""Swing-foot trajectory: from the lift-off pose to the landing pose during single support.

World frame, z up, ground at ``ground_height``; the foot pose is that of the sole centre
(:class:`slipwalk.controller.footsteps.Footstep`), with roll = pitch = 0 throughout (the sole stays
parallel to the ground and lands flat).

Horizontal position and yaw: a quintic polynomial per coordinate, from position, velocity and
acceleration at its start to the landing pose with zero velocity and acceleration at
touch-down. At lift-off the start velocity and acceleration are zero too, so the profile is
the minimum-jerk :math:`p_0 + (p_1 - p_0)(10 s^3 - 15 s^4 + 6 s^5)`. For a coordinate over a
duration :math:`D`, from :math:`(p_0, v_0, a_0)` to :math:`(p_1, 0, 0)`:

.. math::
    p(\tau) = p_0 + v_0 \tau + \tfrac{a_0}{2} \tau^2 + k_3 \tau^3 + k_4 \tau^4 + k_5 \tau^5,

.. math::
    k_3 = \frac{20 \Delta - 12 v_0 D - 3 a_0 D^2}{2 D^3}, \quad
    k_4 = \frac{-30 \Delta + 16 v_0 D + 3 a_0 D^2}{2 D^4}, \quad
    k_5 = \frac{12 \Delta - 6 v_0 D - a_0 D^2}{2 D^5}, \quad \Delta = p_1 - p_0 .

Retargeting (:meth:`SwingTrajectory.retarget`) re-solves this quintic from the current
position, velocity and acceleration to the new landing pose over the remaining time, so the
foot stays C2 (position, velocity and acceleration continuous). The peak acceleration of a
late retarget grows like :math:`5.8 \, |\Delta| / D^2`: retarget early.

Height: :math:`z(s) = z_g + h \, 64 \, s^3 (1 - s)^3` with :math:`s` the swing progress: zero
velocity and acceleration at lift-off and touch-down (soft lift-off, flat landing with no
vertical speed) and the apex :math:`z_g + h` (``clearance``) exactly at mid-swing. The height
profile depends on time only, so retargeting never changes it.

Per call, :meth:`SwingTrajectory.evaluate` is Horner's rule on Python floats written into a
preallocated :class:`SwingSample` (a few microseconds).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from slipwalk.controller.footsteps import Footstep, wrap_angle
from slipwalk.core.errors import SlipwalkError
from slipwalk.core.feet import Side

__all__ = ["SwingError", "SwingSample", "SwingTrajectory", "quintic_coefficients"]

FloatArray = npt.NDArray[np.float64]


class SwingError(SlipwalkError, ValueError):
    """Bad arguments for a swing trajectory (the message names the value and the range)."""


def quintic_coefficients(
    p0: FloatArray, v0: FloatArray, a0: FloatArray, p1: FloatArray, duration: float
) -> FloatArray:
    """Coefficients (6, n) of the quintic from (p0, v0, a0) to (p1, 0, 0) over ``duration``.

    Row i multiplies :math:`\\tau^i`, :math:`\\tau` the time since the start (s).
    """
    D = duration
    delta = p1 - p0
    coefficients = np.empty((6, p0.shape[0]))
    coefficients[0] = p0
    coefficients[1] = v0
    coefficients[2] = 0.5 * a0
    coefficients[3] = (20.0 * delta - 12.0 * v0 * D - 3.0 * a0 * D * D) / (2.0 * D**3)
    coefficients[4] = (-30.0 * delta + 16.0 * v0 * D + 3.0 * a0 * D * D) / (2.0 * D**4)
    coefficients[5] = (12.0 * delta - 6.0 * v0 * D - a0 * D * D) / (2.0 * D**5)
    return coefficients


@dataclass(slots=True, eq=False)
class SwingSample:
    """Pose, velocity and acceleration of the swing sole at one time (world frame).

    Preallocated: :meth:`SwingTrajectory.evaluate` overwrites the instance it is given.

    Attributes:
        position_in_world: Sole centre (x, y, z) (m).
        yaw_in_world: Sole yaw (rad); roll = pitch = 0. An angle: during the swing it is
            continuous (the landing yaw is reached the short way, possibly beyond pi), before
            and after it is the plan's lift-off and landing yaw, which may differ from it by
            2 pi: compare yaws modulo 2 pi (or through rotation matrices).
        linear_velocity_in_world: (m/s), (3,).
        angular_velocity_in_world: (0, 0, yaw rate) (rad/s), (3,).
        linear_acceleration_in_world: (m/s^2), (3,).
        angular_acceleration_in_world: (0, 0, yaw acceleration) (rad/s^2), (3,).
        progress: Swing progress in [0, 1] (clipped outside the swing).
    """

    position_in_world: FloatArray
    yaw_in_world: float
    linear_velocity_in_world: FloatArray
    angular_velocity_in_world: FloatArray
    linear_acceleration_in_world: FloatArray
    angular_acceleration_in_world: FloatArray
    progress: float = 0.0

    @classmethod
    def zeros(cls) -> SwingSample:
        """A sample with every array zero."""
        return cls(np.zeros(3), 0.0, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))

    def copy(self) -> SwingSample:
        """An independent copy."""
        return SwingSample(
            self.position_in_world.copy(),
            self.yaw_in_world,
            self.linear_velocity_in_world.copy(),
            self.angular_velocity_in_world.copy(),
            self.linear_acceleration_in_world.copy(),
            self.angular_acceleration_in_world.copy(),
            self.progress,
        )


def _as_lists(coefficients: FloatArray) -> list[tuple[float, ...]]:
    """Per coordinate (column), its 6 coefficients as Python floats."""
    return [tuple(float(v) for v in coefficients[:, j]) for j in range(coefficients.shape[1])]


class SwingTrajectory:
    """Trajectory of one swing (see the module docstring).

    Args:
        liftoff: Lift-off pose of the sole (world).
        landing: Landing pose (world), same side; its yaw is reached the short way round.
        t_liftoff: Lift-off time (s).
        t_touchdown: Touch-down time (s), after ``t_liftoff``.
        clearance: Height of the apex above the ground (m), > 0.
        ground_height: z (m) of the ground under both poses.
        horizontal_share: Share of the swing in which x, y and yaw reach the landing pose
            (in (0, 1]); with less than 1 the foot comes down vertically at the end, so that
            a foot lagging its trajectory does not touch down with a horizontal velocity.

    Raises:
        SwingError: sides differ, non-positive duration or clearance, non-finite values.
    """

    def __init__(
        self,
        liftoff: Footstep,
        landing: Footstep,
        t_liftoff: float,
        t_touchdown: float,
        clearance: float,
        ground_height: float = 0.0,
        horizontal_share: float = 1.0,
    ) -> None:
        if not (math.isfinite(horizontal_share) and 0.0 < horizontal_share <= 1.0):
            raise SwingError(f"horizontal_share = {horizontal_share!r}: must be in (0, 1]")
        if liftoff.side != landing.side:
            raise SwingError(
                f"lift-off foot {liftoff.side!r} and landing foot {landing.side!r} differ"
            )
        for name, value in (
            ("t_liftoff", t_liftoff),
            ("t_touchdown", t_touchdown),
            ("ground_height", ground_height),
        ):
            if not math.isfinite(value):
                raise SwingError(f"{name} = {value!r}: must be finite")
        if not t_touchdown > t_liftoff:
            raise SwingError(
                f"t_touchdown = {t_touchdown!r} s: must be later than t_liftoff = {t_liftoff!r} s"
            )
        if not (math.isfinite(clearance) and clearance > 0.0):
            raise SwingError(f"clearance = {clearance!r}: must be a positive height in m")
        self._side: Side = liftoff.side
        self._liftoff = liftoff
        self._landing = landing
        self._t0 = float(t_liftoff)
        self._t1 = float(t_touchdown)
        self._duration = self._t1 - self._t0
        self._t_xy = self._t0 + horizontal_share * self._duration
        self._clearance = float(clearance)
        self._ground = float(ground_height)
        self._segment_starts: list[float] = []
        self._segments: list[FloatArray] = []
        self._segment_lists: list[list[tuple[float, ...]]] = []
        self._plan_from_liftoff(landing)

    def _plan_from_liftoff(self, landing: Footstep) -> None:
        start = np.array(
            [self._liftoff.x_in_world, self._liftoff.y_in_world, self._liftoff.yaw_in_world]
        )
        coefficients = quintic_coefficients(
            start,
            np.zeros(3),
            np.zeros(3),
            self._target(landing, float(start[2])),
            self._t_xy - self._t0,
        )
        self._segment_starts = [self._t0]
        self._segments = [coefficients]
        self._segment_lists = [_as_lists(coefficients)]

    @staticmethod
    def _target(landing: Footstep, reference_yaw: float) -> FloatArray:
        yaw = reference_yaw + wrap_angle(landing.yaw_in_world - reference_yaw)
        return np.array([landing.x_in_world, landing.y_in_world, yaw])

    @property
    def side(self) -> Side:
        """The swing foot."""
        return self._side

    @property
    def liftoff(self) -> Footstep:
        """Lift-off pose."""
        return self._liftoff

    @property
    def landing(self) -> Footstep:
        """Current landing pose (after any retarget)."""
        return self._landing

    @property
    def t_liftoff(self) -> float:
        """Lift-off time (s)."""
        return self._t0

    @property
    def t_touchdown(self) -> float:
        """Touch-down time (s)."""
        return self._t1

    @property
    def clearance(self) -> float:
        """Apex height above the ground (m)."""
        return self._clearance

    def _horizontal(self, t: float) -> tuple[list[float], list[float], list[float]]:
        """x, y, yaw; their rates; their accelerations at ``t`` (Horner, Python floats)."""
        if t > self._t_xy:
            t = self._t_xy  # the horizontal motion is over: at rest on the landing pose
        i = bisect.bisect_right(self._segment_starts, t) - 1
        if i < 0:
            i = 0
        tau = t - self._segment_starts[i]
        position: list[float] = []
        velocity: list[float] = []
        acceleration: list[float] = []
        for k0, k1, k2, k3, k4, k5 in self._segment_lists[i]:
            position.append(k0 + tau * (k1 + tau * (k2 + tau * (k3 + tau * (k4 + tau * k5)))))
            velocity.append(
                k1 + tau * (2.0 * k2 + tau * (3.0 * k3 + tau * (4.0 * k4 + tau * 5.0 * k5)))
            )
            acceleration.append(2.0 * k2 + tau * (6.0 * k3 + tau * (12.0 * k4 + tau * 20.0 * k5)))
        return position, velocity, acceleration

    def horizontal_state_at(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(x, y, yaw), their rates and their accelerations at ``t`` in the swing (new
        arrays; the polynomial is evaluated as is, also outside the swing)."""
        position, velocity, acceleration = self._horizontal(t)
        return np.array(position), np.array(velocity), np.array(acceleration)

    def evaluate(self, t: float, out: SwingSample | None = None) -> SwingSample:
        """Pose, velocity and acceleration at ``t`` (s), written into ``out``.

        Before lift-off: the lift-off pose at rest; after touch-down: the landing pose at
        rest.
        """
        sample = SwingSample.zeros() if out is None else out
        if t <= self._t0 or t >= self._t1:
            pose = self._liftoff if t <= self._t0 else self._landing
            sample.position_in_world[:] = (pose.x_in_world, pose.y_in_world, self._ground)
            sample.yaw_in_world = pose.yaw_in_world
            sample.linear_velocity_in_world[:] = 0.0
            sample.angular_velocity_in_world[:] = 0.0
            sample.linear_acceleration_in_world[:] = 0.0
            sample.angular_acceleration_in_world[:] = 0.0
            sample.progress = 0.0 if t <= self._t0 else 1.0
            return sample
        T = self._duration
        s = (t - self._t0) / T
        sr = s * (1.0 - s)
        h = self._clearance
        (x, y, yaw), (vx, vy, vyaw), (ax, ay, ayaw) = self._horizontal(t)
        if t > self._t_xy:
            vx = vy = vyaw = ax = ay = ayaw = 0.0
        position = sample.position_in_world
        position[0] = x
        position[1] = y
        position[2] = self._ground + 64.0 * h * sr * sr * sr
        sample.yaw_in_world = yaw
        velocity = sample.linear_velocity_in_world
        velocity[0] = vx
        velocity[1] = vy
        velocity[2] = 192.0 * h * sr * sr * (1.0 - 2.0 * s) / T
        angular_velocity = sample.angular_velocity_in_world
        angular_velocity[0] = 0.0
        angular_velocity[1] = 0.0
        angular_velocity[2] = vyaw
        acceleration = sample.linear_acceleration_in_world
        acceleration[0] = ax
        acceleration[1] = ay
        acceleration[2] = 384.0 * h * sr * (5.0 * s * s - 5.0 * s + 1.0) / (T * T)
        angular_acceleration = sample.angular_acceleration_in_world
        angular_acceleration[0] = 0.0
        angular_acceleration[1] = 0.0
        angular_acceleration[2] = ayaw
        sample.progress = s
        return sample

    def retarget(self, t_now: float, landing: Footstep) -> None:
        """Land on ``landing`` instead, re-solving x, y, yaw from their state at ``t_now``.

        Before lift-off the whole swing is re-planned; during the swing the new quintic
        starts from the current position, velocity and acceleration (C2).

        Raises:
            SwingError: ``t_now`` at or after touch-down, or ``landing`` is the other foot.
        """
        if landing.side != self._side:
            raise SwingError(f"retarget: landing side {landing.side!r} is not {self._side!r}")
        if not (math.isfinite(t_now) and t_now < self._t1):
            raise SwingError(
                f"retarget at t = {t_now!r} s: the swing ends at {self._t1:g} s; too late"
            )
        if t_now <= self._t0:
            self._plan_from_liftoff(landing)
        else:
            p, v, a = self.horizontal_state_at(t_now)
            if t_now >= self._t_xy:  # the horizontal part is over: finish it by touch-down
                self._t_xy = self._t1
            coefficients = quintic_coefficients(
                p, v, a, self._target(landing, float(p[2])), self._t_xy - t_now
            )
            i = bisect.bisect_right(self._segment_starts, t_now)
            self._segment_starts = [*self._segment_starts[:i], float(t_now)]
            self._segments = [*self._segments[:i], coefficients]
            self._segment_lists = [*self._segment_lists[:i], _as_lists(coefficients)]
        self._landing = landing
