r"""Online friction estimation and slip prediction along one axis (paper, section 5).

Hashlamon, Gulhan, Ayit and Erbatur, "A novel method for slip prediction of walking biped
robots", Robotica 2015. The estimator is model-free: it tracks

* :math:`\hat F_s`, the static friction, as the largest friction force seen while sticking
  (Eq. 54);
* :math:`\hat F_c`, the Coulomb friction, the slip threshold: lowered to the friction force
  seen while slipping (Eq. 58), and raised when a sticking foot carries more than
  :math:`\hat F_c + \hat F_{st}` (Eq. 56);
* :math:`\hat F_{st} = \hat F_s - \hat F_c`, the Stribeck drop, measured at each slip (Eq. 60);
* :math:`F_{suf} = \hat F_c - F_{ms} \ge 0`, the sufficient friction (Eqs. 57, 61).

Prediction (Eq. 51, with the rule of section 6.2 that :math:`|F_t| \ge \hat F_c` is slipping)
compares the tangential force of sample k with the thresholds known before it,
:math:`\hat F_c(k-1)` and :math:`F_{suf}(k-1)`.

The same code works on forces (N) or on forces divided by the normal force (coefficients,
unit 1): the caller chooses what it feeds in.
"""

from __future__ import annotations

from enum import IntEnum

from slipwalk.estimation.config import FrictionPrior

__all__ = ["AxisFrictionEstimator", "SlipState", "classify"]


class SlipState(IntEnum):
    """Predicted state of a foot (or of one axis of it), Eq. 51."""

    NO_SLIP = 0
    TENDS_TO_SLIP = 1
    SLIPPING = 2

    @property
    def label(self) -> str:
        """Lower-case name used in logs: ``no_slip``, ``tends_to_slip``, ``slipping``."""
        return self.name.lower()


_NO_SLIP = int(SlipState.NO_SLIP)
_TENDS = int(SlipState.TENDS_TO_SLIP)
_SLIPPING = int(SlipState.SLIPPING)


def classify(f_t_abs: float, f_c_prev: float, f_suf_prev: float, slip_detected: bool) -> int:
    r"""Eq. 51 with section 6.2: the state of one sample of a foot in contact.

    Args:
        f_t_abs: :math:`|F_t(k)|`, the tangential force magnitude (N or 1).
        f_c_prev: :math:`\hat F_c(k-1)`.
        f_suf_prev: :math:`F_{suf}(k-1)`.
        slip_detected: Step 3's detector fired for this sample.

    Returns:
        ``SLIPPING`` if the detector fired or :math:`|F_t| \ge \hat F_c`;
        ``TENDS_TO_SLIP`` if :math:`F_{suf} < |F_t| < \hat F_c`; else ``NO_SLIP``.
    """
    if slip_detected or f_t_abs >= f_c_prev:
        return _SLIPPING
    if f_t_abs > f_suf_prev:
        return _TENDS
    return _NO_SLIP


