"""One run end to end: the emulator process beside it (emulator_process) and the run itself, from
backend to log (runner)."""
