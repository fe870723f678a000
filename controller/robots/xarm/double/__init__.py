"""The system's side of the xArm hardware double: its wire format (``wire``) and the ``XArmSdk`` that speaks it
(``client.DoubleSdk``, what ``load_sdk`` returns for ``double://HOST:PORT``). The double itself is world side
(``controller.world.xarm_double``, run by ``sonospine sim xarm-double``). See docs/xarm.md.
"""
