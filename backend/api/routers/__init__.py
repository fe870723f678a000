"""One router per resource; each handler is a single service call."""
