"""Offline control design and analysis (pure numerics: numpy and scipy, no I/O libraries).

Entry point: ``design.machine_design.design_machine``. Coefficient order: ``design.poly``.
The timing contract: ``design.timing``.
"""
