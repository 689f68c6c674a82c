"""Configuration of the simulator: sections ``[robot]``, ``[floor]``, ``[sensors]`` and ``[sim]``.

Every field carries its unit, a description and its range (see :mod:`slipwalk.core.config`); rules
that involve several fields are checked in ``_check`` and raise
:class:`~slipwalk.core.errors.FieldError` naming the key (``patches[2].x_max``), which the loader
turns into a :class:`~slipwalk.core.errors.ConfigError` naming the file and the full key
(``floor.patches[2].x_max``).

Frames: the world frame has x forward (the walking direction), y to the left and z up; the
floor's top face is the plane z = 0. A foot (sole) frame sits at the centre of the sole, x
forward, z up (normal to the sole).

Defaults: the robot is the SURALP-like biped of the paper's Table I (upper leg 0.280 m, lower
leg 0.270 m, sole to ankle 0.124 m, foot 0.240 m x 0.150 m, 114 kg).
"""

from __future__ import annotations

from typing import Literal

from slipwalk.core.config import config_section, setting
from slipwalk.core.errors import FieldError

__all__ = [
    "BipedConfig",
    "ChannelConfig",
    "FaultConfig",
    "FloorConfig",
    "FloorGeneratorConfig",
    "PatchConfig",
    "RobotConfig",
    "SensorsConfig",
    "SimConfig",
    "StaticFrictionConfig",
    "UrdfRobotConfig",
]

RobotKind = Literal["generated", "urdf"]
GeneratorKind = Literal["none", "stripes", "checkerboard", "patchwork"]

#: Order of the six joints of one leg of the generated biped.
LEG_JOINTS = ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")


def _check_interval(key_max: str, lo: float, hi: float, what: str) -> None:
    if not hi > lo:
        raise FieldError(key_max, hi, f"a number > {lo:g}: {what} must not be empty")


# --------------------------------------------------------------------------------------------
# [robot]
# --------------------------------------------------------------------------------------------


