"""Pure computation about the patient and the images: phantom, ultrasound, detector, reconstruction, curvature.

No robot, no web: nothing here imports ``controller``, ``backend`` or ``frontend``.
"""
