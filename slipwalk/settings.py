"""The root configuration: one section per component, as in the TOML files under configs/.

A file may hold any subset of the sections; what it leaves out keeps its defaults. Files may
``include = ["other.toml", ...]`` (paths relative to the including file), merged in order
before the including file's own keys. Scenarios (``configs/scenarios/*.toml``) include a
robot, a floor, a gait, sensors and the rest, then override what they need.
"""

from __future__ import annotations

from slipwalk.controller.config import ControllerConfig
from slipwalk.controller.gait_config import GaitConfig
from slipwalk.controller.reactions_config import ReactionsConfig
from slipwalk.controller.sensor_checks_config import SensorChecksConfig
from slipwalk.core.config import config_section, setting
from slipwalk.core.errors import FieldError
from slipwalk.course_config import CourseConfig
from slipwalk.estimation.config import EstimatorConfig, LogConfig
from slipwalk.estimation.state_config import AttitudeConfig, ComEstimatorConfig
from slipwalk.metrics_config import MetricsConfig
from slipwalk.run_config import RunConfig
from slipwalk.sim.config import FloorConfig, RobotConfig, SensorsConfig, SimConfig

__all__ = ["Settings"]


@config_section
class Settings:
    """Every section of a slipwalk configuration."""

    estimator: EstimatorConfig = setting(
        default_factory=EstimatorConfig, unit="-", doc="slip predictor (paper, sections 4-5)"
    )
    log: LogConfig = setting(
        default_factory=LogConfig, unit="-", doc="mapping of a recorded log (slipwalk estimate)"
    )
    attitude: AttitudeConfig = setting(
        default_factory=AttitudeConfig, unit="-", doc="IMU attitude estimation (section 4.3.1)"
    )
    com_estimator: ComEstimatorConfig = setting(
        default_factory=ComEstimatorConfig,
        unit="-",
        doc="CoM adaptive Kalman filter (section 4.3.2)",
    )
    robot: RobotConfig = setting(default_factory=RobotConfig, unit="-", doc="the robot")
    floor: FloorConfig = setting(default_factory=FloorConfig, unit="-", doc="the floor")
    sensors: SensorsConfig = setting(default_factory=SensorsConfig, unit="-", doc="sensors")
    sim: SimConfig = setting(default_factory=SimConfig, unit="-", doc="the physics simulation")
    gait: GaitConfig = setting(default_factory=GaitConfig, unit="-", doc="the walk")
    controller: ControllerConfig = setting(
        default_factory=ControllerConfig, unit="-", doc="whole-body controller"
    )
    sensor_checks: SensorChecksConfig = setting(
        default_factory=SensorChecksConfig,
        unit="-",
        doc="spike gates, dropout bridging and stuck-sensor detection on the robot",
    )
    reactions: ReactionsConfig = setting(
        default_factory=ReactionsConfig, unit="-", doc="what the walker does with the predictor"
    )
    run: RunConfig = setting(default_factory=RunConfig, unit="-", doc="one closed-loop run")
    metrics: MetricsConfig = setting(
        default_factory=MetricsConfig, unit="-", doc="slip events and prediction metrics"
    )
    course: CourseConfig = setting(
        default_factory=CourseConfig, unit="-", doc="what a course's mu grid varies"
    )

    def _check(self) -> None:
        # One gravity, one sample period, one CoM height: sections that repeat them must agree
        # (the simulator's and the gait's are the reference).
        for key, value, reference, name in (
            ("gait.gravity", self.gait.gravity, self.sim.gravity, "sim.gravity"),
            ("attitude.gravity", self.attitude.gravity, self.sim.gravity, "sim.gravity"),
            ("com_estimator.gravity", self.com_estimator.gravity, self.sim.gravity, "sim.gravity"),
            ("gait.dt_control", self.gait.dt_control, self.sim.dt_physics, "sim.dt_physics"),
            ("attitude.dt", self.attitude.dt, self.sim.dt_physics, "sim.dt_physics"),
            ("com_estimator.dt", self.com_estimator.dt, self.sim.dt_physics, "sim.dt_physics"),
        ):
            if abs(value - reference) > 1e-12 * max(1.0, abs(reference)):
                raise FieldError(key, value, f"{reference:g}, the value of {name}")
        # The CoM filter's LIPM height is the gait's when it runs in the walk (a run folder
        # written before it existed, or for a log replay, may hold another).
        c = self.controller
        com_filter = c.base_state == "com_filter" or c.log_com_filter
        height, gait_height = self.com_estimator.com_height, self.gait.com_height
        if com_filter and abs(height - gait_height) > 1e-12 * max(1.0, gait_height):
            raise FieldError(
                "com_estimator.com_height",
                height,
                f"{gait_height:g}, the value of gait.com_height (the CoM filter runs in the walk)",
            )
        if self.reactions.mode == "slip_aware" and self.estimator.domain != "coefficient":
            raise FieldError(
                "estimator.domain",
                self.estimator.domain,
                '"coefficient" when reactions.mode = "slip_aware" (the QP needs a friction '
                "coefficient, not a force that changes with the load)",
            )
