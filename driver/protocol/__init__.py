"""Frame identifiers, the byte codec, the DBC description and bus load: the vocabulary both sides share.

The only part of the host side the emulator may import (docs/architecture.md).
"""
