"""lookaround_cli.core: small shared types below every other package (no imports from the package).

* :mod:`.robot`: the robot's planar state, its discrete actions and what an action did (the
  simulator moves the robot, the policy plans with them).
* :mod:`.detections`: :class:`~.detections.FrameDetections`, the detector's per-frame output
  (the detector writes it, the map and the labeller read it).
"""