@config_section
class BipedConfig:
    """Geometry, masses and limits of the generated SURALP-like biped (``[robot.biped]``).

    Leg joint tuples are given for the LEFT leg in the order hip_yaw, hip_roll, hip_pitch,
    knee, ankle_pitch, ankle_roll; the right leg mirrors them (yaw and roll negated, their
    limits swapped and negated). Joint axes: yaw about z, roll about x, pitch about y (x
    forward, z up, at the zero configuration all frames are parallel to the trunk's); a
    positive knee angle bends the knee, a negative hip pitch swings the leg forward.

    The trunk's mass (arms and head lumped in) is ``total_mass`` minus every other link.
    """

    upper_leg_length: float = setting(
        0.280, unit="m", doc="hip pitch axis to knee axis (Table I)", gt=0.05, le=2.0
    )
    lower_leg_length: float = setting(
        0.270, unit="m", doc="knee axis to ankle axis (Table I)", gt=0.05, le=2.0
    )
    sole_to_ankle: float = setting(
        0.124, unit="m", doc="sole to ankle axes, along the foot's z (Table I)", gt=0.02, le=0.5
    )
    foot_length: float = setting(0.240, unit="m", doc="sole length, x (Table I)", gt=0.02, le=1.0)
    foot_width: float = setting(0.150, unit="m", doc="sole width, y (Table I)", gt=0.02, le=1.0)
    sole_thickness: float = setting(
        0.030, unit="m", doc="thickness of the foot's collision box", gt=0.001, le=0.2
    )
    ankle_offset_x: float = setting(
        0.0,
        unit="m",
        doc="x of the sole centre relative to the ankle (foot frame)",
        ge=-0.2,
        le=0.2,
    )
    hip_width: float = setting(
        0.190, unit="m", doc="distance between the two hip joint centres, y", gt=0.0, le=1.0
    )
    hip_offset_z: float = setting(
        0.100,
        unit="m",
        doc="height of the trunk origin above the hip joint centres",
        ge=0.0,
        le=1.0,
    )
    trunk_size: tuple[float, float, float] = setting(
        (0.26, 0.36, 0.50), unit="m", doc="trunk box (x, y, z) with lumped arms and head", gt=0.0
    )
    trunk_box_z: float = setting(
        0.30, unit="m", doc="height of the trunk box centre above the trunk origin", ge=-1.0, le=2.0
    )
    trunk_com_z: float = setting(
        0.25,
        unit="m",
        doc="height of the trunk's centre of mass above the trunk origin",
        ge=-1.0,
        le=2.0,
    )
    imu_position: tuple[float, float, float] = setting(
        (0.0, 0.0, 0.15), unit="m", doc="IMU position in the trunk frame (axes parallel)"
    )
    total_mass: float = setting(
        114.0, unit="kg", doc="total mass; the trunk takes what the legs leave (Table I)", gt=0.0
    )
    hip_yaw_mass: float = setting(1.5, unit="kg", doc="hip yaw link mass, per leg", gt=0.0)
    hip_roll_mass: float = setting(2.5, unit="kg", doc="hip roll link mass, per leg", gt=0.0)
    thigh_mass: float = setting(7.5, unit="kg", doc="thigh (upper leg) mass, per leg", gt=0.0)
    shank_mass: float = setting(5.5, unit="kg", doc="shank (lower leg) mass, per leg", gt=0.0)
    ankle_mass: float = setting(
        1.0, unit="kg", doc="ankle link mass (between pitch and roll), per leg", gt=0.0
    )
    foot_mass: float = setting(
        2.0, unit="kg", doc="foot mass below the ankle F/T sensor, per foot (m_f, Eq. 4)", gt=0.0
    )
    frame_link_mass: float = setting(
        0.001,
        unit="kg",
        doc="mass of each frame link (sole frames, imu), counted in the total",
        gt=0.0,
        le=0.1,
    )
    leg_radius: float = setting(
        0.05, unit="m", doc="radius of the thigh and shank cylinders (inertia, collision)", gt=0.0
    )
    leg_collisions: bool = setting(
        True, unit="-", doc="give thighs, shanks and trunk collision shapes (self-collision is off)"
    )
    joint_lower: tuple[float, float, float, float, float, float] = setting(
        (-0.6, -0.35, -1.8, 0.0, -1.0, -0.5), unit="rad", doc="lower position limits, left leg"
    )
    joint_upper: tuple[float, float, float, float, float, float] = setting(
        (0.6, 0.6, 0.6, 2.4, 1.0, 0.5), unit="rad", doc="upper position limits, left leg"
    )
    torque_limits: tuple[float, float, float, float, float, float] = setting(
        (120.0, 250.0, 300.0, 300.0, 250.0, 150.0),
        unit="N m",
        doc="joint torque limits (both legs)",
        gt=0.0,
    )
    velocity_limits: tuple[float, float, float, float, float, float] = setting(
        (6.0, 6.0, 8.0, 8.0, 8.0, 8.0), unit="rad/s", doc="joint velocity limits (URDF)", gt=0.0
    )
    standing_pose: tuple[float, float, float, float, float, float] = setting(
        (0.0, 0.0, -0.35, 0.70, -0.35, 0.0),
        unit="rad",
        doc="standing joint positions, left leg (the right leg mirrors them)",
    )

    @property
    def leg_links_mass(self) -> float:
        """Mass of one leg's links, foot and sole frame included (kg)."""
        return (
            self.hip_yaw_mass
            + self.hip_roll_mass
            + self.thigh_mass
            + self.shank_mass
            + self.ankle_mass
            + self.foot_mass
            + self.frame_link_mass
        )

    @property
    def trunk_mass(self) -> float:
        """Mass of the trunk with lumped arms and head (kg): total minus legs and IMU frame."""
        return self.total_mass - 2.0 * self.leg_links_mass - self.frame_link_mass

    def _check(self) -> None:
        if self.trunk_mass <= 0.1 * self.total_mass:
            raise FieldError(
                "total_mass",
                self.total_mass,
                f"a number > {2.0 * self.leg_links_mass / 0.9:g}: the trunk takes the total "
                f"minus the legs ({2.0 * self.leg_links_mass:g} kg) and must keep >= 10 %",
            )
        for i, name in enumerate(LEG_JOINTS):
            lo, hi, q0 = self.joint_lower[i], self.joint_upper[i], self.standing_pose[i]
            if not hi > lo:
                raise FieldError(
                    f"joint_upper[{i}]", hi, f"a number > joint_lower[{i}] = {lo:g} ({name})"
                )
            if not lo <= q0 <= hi:
                raise FieldError(
                    f"standing_pose[{i}]",
                    q0,
                    f"a number in [{lo:g}, {hi:g}], the {name} limits",
                )
        if self.hip_width <= self.foot_width:
            raise FieldError(
                "hip_width",
                self.hip_width,
                f"a number > foot_width = {self.foot_width:g}: the feet would overlap",
            )
        if abs(self.ankle_offset_x) >= 0.5 * self.foot_length:
            raise FieldError(
                "ankle_offset_x",
                self.ankle_offset_x,
                f"a number in (-{0.5 * self.foot_length:g}, {0.5 * self.foot_length:g}): the "
                "ankle must be above the sole",
            )
        if self.sole_thickness >= self.sole_to_ankle:
            raise FieldError(
                "sole_thickness",
                self.sole_thickness,
                f"a number < sole_to_ankle = {self.sole_to_ankle:g}",
            )


