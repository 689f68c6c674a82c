r"""The filtered dynamic model: contact forces without accelerations (paper, section 4.3.3).

Section 4.3 of Hashlamon et al. 2015 computes the contact forces from the floating-base
dynamics (Eq. 13),

.. math::
    \bar F_E = J^\dagger \left( H_F \dot v + b_1 \right),

which needs the accelerations :math:`\dot v`. Section 4.3.3 avoids differentiating
velocities by filtering both sides with the first-order filter

.. math::
    Z(s) = \frac{K_F}{s + \lambda}, \qquad z(t) = K_F e^{-\lambda t}
    \qquad (41, 42)

and integrating the acceleration term by parts (Eqs. 44-47). With :math:`\xi = J^\dagger H`
for the velocities :math:`w` taken by parts and the remaining (measured) term
:math:`m = J^\dagger(H' \dot v' + b_1)`,

.. math::
    \langle \bar F_E \rangle_Z = K_F\, \xi w
        - \langle \dot\xi w \rangle_Z
        + \langle m \rangle_Z
        + \langle \xi w \rangle_{Z_2}
        - K_F e^{-\lambda t} \xi(0) w(0),
    \qquad Z_2(s) = -K_F \frac{\lambda}{s+\lambda} \quad (48, 50)

**Two corrections to the paper's Eq. 50**, both checked in ``tests/test_filtered_dynamics.py``:

* the :math:`Z_2` term enters with a **plus** sign. Integrating by parts,
  :math:`\frac{d}{d\tau} z(t-\tau) = -\dot z(t-\tau)`, so
  :math:`\int_0^t z(t-\tau)\xi\ddot\theta\,d\tau = K_F\xi\dot\theta
  - \int z\dot\xi\dot\theta + \int \dot z(t-\tau)\xi\dot\theta`; the paper's minus
  (Eqs. 45, 47, 50) doubles the term instead of cancelling it (for :math:`\xi = 1`,
  :math:`\dot\theta = t` it returns :math:`2\lambda t - 1 + e^{-\lambda t}` instead of
  the filtered acceleration :math:`1 - e^{-\lambda t}`);
* the paper assumes a start at rest (:math:`\dot\theta(0) = 0`); the boundary term
  :math:`-K_F e^{-\lambda t}\xi(0)w(0)` is kept here, so a filter started on a moving
  robot is exact too (the term decays with the filter's own time constant).

Discretization: each :math:`\langle\cdot\rangle_Z` is the exact response of :math:`Z` at
the sample period :math:`T` to an input averaged over the sample,
:math:`y_k = a y_{k-1} + \frac{K_F}{\lambda}(1-a)\,\frac{u_k + u_{k-1}}{2}` with
:math:`a = e^{-\lambda T}` and :math:`y_0 = 0` (the signal starts at the first sample), and
:math:`\dot\xi_k = (\xi_k - \xi_{k-1}) / T`, centred on the same half sample. The averaged
input makes the discrete Eq. 50 second order in :math:`T` (a held input, :math:`u_k` alone,
leaves a first-order error of about :math:`\lambda T / 2`, 3 % at 1 kHz and 60 rad/s).

The result is the filtered force :math:`\langle\bar F_E\rangle_Z`: the same low-pass
filter applied to the true force. With :math:`K_F = \lambda` (the paper's choice) its DC
gain is one.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

__all__ = ["FilteredDynamicsForce", "FirstOrderFilter"]

FloatArray = npt.NDArray[np.float64]


class FirstOrderFilter:
    r""":math:`Z(s) = K_F / (s + \lambda)` (Eq. 41) on a sampled vector signal.

    The input is taken as the average of consecutive samples over each period (see the
    module docstring); the first sample is t = 0, where the output is 0.

    Args:
        size: Length of the filtered vector.
        dt: Sample period T (s), > 0.
        cutoff: :math:`\lambda` (rad/s), > 0.
        gain: :math:`K_F` (1/s); ``None`` for :math:`K_F = \lambda` (unit DC gain).
    """

    def __init__(self, size: int, dt: float, cutoff: float, gain: float | None = None) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be a finite number > 0 s, got {dt}")
        if not (math.isfinite(cutoff) and cutoff > 0.0):
            raise ValueError(f"cutoff must be a finite number > 0 rad/s, got {cutoff}")
        self.gain = cutoff if gain is None else float(gain)
        if not math.isfinite(self.gain):
            raise ValueError(f"gain must be finite, got {gain}")
        self.cutoff = float(cutoff)
        self.decay = math.exp(-cutoff * dt)
        self.input_gain = self.gain / cutoff * (1.0 - self.decay)
        self.value = np.zeros(size)
        self._previous = np.zeros(size)
        self._started = False

    def reset(self) -> None:
        """Forget the history: the next sample is t = 0."""
        self.value[:] = 0.0
        self._started = False

    def update(self, u: FloatArray) -> FloatArray:
        """One sample: ``y_k = a y_{k-1} + (K_F/lambda)(1 - a)(u_k + u_{k-1})/2``.

        Returns ``y_k``, a buffer overwritten by the next call.
        """
        if self._started:
            self.value *= self.decay
            self.value += (0.5 * self.input_gain) * (u + self._previous)
        else:
            self._started = True
        self._previous[:] = u
        return self.value


class FilteredDynamicsForce:
    r"""Eq. 50 (with the corrections of the module docstring), one sample per :meth:`update`.

    Args:
        n_out: Rows of the force (for example 3 for a net force).
        n_vel: Velocities taken by parts (the columns of :math:`\xi`).
        dt: Sample period T (s).
        cutoff: Filter :math:`\lambda` (rad/s); the paper asks for a cut-off above the
            highest meaningful frequency of the measurements, and low enough to smooth them.
        gain: Filter :math:`K_F`; ``None`` for :math:`K_F = \lambda` (the paper's choice).
    """

    def __init__(
        self, n_out: int, n_vel: int, dt: float, cutoff: float, gain: float | None = None
    ) -> None:
        self.dt = float(dt)
        self._xi_dot_w = FirstOrderFilter(n_out, dt, cutoff, gain)  # <xi' w>_Z
        self._xi_w = FirstOrderFilter(n_out, dt, cutoff, gain)  # <xi w>_Z
        self._measured = FirstOrderFilter(n_out, dt, cutoff, gain)  # <m>_Z
        self.gain = self._xi_w.gain
        self.cutoff = self._xi_w.cutoff
        self._xi_prev = np.zeros((n_out, n_vel))
        self._initial = np.zeros(n_out)  # K_F xi(0) w(0) e^{-lambda t}
        self._started = False
        self.force = np.zeros(n_out)

    def reset(self) -> None:
        """Forget the history: the next sample is t = 0."""
        for f in (self._xi_dot_w, self._xi_w, self._measured):
            f.reset()
        self._initial[:] = 0.0
        self._started = False
        self.force[:] = 0.0

    def update(self, xi: FloatArray, velocity: FloatArray, measured: FloatArray) -> FloatArray:
        r"""The filtered force :math:`\langle\bar F_E\rangle_Z` at this sample.

        Args:
            xi: :math:`\xi = J^\dagger H` for the velocities taken by parts, (n_out, n_vel).
            velocity: Those velocities :math:`w`, (n_vel,).
            measured: The rest of Eq. 13's right-hand side, :math:`J^\dagger(H'\dot v' + b_1)`
                with accelerations that are measured (zero-size terms as zeros), (n_out,).

        Returns:
            The filtered force (n_out,), a buffer overwritten by the next call.
        """
        xi_w = xi @ velocity
        if not self._started:
            # t = 0: the boundary term -K_F xi(0) w(0) cancels K_F xi w exactly.
            self._xi_prev[:] = xi
            self._initial[:] = self.gain * xi_w
            self._started = True
        else:
            self._initial *= self._xi_w.decay
        xi_dot_w = ((xi - self._xi_prev) @ velocity) / self.dt
        self._xi_prev[:] = xi
        f = self.force
        np.multiply(self.gain, xi_w, out=f)
        f -= self._xi_dot_w.update(xi_dot_w)
        f += self._measured.update(measured)
        f -= self.cutoff * self._xi_w.update(xi_w)  # <xi w>_{Z2} = -lambda <xi w>_Z
        f -= self._initial
        return f
