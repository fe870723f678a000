"""Calibration procedures: each measures a sensor of the set-up and produces a new version of its stored record
(``controller.sensing.calibration``).

- ``temporal``: the image lag, correlating the probe's motion with the image's motion during a wiggle (as PLUS).
- ``spatial``: the lateral pixel spacing from the same wiggle (a fixed target seen from moving probe poses).
- ``probe``: both from one recorded wiggle (``wiggle`` drives and records it), as a new ``ProbeCalibration``.
- ``extrinsic``: the depth camera's ``T_robot_camera`` from fiducials touched with the probe tip.
- ``simulated``: the same procedures in the simulated world (probe placement, fiducials in the scene).
"""