@config_section
class UrdfRobotConfig:
    """A robot loaded from a URDF file (``[robot.urdf]``, used when ``robot.kind = "urdf"``).

    The loader writes a copy of the URDF with absolute mesh paths and fixed frames named
    ``left_foot``, ``right_foot`` (at the sole frames), ``trunk`` and ``imu`` added when the
    file does not have them, so that placo and pinocchio find the same names on every robot.
    """

    path: str = setting(
        "",
        unit="-",
        doc="URDF file: a path, or package://PKG/... resolved in ROS_PACKAGE_PATH and the "
        "installed example-robot-data (cmeel.prefix/share)",
    )
    joint_names: tuple[str, ...] = setting(
        (), unit="-", doc="actuated joints in order; empty: every movable joint, in file order"
    )
    foot_links: tuple[str, str] = setting(
        ("leg_left_6_link", "leg_right_6_link"),
        unit="-",
        doc="(left, right) foot bodies: the links below the ankle F/T sensor joints",
    )
    sole_frames: tuple[str, str] = setting(
        ("left_sole_link", "right_sole_link"),
        unit="-",
        doc="(left, right) links at the sole centres, z up, x forward",
    )
    sole_size: tuple[float, float] = setting(
        (0.21, 0.13), unit="m", doc="sole (length x, width y)", gt=0.0
    )
    trunk_link: str = setting("base_link", unit="-", doc="trunk link (root of the floating base)")
    imu_link: str = setting("imu_link", unit="-", doc="link of the trunk IMU")
    standing_joint_names: tuple[str, ...] = setting(
        (), unit="-", doc="joints of the standing pose; the others stand at 0"
    )
    standing_joint_positions: tuple[float, ...] = setting(
        (), unit="rad", doc="positions of standing_joint_names, in the same order"
    )
    torque_limits: tuple[float, ...] = setting(
        (),
        unit="N m",
        doc="torque limit per joint of joint_names; empty: the URDF's effort limits",
        gt=0.0,
    )
    frame_link_mass: float = setting(
        0.001,
        unit="kg",
        doc="mass of each frame link added (left_foot, right_foot, ...)",
        gt=0.0,
        le=0.1,
    )

    def _check(self) -> None:
        if len(self.standing_joint_positions) != len(self.standing_joint_names):
            raise FieldError(
                "standing_joint_positions",
                list(self.standing_joint_positions),
                f"a list of {len(self.standing_joint_names)} numbers, one per standing_joint_names",
            )
        if (
            self.torque_limits
            and self.joint_names
            and (len(self.torque_limits) != len(self.joint_names))
        ):
            raise FieldError(
                "torque_limits",
                list(self.torque_limits),
                f"a list of {len(self.joint_names)} numbers, one per joint_names, or empty",
            )


@config_section
class RobotConfig:
    """The robot (``[robot]``): the generated biped or a URDF file."""

    name: str = setting("suralp", unit="-", doc="name of the robot (file names, logs)")
    kind: RobotKind = setting(
        "generated",
        unit="-",
        doc='"generated": the biped of [robot.biped]; "urdf": the file of [robot.urdf]',
    )
    biped: BipedConfig = setting(
        default_factory=BipedConfig, unit="-", doc="generated SURALP-like biped"
    )
    urdf: UrdfRobotConfig = setting(
        default_factory=UrdfRobotConfig, unit="-", doc="robot loaded from a URDF file"
    )

    def _check(self) -> None:
        if not self.name or not all(c.isalnum() or c in "_-" for c in self.name):
            raise FieldError("name", self.name, "a non-empty name of letters, digits, _ and -")
        if self.kind == "urdf" and not self.urdf.path:
            raise FieldError("urdf.path", self.urdf.path, 'a URDF file path when kind = "urdf"')


