"""What the robot's software checks of each sensor sample (section ``[sensor_checks]``).

The gates bound the change of a sample between two ticks (see
:mod:`slipwalk.controller.sensor_guard`): a jump beyond the gate is held one tick and kept
only if the next sample confirms it. A gate must sit above what the signal really does in
one tick, or a clean walk is delayed by it; the defaults sit at twice the largest change seen
on clean walks of the SURALP-like robot (the default walk and the patch course at mu 0.05,
slipping), where that leaves a gate a glitch would trip. In this simulator the contact
impulses of a touch-down move the ankle F/T sensor by up to 11 kN and the sole sensors by
6.5 kN in one tick and the foot accelerometer from one saturation to the other, so their
gates are off (0) by default; a real sensor's bandwidth makes them useful there.
"""

from __future__ import annotations

from slipwalk.core.config import config_section, setting

__all__ = ["SensorChecksConfig"]


@config_section
class SensorChecksConfig:
    """Spike gates, dropout bridging and stuck-sensor detection of every sensor channel."""

    bridge_time: float = setting(
        0.05,
        unit="s",
        doc="how long a lost or gated sample may be replaced by its prediction before the "
        "sensor counts as invalid",
        gt=0.0,
    )
    stuck_time: float = setting(
        0.05,
        unit="s",
        doc="a sensor whose sample repeats bit for bit this long is stuck (invalid until it "
        "changes); 0: never (sensors without noise)",
        ge=0.0,
    )
    startup_samples: int = setting(
        2,
        unit="1",
        doc="readings of the robot at rest, beyond the first, that confirm the first reading's "
        "encoders and joint velocities before the walk is planned from them (an element "
        "beyond its gate of the readings' median takes the median); 0: the first reading as "
        "it is",
        ge=0,
        le=100,
    )
    gate_joint_position: float = setting(
        0.05, unit="rad", doc="spike gate of the joint encoders (per tick; 0: none)", ge=0.0
    )
    gate_joint_velocity: float = setting(
        20.0, unit="rad/s", doc="spike gate of the joint velocities (per tick; 0: none)", ge=0.0
    )
    gate_joint_velocity_vs_encoders: float = setting(
        2.0,
        unit="rad/s",
        doc="spike gate of the joint velocities against the encoders' difference over the "
        "tick, while both sample every tick (their noise: 0.14 rad/s; 0: none)",
        ge=0.0,
    )
    gate_imu_gyro: float = setting(
        1.0, unit="rad/s", doc="spike gate of the trunk rate gyro (per tick; 0: none)", ge=0.0
    )
    gate_imu_accelerometer: float = setting(
        150.0, unit="m/s^2", doc="spike gate of the trunk accelerometer (per tick; 0: none)", ge=0.0
    )
    gate_ankle_force: float = setting(
        0.0, unit="N", doc="spike gate of the ankle F/T forces (per tick; 0: none)", ge=0.0
    )
    gate_ankle_moment: float = setting(
        0.0, unit="N m", doc="spike gate of the ankle F/T moments (per tick; 0: none)", ge=0.0
    )
    gate_foot_accelerometer: float = setting(
        0.0, unit="m/s^2", doc="spike gate of the foot accelerometers (per tick; 0: none)", ge=0.0
    )
    gate_sole_force: float = setting(
        0.0, unit="N", doc="spike gate of the sole force sensors (per tick; 0: none)", ge=0.0
    )
