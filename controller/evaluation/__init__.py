"""Evaluation against ground truth: scoring a scan's report against its phantom's truth, and the same over a whole
simulated population (agreement statistics as the clinical studies report them).

- :mod:`~controller.evaluation.population` — the documented phantom population and its seeded sampler;
- :mod:`~controller.evaluation.statistics` — bias, MAD, Bland–Altman limits, ICC(2,1), share within 5°;
- :mod:`~controller.evaluation.phantom_scan` — one phantom: build it, scan it (one adapter), score it;
- :mod:`~controller.evaluation.runner` — the population on Ray, resumable, with a progress callback;
- :mod:`~controller.evaluation.plots` — Bland–Altman and measured-vs-true figures.

This package is the system side's only reader of ``truth.json`` (scoring, never a decision).
"""
