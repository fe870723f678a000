"""Browser console (static pages, live view) and the viser scene."""
