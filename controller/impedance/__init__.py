"""Variable impedance learned from demonstrations (paper Section III).

demonstrations -> DTW alignment -> GMM/EM (14) -> GMR (15)–(17), orientation through exponential
coordinates (18) -> inverse covariances -> gains mapped into a safe range -> ``GainSchedule``.
"""
