"""The live 3D scene (viser): arm, probe, touched surface, probe trace, current ultrasound frame.

It runs as its own process (``python -m frontend.scene --port N``), started and fed by the backend's console
mount (``backend.api.frontend``); see ``frontend.scene.service``.
"""
