"""Simulation: PyBullet worlds with mixed-friction floors, a SURALP-like biped (or Talos),
realistic sensors and ground truth (see ``sim/README.md``).

Modules, one concept each:

* :mod:`sim.config`: the ``[robot]``, ``[floor]``, ``[sensors]`` and ``[sim]`` sections;
* :mod:`sim.urdf`, :mod:`sim.urdf_import`, :mod:`sim.urdf_tree`: the generated biped's URDF,
  the adaptation of an existing URDF, and a small URDF reader;
* :mod:`sim.robot`: :class:`~sim.robot.RobotDescription`, what everyone knows of a robot;
* :mod:`sim.floor_layout`, :mod:`sim.floor`: patch geometry and the flush PyBullet floor;
* :mod:`sim.friction_emulation`: static/kinetic (Stribeck) friction on top of Coulomb;
* :mod:`sim.sensor_bank`, :mod:`sim.sensors`: measurement chains and physical sensor models;
* :mod:`sim.readings`: :class:`~sim.readings.SensorReading` and
  :class:`~sim.readings.GroundTruth`;
* :mod:`sim.world`: :class:`~sim.world.World`, built from configuration, stepped in torque;
* :mod:`sim.bench`: microseconds per physics step.

Importing :mod:`sim` does not import PyBullet (``sim.config`` stays light for the CLI).
"""

__all__: list[str] = []