class AxisFrictionEstimator:
    r"""Steps 1-7 of section 5.2 (Eqs. 52-62) for one axis of one foot.

    Attributes:
        f_c: :math:`\hat F_c`, Coulomb friction estimate (N or 1).
        f_s: :math:`\hat F_s`, static friction estimate.
        f_st: :math:`\hat F_{st}`, Stribeck friction estimate, :math:`\ge 0`.
        f_suf: :math:`F_{suf}`, sufficient friction, :math:`\ge 0`.
        margin: :math:`F_{ms}`, the safety margin.
        margin_share: The margin's cap as a share of :math:`\hat F_c` (extension; 1: none).
    """

    __slots__ = ("ceiling", "f_c", "f_s", "f_st", "f_suf", "margin", "margin_share")

    def __init__(self, prior: FrictionPrior) -> None:
        self.margin = prior.margin
        self.margin_share = prior.margin_share
        self.ceiling = max(prior.coulomb, prior.static)
        self.f_c = prior.coulomb
        self.f_s = prior.static
        self.f_st = prior.stribeck
        self.f_suf = self._sufficient(prior.coulomb)

    def _sufficient(self, f_c: float) -> float:
        r""":math:`F_{suf} = \hat F_c - \min(F_{ms}, s \hat F_c)` (Eqs. 57, 61), ``s`` the
        margin_share; with ``s = 1``, the paper's :math:`\max(\hat F_c - F_{ms}, 0)`."""
        cap = self.margin_share * f_c
        m = self.margin if self.margin < cap else cap
        f_suf = f_c - m
        return f_suf if f_suf > 0.0 else 0.0

    def reset(self, prior: FrictionPrior) -> None:
        """Step 1 again: back to the initial values."""
        self.__init__(prior)  # type: ignore[misc]

    def update_sticking(self, f_f: float) -> None:
        r"""Step 4, the foot in contact and not slipping: :math:`F_f = F_t` (Eq. 53).

        .. math::
            \hat F_s(k) &= \max(|F_f(k)|, |\hat F_s(k-1)|) && (54) \\
            \hat F_c(k) &= \min(\hat F_s(k), \hat F_c(k-1)) && (55) \\
            \hat F_c(k) &= ||F_f(k)| - \hat F_{st}(k-1)| \quad
                \text{if } |F_f(k)| > \hat F_c(k) + \hat F_{st}(k-1) && (56) \\
            F_{suf}(k) &= \max(\hat F_c(k) - F_{ms}, 0) && (57)
        """
        a = f_f if f_f >= 0.0 else -f_f
        f_s = self.f_s if self.f_s >= a else a
        f_c = f_s if f_s < self.f_c else self.f_c
        if a > f_c + self.f_st:
            f_c = abs(a - self.f_st)
        self.f_s = f_s
        self.f_c = f_c
        self.f_suf = self._sufficient(f_c)

    def update_slipping(self, f_f: float) -> None:
        r"""Step 5, the foot slipping; :math:`F_f` is the friction force (Eq. 5 or measured).

        .. math::
            \hat F_c(k) &= \min(|F_f(k)|, |\hat F_c(k-1)|) && (58) \\
            \hat F_s(k) &= \hat F_s(k-1) && (59) \\
            \hat F_{st}(k) &= \max(\hat F_s(k-1) - \hat F_c(k), 0) && (60) \\
            F_{suf}(k) &= \max(\hat F_c(k) - F_{ms}, 0) && (61)
        """
        a = f_f if f_f >= 0.0 else -f_f
        f_c = a if a < self.f_c else self.f_c
        f_st = self.f_s - f_c
        self.f_st = f_st if f_st > 0.0 else 0.0
        self.f_c = f_c
        self.f_suf = self._sufficient(f_c)

    def recover(self, amount: float) -> None:
        r"""Extension (not in the paper): raise :math:`\hat F_c` by ``amount``, up to the prior.

        Without it, a foot whose estimate fell on a slippery patch keeps it for ever: Eq. 56
        raises :math:`\hat F_c` only when the foot carries more than
        :math:`\hat F_c + \hat F_{st} = \hat F_s`, which a controller that trusts the
        estimate never asks for (lock-in). The recovery is the controller's doubt: each
        slip-free moment is weak evidence that the floor is better. :math:`\hat F_s` rises with
        it where it is lower (Eq. 55 would otherwise pull :math:`\hat F_c` back to it at the
        next sticking sample); :math:`\hat F_{st}` and :math:`F_{suf}` follow Eqs. 60 and 57.
        """
        if amount <= 0.0 or self.f_c >= self.ceiling:
            return
        self.raise_to(min(self.f_c + amount, self.ceiling))

    def raise_to(self, f_c: float) -> None:
        r""":math:`\hat F_c` set to ``f_c``, above its value (the extensions' raises: the
        recovery, a slip episode's correction); :math:`\hat F_s` rises with it where it is
        lower, :math:`\hat F_{st}` and :math:`F_{suf}` follow Eqs. 60 and 57."""
        self.f_c = f_c
        if self.f_s < f_c:
            self.f_s = f_c
        f_st = self.f_s - f_c
        self.f_st = f_st if f_st > 0.0 else 0.0
        self.f_suf = self._sufficient(f_c)