# --------------------------------------------------------------------------------------------
# [floor]
# --------------------------------------------------------------------------------------------


@config_section
class PatchConfig:
    """A rectangle of the floor with its own friction coefficient (``[[floor.patches]]``)."""

    x_min: float = setting(unit="m", doc="lower x bound (world)")
    x_max: float = setting(unit="m", doc="upper x bound (world)")
    y_min: float = setting(unit="m", doc="lower y bound (world)")
    y_max: float = setting(unit="m", doc="upper y bound (world)")
    mu: float = setting(unit="1", doc="friction coefficient of the patch (Coulomb, mu_c)", ge=0.0)

    def _check(self) -> None:
        _check_interval("x_max", self.x_min, self.x_max, "a patch")
        _check_interval("y_max", self.y_min, self.y_max, "a patch")

    def describe(self) -> str:
        """The rectangle as text, for messages."""
        return f"[{self.x_min:g}, {self.x_max:g}] x [{self.y_min:g}, {self.y_max:g}]"


@config_section
class FloorGeneratorConfig:
    """Patches generated over a region (``[floor.generator]``).

    * ``stripes``: bands across the path (normal to x) of length ``cell_length``, spanning the
      region's y, their mu cycling through ``mu_values``;
    * ``checkerboard``: cells of ``cell_length`` x ``cell_width``, mu cycling through
      ``mu_values`` along x and y (two values give a checkerboard);
    * ``patchwork``: the region cut along x at random spacings, each column cut along y at
      random spacings (uniform in [0.5, 1.5] x the cell size), each cell's mu uniform in
      ``mu_range``; reproducible from ``seed``.
    """

    kind: GeneratorKind = setting(
        "none", unit="-", doc='"none", "stripes", "checkerboard" or "patchwork"'
    )
    x_range: tuple[float, float] = setting(
        (0.5, 6.0), unit="m", doc="region covered by the generated patches, x (world)"
    )
    y_range: tuple[float, float] = setting(
        (-1.0, 1.0), unit="m", doc="region covered by the generated patches, y (world)"
    )
    cell_length: float = setting(0.5, unit="m", doc="stripe / cell size along x", gt=0.01)
    cell_width: float = setting(0.5, unit="m", doc="cell size along y", gt=0.01)
    mu_values: tuple[float, ...] = setting(
        (0.3, 0.8),
        unit="1",
        doc="stripes and checkerboard: the mu cycled through",
        ge=0.0,
        min_length=1,
    )
    mu_range: tuple[float, float] = setting(
        (0.1, 0.9), unit="1", doc="patchwork: range of the uniform mu", ge=0.0
    )
    seed: int = setting(0, unit="-", doc="patchwork: seed of the random layout", ge=0)

    def _check(self) -> None:
        _check_interval("x_range[1]", self.x_range[0], self.x_range[1], "the region")
        _check_interval("y_range[1]", self.y_range[0], self.y_range[1], "the region")
        if self.mu_range[1] < self.mu_range[0]:
            raise FieldError(
                "mu_range[1]", self.mu_range[1], f"a number >= mu_range[0] = {self.mu_range[0]:g}"
            )


@config_section
class StaticFrictionConfig:
    r"""Static/kinetic friction emulation (``[floor.static_friction]``).

    PyBullet's friction is plain Coulomb with one coefficient. When enabled, each foot's
    friction multiplier is set every tick from its sole's sliding speed v:

    .. math:: \mu(v) = \mu_c + (\mu_s - \mu_c)\,e^{-(v/v_s)^2},\qquad \mu_s = r\,\mu_c

    with :math:`\mu_c` the patch's coefficient and r = ``static_ratio``.
    """

    enabled: bool = setting(False, unit="-", doc="emulate static friction and the Stribeck effect")
    static_ratio: float = setting(
        1.5,
        unit="1",
        doc="r = mu_s / mu_c, the static over the Coulomb coefficient",
        ge=1.0,
        le=10.0,
    )
    stribeck_velocity: float = setting(
        0.01, unit="m/s", doc="v_s, the Stribeck velocity", gt=0.0, le=10.0
    )


