"""The identification experiment's default figures, in a module of their own so that building the
``motioncard identify`` parser (every ``motioncard`` start) imports no numerics (scipy.signal alone
takes 2 s to import here, over a minute in the vcan VM)."""

DEFAULT_SECONDS = 20.0             # experiment length per axis, s
DEFAULT_MIN_FIT_PERCENT = 50.0     # least held-out validation fit to write a machine file, %
DEFAULT_MAX_FRF_DEVIATION = 0.02   # largest median departure from the measured frequency response (fraction)
