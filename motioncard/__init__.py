"""motioncard: hardware-in-the-loop motion card emulator and driver for CNC feed drives.

The packages of the distribution, bottom layer first (docs/architecture.md has the rules):

* ``machine``    the machine model, errors, the paper's published figures
* ``design``     offline control design and analysis (pure numerics)
* ``emulator``   the device side: servo-pack models and CAN nodes
* ``driver``     the host side: protocol, buses, MotionCard API, control loop, motion, recording, analysis
* ``motioncard`` the application: runs, the benchmark and the ``motioncard`` command
"""

from machine.version import __version__

__all__ = ["__version__"]
