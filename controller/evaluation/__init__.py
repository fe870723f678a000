"""Evaluation: scoring scan reports against a simulated patient's ground truth (``truth.json``).

The only reader of the truth on the system's side of the sensing boundary; nothing here feeds a decision of a
scan. ``score`` compares one report with its phantom's truth; ``scans`` runs the held-out set end to end.

Over a whole simulated population (agreement statistics as the clinical studies report them):

- :mod:`~controller.evaluation.population` — the documented phantom population and its seeded sampler;
- :mod:`~controller.evaluation.statistics` — bias, MAD, Bland–Altman limits, ICC(2,1), share within 5°;
- :mod:`~controller.evaluation.phantom_scan` — one phantom: build it, scan it (one adapter), score it;
- :mod:`~controller.evaluation.runner` — the population on Ray, resumable, with a progress callback;
- :mod:`~controller.evaluation.summary`, :mod:`~controller.evaluation.plots` — the table and the figures;
- :mod:`~controller.evaluation.calibration` — the Cobb-equivalent's calibration fitted on a population.
"""
