"""Links to the lab's tools, over their own protocols.

- ``igtl`` — OpenIGTLink transport: a receiving client and a streaming server around ``pyigtl``'s message codec;
- ``slicer_stream`` — tracked frames out to 3D Slicer / SlicerIGT (IMAGE with its image-to-reference matrix, the
  probe pose as a TRANSFORM, the scan's state as a STRING).

This package knows nothing of scans or sensing: it takes arrays and matrices, so the sensing and scan packages can
use it without an import cycle.
"""