@config_section
class FloorConfig:
    """The floor (``[floor]``): a base of coefficient ``mu`` with rectangular patches.

    Every patch and the base around them are separate static boxes whose top faces are all at
    z = 0: patches are flush and a foot across two of them touches both. Patches may touch
    but not overlap, and lie inside the floor.
    """

    mu: float = setting(0.8, unit="1", doc="friction coefficient of the base floor", ge=0.0)
    x_range: tuple[float, float] = setting(
        (-2.0, 8.0), unit="m", doc="extent of the floor along x (world)"
    )
    y_range: tuple[float, float] = setting(
        (-2.0, 2.0), unit="m", doc="extent of the floor along y (world)"
    )
    thickness: float = setting(0.2, unit="m", doc="thickness of the floor boxes", gt=0.0)
    patches: tuple[PatchConfig, ...] = setting(
        (), unit="-", doc="rectangular patches, [[floor.patches]]"
    )
    generator: FloorGeneratorConfig = setting(
        default_factory=FloorGeneratorConfig, unit="-", doc="generated patches"
    )
    static_friction: StaticFrictionConfig = setting(
        default_factory=StaticFrictionConfig, unit="-", doc="static/kinetic emulation"
    )

    def _check(self) -> None:
        x0, x1 = self.x_range
        y0, y1 = self.y_range
        _check_interval("x_range[1]", x0, x1, "the floor")
        _check_interval("y_range[1]", y0, y1, "the floor")
        floor_text = f"[{x0:g}, {x1:g}] x [{y0:g}, {y1:g}]"
        for i, p in enumerate(self.patches):
            for key, value, lo, hi in (
                ("x_min", p.x_min, x0, x1),
                ("x_max", p.x_max, x0, x1),
                ("y_min", p.y_min, y0, y1),
                ("y_max", p.y_max, y0, y1),
            ):
                if not lo <= value <= hi:
                    raise FieldError(
                        f"patches[{i}].{key}",
                        value,
                        f"a number in [{lo:g}, {hi:g}]: a patch must lie inside the floor "
                        f"{floor_text} (floor.x_range, floor.y_range)",
                    )
        for j, q in enumerate(self.patches):
            for i in range(j):
                p = self.patches[i]
                if _overlap(p.x_min, p.x_max, q.x_min, q.x_max) and _overlap(
                    p.y_min, p.y_max, q.y_min, q.y_max
                ):
                    raise FieldError(
                        f"patches[{j}]",
                        q.describe(),
                        f"a patch that does not overlap patches[{i}] {p.describe()} "
                        "(patches may touch but not overlap)",
                    )
        g = self.generator
        if g.kind != "none":
            gx0, gx1 = g.x_range
            gy0, gy1 = g.y_range
            if not (x0 <= gx0 and gx1 <= x1 and y0 <= gy0 and gy1 <= y1):
                raise FieldError(
                    "generator.x_range",
                    f"[{gx0:g}, {gx1:g}] x [{gy0:g}, {gy1:g}]",
                    f"a region inside the floor {floor_text}",
                )
            for i, p in enumerate(self.patches):
                if _overlap(p.x_min, p.x_max, gx0, gx1) and _overlap(p.y_min, p.y_max, gy0, gy1):
                    raise FieldError(
                        f"patches[{i}]",
                        p.describe(),
                        f"a patch outside the generator's region [{gx0:g}, {gx1:g}] x "
                        f"[{gy0:g}, {gy1:g}] (generated patches fill it)",
                    )


def _overlap(a0: float, a1: float, b0: float, b1: float) -> bool:
    """Open intervals (a0, a1) and (b0, b1) intersect: touching ends do not overlap."""
    return a0 < b1 and b0 < a1


# --------------------------------------------------------------------------------------------
# [sensors]
# --------------------------------------------------------------------------------------------


