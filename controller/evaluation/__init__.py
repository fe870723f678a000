"""Evaluation: scoring scan reports against a simulated patient's ground truth (``truth.json``).

The only reader of the truth on the system's side of the sensing boundary; nothing here feeds a decision of a
scan. ``score`` compares one report with its phantom's truth; ``scans`` runs the held-out set end to end.
"""
