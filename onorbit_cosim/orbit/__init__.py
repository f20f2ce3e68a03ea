"""Orbital mechanics as plain functions on numpy arrays (no co-simulation code) and the three
orbit slaves: ``kepler`` (Kepler's equation), ``elements`` (elements <-> state, J2 rates,
two-body propagation), ``gravity`` (two-body + J2), ``frames`` (LVLH), ``simple_orbit``,
``sgp4_adaptor``, ``custom_path``; ``slave`` holds SimpleOrbitSlave, Sgp4OrbitSlave and
CustomPathSlave. Constants live in ``constants``."""
