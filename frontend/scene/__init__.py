"""The live 3D scene (viser): arm, probe, touched surface, probe trace, current ultrasound frame.

``start_scene`` is what the backend's console mount (``backend.api.frontend``) calls the first time a browser
opens ``/scene/``.
"""

from frontend.scene.service import SceneService, start_scene

__all__ = ["SceneService", "start_scene"]
