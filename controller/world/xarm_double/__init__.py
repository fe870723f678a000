"""The xArm 6 controller box (and its FT300) as a hardware double: the world side of ``sonospine sim xarm-double``.

``box.ControllerBox`` is what the box does with the SDK's calls, over the PyBullet arm; ``server.XArmDouble`` runs
its physics in real time and serves the calls over the wire of ``controller.robots.xarm.double``; ``ft300_pty``
streams the FT300's frames on a pseudo-terminal. The system reaches it only through ``DoubleSdk`` and a serial
port, as it would reach the real box. See docs/xarm.md.
"""
