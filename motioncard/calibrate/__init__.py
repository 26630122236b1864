"""``motioncard calibrate``: fit the emulator's unknowns so that the lockstep Table I matches the paper.

parameters.py   what is fitted, with the bounds a machine-tool engineer would call plausible and why
table.py        the 12 figures of Table I for many candidate machines at once (the batch simulator)
fit.py          the fit: scipy's differential evolution over those simulations, seeded, deterministic
twin_file.py    the calibrated machine file (the base file's text with the fitted values written in)
checks.py       the evidence that the fit is no accident: other radii, quadrant spikes (the paper's Fig. 6)
"""
