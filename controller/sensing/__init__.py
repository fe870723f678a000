"""The sensing boundary, system side: what a real set-up measures of the patient, and nothing else.

- ``ultrasound`` — ``UltrasoundSource``: timestamped images from a scanner (simulated, OpenIGTLink, frame grabber);
- ``surface`` — ``DepthCamera`` and ``SurfaceSource``: the back as a point cloud, fitted into a smooth surface;
- ``region`` — ``ScanRegion``: where a person marked the sweep's start and end, and the scan frame S built from it;
- ``calibration`` — the probe's spatial and temporal calibration and the camera's extrinsic one (versioned records);
- ``poses`` — the probe's recent poses, so an image is placed where the probe was when it was taken.
"""