@config_section
class FaultConfig:
    """Faults of one sensor channel (``[sensors.<channel>.faults]``), drawn per sample.

    Tuples hold one value for every axis, or one per axis.
    """

    dropout_probability: float = setting(
        0.0,
        unit="1",
        doc="probability that a sample is lost (reads NaN on every axis)",
        ge=0.0,
        le=1.0,
    )
    spike_probability: float = setting(
        0.0, unit="1", doc="probability, per axis and sample, of a spike", ge=0.0, le=1.0
    )
    spike_magnitude: tuple[float, ...] = setting(
        (0.0,),
        unit="sensor unit",
        doc="size of a spike (added with a random sign)",
        ge=0.0,
        min_length=1,
    )
    saturation: tuple[float, ...] = setting(
        (0.0,),
        unit="sensor unit",
        doc="readings are clipped to +-this; 0: no saturation",
        ge=0.0,
        min_length=1,
    )
    stuck_start: float = setting(
        0.0, unit="s", doc="time at which the sensor freezes on its last reading", ge=0.0
    )
    stuck_duration: float = setting(
        0.0, unit="s", doc="how long it stays frozen; 0: never stuck", ge=0.0
    )
    dead_sensors: tuple[int, ...] = setting(
        (),
        unit="-",
        doc="sensors of the channel that read NaN for the whole run: 0 the left foot's, "
        "1 the right's; 0 for the trunk IMU and the encoders (one sensor each)",
        ge=0,
    )


@config_section
class ChannelConfig:
    """One sensor channel (``[sensors.<channel>]``): rate, noise, bias and faults.

    The reading is held between samples. Tuples hold one value for every axis, or one per
    axis (6 for the F/T sensor: fx, fy, fz in N, mx, my, mz in N m; 3 for accelerometers,
    gyro and sole points; joints take one value).
    """

    rate: float = setting(
        1000.0, unit="Hz", doc="sample rate; the period is rounded to whole physics steps", gt=0.0
    )
    noise_std: tuple[float, ...] = setting(
        (0.0,),
        unit="sensor unit",
        doc="standard deviation of the white Gaussian noise",
        ge=0.0,
        min_length=1,
    )
    bias: tuple[float, ...] = setting(
        (0.0,), unit="sensor unit", doc="constant offset added to the reading", min_length=1
    )
    faults: FaultConfig = setting(default_factory=FaultConfig, unit="-", doc="faults")


def _channel(
    rate: float, noise: tuple[float, ...], bias: tuple[float, ...] = (0.0,), sat: float = 0.0
) -> ChannelConfig:
    return ChannelConfig(
        rate=rate, noise_std=noise, bias=bias, faults=FaultConfig(saturation=(sat,))
    )


_CHANNEL_DIMS = {
    "ankle_ft": 6,
    "foot_accelerometer": 3,
    "imu_accelerometer": 3,
    "imu_gyro": 3,
    "joint_position": 1,
    "joint_velocity": 1,
    "sole_force": 3,
}


#: Sensors per channel: one per foot, or one (the trunk IMU; the encoders as one group).
_CHANNEL_SENSORS = {
    "ankle_ft": 2,
    "foot_accelerometer": 2,
    "imu_accelerometer": 1,
    "imu_gyro": 1,
    "joint_position": 1,
    "joint_velocity": 1,
    "sole_force": 2,
}


