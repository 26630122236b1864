"""motioncard: hardware-in-the-loop motion card emulator and driver for CNC feed drives.

The packages of the distribution:

* ``design``   offline control design and analysis (pure numerics)
* ``emulator`` the device side: servo-pack models and CAN nodes
* ``driver``   the host side: bus, protocol, MotionCard API, scheduler, logging
* ``motioncard`` the machine description, shared errors and the ``motioncard`` command
"""

from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("motioncard")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0+unknown"
