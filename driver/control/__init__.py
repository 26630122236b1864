"""The control loop: the 1 ms scheduler, the per-axis controller (cases A, B, C), runtime blocks, PID."""
