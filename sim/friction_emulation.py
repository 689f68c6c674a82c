r"""Static/kinetic friction emulation on top of PyBullet's Coulomb friction.

PyBullet has one friction coefficient per contact: no static/kinetic difference and no
Stribeck effect (a box starts and keeps sliding at the same mu). For the paper's static and
Stribeck estimates (sections 2 and 5, Fig. 2) to have a truth to be measured against, each
foot's coefficient is made a function of its sole's sliding speed v, set every tick before the
physics step:

.. math::
    \mu(v) = \mu_c + (\mu_s - \mu_c)\,e^{-(v/v_s)^2},\qquad \mu_s = r\,\mu_c,

where :math:`\mu_c` is the patch's (Coulomb) coefficient, r = ``static_ratio`` and
:math:`v_s` = ``stribeck_velocity``. As PyBullet multiplies the two bodies' coefficients, the
foot link's ``lateralFriction`` is set to the multiplier :math:`\mu(v)/\mu_c = 1 + (r - 1)
e^{-(v/v_s)^2}`, which holds on every patch. A sticking foot (v = 0) holds up to
:math:`\mu_s F_N`; once it breaks away the coefficient falls towards :math:`\mu_c`.

The speed is that of the previous tick (the step is explicit in v): at 1 kHz and v_s = 10 mm/s
the lag is one millisecond.
"""

from __future__ import annotations

import math

import pybullet as pb

from slipwalk.sim.config import StaticFrictionConfig

__all__ = ["StaticFrictionEmulation"]


class StaticFrictionEmulation:
    """The friction law of :class:`~slipwalk.sim.config.StaticFrictionConfig`.

    Attributes:
        config: The settings.
    """

    __slots__ = ("_r1", "_v_s", "config")

    def __init__(self, config: StaticFrictionConfig) -> None:
        self.config = config
        self._r1 = config.static_ratio - 1.0
        self._v_s = config.stribeck_velocity

    @property
    def enabled(self) -> bool:
        """The emulation is on."""
        return self.config.enabled

    def multiplier(self, sliding_speed: float) -> float:
        """mu(v) / mu_c (1) at sliding speed ``sliding_speed`` (m/s); 1 when disabled."""
        if not self.config.enabled:
            return 1.0
        u = sliding_speed / self._v_s
        return 1.0 + self._r1 * math.exp(-u * u)

    def coefficient(self, mu_coulomb: float, sliding_speed: float) -> float:
        """mu(v) (1) for a surface of Coulomb coefficient ``mu_coulomb``."""
        return mu_coulomb * self.multiplier(sliding_speed)

    def static_coefficient(self, mu_coulomb: float) -> float:
        """mu_s (1): ``static_ratio`` x mu_c when enabled, else mu_c."""
        return mu_coulomb * (self.config.static_ratio if self.config.enabled else 1.0)

    def apply(self, client: int, body: int, link: int, sliding_speed: float) -> float:
        """Set the friction multiplier of ``link`` for ``sliding_speed`` (m/s); returns it."""
        m = self.multiplier(sliding_speed)
        pb.changeDynamics(body, link, lateralFriction=m, physicsClientId=client)
        return m