@config_section
class SensorsConfig:
    """The robot's sensors (``[sensors]``); defaults are realistic, ``ideal.toml`` is exact.

    Sign conventions (see :mod:`slipwalk.sim.sensors`): the ankle F/T sensor reports the wrench the
    foot exerts on the leg, in the foot frame, moments about the ankle point (standing still:
    the ground's wrench minus the foot's weight, fz > 0 when loaded); accelerometers report
    the specific force a - g in their own frame (+9.81 m/s^2 on z at rest); the sole points
    report the force the floor exerts on the sole at each point, in the foot frame.
    """

    sole_points: tuple[tuple[float, float], ...] = setting(
        ((1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)),
        unit="1",
        doc="sole force sensor points (x, y) as fractions of the half sole length and width",
        ge=-1.0,
        le=1.0,
        min_length=1,
    )
    ankle_ft: ChannelConfig = setting(
        default_factory=lambda: _channel(1000.0, (1.0, 1.0, 1.5, 0.05, 0.05, 0.02)),
        unit="N, N m",
        doc="ankle 6-axis force/torque sensor, per foot",
    )
    foot_accelerometer: ChannelConfig = setting(
        default_factory=lambda: _channel(1000.0, (0.05,), sat=156.9),
        unit="m/s^2",
        doc="3-axis accelerometer on each foot",
    )
    imu_accelerometer: ChannelConfig = setting(
        default_factory=lambda: _channel(1000.0, (0.02,), sat=156.9),
        unit="m/s^2",
        doc="trunk IMU accelerometer",
    )
    imu_gyro: ChannelConfig = setting(
        default_factory=lambda: _channel(1000.0, (0.002,), sat=34.9),
        unit="rad/s",
        doc="trunk IMU rate gyro",
    )
    joint_position: ChannelConfig = setting(
        default_factory=lambda: _channel(1000.0, (1e-4,)),
        unit="rad",
        doc="joint encoders, position",
    )
    joint_velocity: ChannelConfig = setting(
        default_factory=lambda: _channel(1000.0, (0.01,)),
        unit="rad/s",
        doc="joint velocities",
    )
    sole_force: ChannelConfig = setting(
        default_factory=lambda: _channel(500.0, (1.0,)),
        unit="N",
        doc="sole contact-force sensors, 3-D force per point",
    )

    @classmethod
    def ideal(cls) -> SensorsConfig:
        """Exact sensors (``configs/sensors/ideal.toml``): 1 kHz, no noise, bias or fault."""
        return cls(
            ankle_ft=ChannelConfig(),
            foot_accelerometer=ChannelConfig(),
            imu_accelerometer=ChannelConfig(),
            imu_gyro=ChannelConfig(),
            joint_position=ChannelConfig(),
            joint_velocity=ChannelConfig(),
            sole_force=ChannelConfig(),
        )

    def channel(self, name: str) -> ChannelConfig:
        """The channel called ``name`` (a key of :data:`CHANNEL_DIMS`)."""
        channel: ChannelConfig = getattr(self, name)
        return channel

    def _check(self) -> None:
        for name, dim in _CHANNEL_DIMS.items():
            ch: ChannelConfig = getattr(self, name)
            for key, values in (
                ("noise_std", ch.noise_std),
                ("bias", ch.bias),
                ("faults.spike_magnitude", ch.faults.spike_magnitude),
                ("faults.saturation", ch.faults.saturation),
            ):
                if len(values) not in (1, dim):
                    allowed = "one number" if dim == 1 else f"one number, or {dim} (one per axis)"
                    raise FieldError(f"{name}.{key}", list(values), allowed)
            sensors = _CHANNEL_SENSORS[name]
            dead = ch.faults.dead_sensors
            if any(k >= sensors for k in dead) or len(set(dead)) != len(dead):
                allowed = "0 (left foot) and/or 1 (right foot), each once" if sensors == 2 else "0"
                raise FieldError(f"{name}.faults.dead_sensors", list(dead), allowed)
            sat = ch.faults.saturation
            bias = ch.bias
            for k in range(dim):
                s = sat[k if len(sat) > 1 else 0]
                b = bias[k if len(bias) > 1 else 0]
                if s > 0.0 and abs(b) >= s:
                    raise FieldError(
                        f"{name}.bias", list(bias), f"|bias| < the saturation {s:g} on each axis"
                    )


#: Channels of :class:`SensorsConfig` and the number of axes of one reading of each.
CHANNEL_DIMS = dict(_CHANNEL_DIMS)


# --------------------------------------------------------------------------------------------
# [sim]
# --------------------------------------------------------------------------------------------


@config_section
class SimConfig:
    """The physics engine and the episode (``[sim]``)."""

    dt_physics: float = setting(0.001, unit="s", doc="physics time step", gt=0.0, le=0.01)
    solver_iterations: int = setting(
        50, unit="1", doc="iterations of PyBullet's constraint solver", ge=1, le=1000
    )
    gravity: float = setting(9.81, unit="m/s^2", doc="gravity, along -z", ge=0.0, le=100.0)
    gui: bool = setting(False, unit="-", doc="open PyBullet's GUI (else DIRECT mode)")
    fall_min_trunk_height: float = setting(
        0.5, unit="m", doc="fallen when the trunk origin is lower than this", ge=0.0
    )
    fall_max_tilt: float = setting(
        0.8,
        unit="rad",
        doc="fallen when the trunk's z axis tilts more than this",
        gt=0.0,
        le=3.15,
    )
    initial_base_xy: tuple[float, float] = setting(
        (0.0, 0.0), unit="m", doc="position (x, y) of the trunk at reset (world)"
    )
    initial_yaw: float = setting(0.0, unit="rad", doc="heading of the robot at reset")
