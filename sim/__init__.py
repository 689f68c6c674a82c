"""Simulation: PyBullet worlds with mixed-friction floors, a SURALP-like biped (or Talos),
realistic sensors and ground truth (see ``sim/README.md``).

Modules, one concept each:

* :mod:`slipwalk.sim.config`: the ``[robot]``, ``[floor]``, ``[sensors]`` and ``[sim]`` sections;
* :mod:`slipwalk.sim.urdf`, :mod:`slipwalk.sim.urdf_import`, :mod:`slipwalk.sim.urdf_tree`: the
  generated biped's URDF, the adaptation of an existing URDF, and a small URDF reader;
* :mod:`slipwalk.sim.robot`: :class:`~slipwalk.sim.robot.RobotDescription`, what everyone knows of a
  robot;
* :mod:`slipwalk.sim.floor_layout`, :mod:`slipwalk.sim.floor`: patch geometry and the flush PyBullet
  floor;
* :mod:`slipwalk.sim.friction_emulation`: static/kinetic (Stribeck) friction on top of Coulomb;
* :mod:`slipwalk.sim.sensor_bank`, :mod:`slipwalk.sim.sensors`: measurement chains and physical
  sensor models;
* :mod:`slipwalk.sim.readings`: :class:`~slipwalk.sim.readings.SensorReading` and
  :class:`~slipwalk.sim.readings.GroundTruth`;
* :mod:`slipwalk.sim.world`: :class:`~slipwalk.sim.world.World`, built from configuration, stepped
  in torque;
* :mod:`slipwalk.sim.bench`: microseconds per physics step.

Importing :mod:`sim` does not import PyBullet (``slipwalk.sim.config`` stays light for the CLI).
"""

__all__: list[str] = []
