"""Vision for visual servoing (paper Sections 4.4 and 5.3).

- :mod:`.camera`: synthetic pinhole camera rendering an ArUco marker (what is and is not
  modelled is listed there).
- :mod:`.aruco`: ArUco detection, marker pose (``solvePnP`` IPPE_SQUARE), the marker ->
  grasp chain ``r_T_p = r_T_c c_T_m m_T_p``.
- :mod:`.slave`: the ``camera`` slave (30 Hz, latency, hold on loss, saved frames).
- :mod:`.transforms`: 4x4 / 7-vector poses, quaternions ``[x, y, z, w]``, URDF rpy.
"""
