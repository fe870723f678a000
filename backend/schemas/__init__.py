"""Request and response bodies in the ``XCreate / XUpdate / XPublic`` style."""
