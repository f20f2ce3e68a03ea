"""Per-link environment wrenches in the world frame F_g (paper Section 3.3, corrected).

- :mod:`.gravity`: exact (Encke/Battin) and linear differential gravity, J2 part,
  gravity-gradient torque; vectorised over links.
- :mod:`.environment`: atmospheric drag (Vallado's exponential atmosphere) and solar
  radiation pressure per link.
- :mod:`.slave`: :class:`~.slave.PerturbationSlave` (scenario type ``perturbation``).
- :mod:`.fmu`: the pythonfmu export of the slave (``PerturbationPy``, 32-link ports); the
  native (C) Perturbation FMU of the scenarios is :mod:`onorbit_cosim.fmu_build.perturbation`.
"""
