"""The device side: servo-pack and axis models, the CAN nodes, the emulator process."""
