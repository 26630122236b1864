"""The benchmarks behind ``motioncard bench``: real time and lockstep (realtime), the batch
simulator (batch), the live view's cost (live)."""
