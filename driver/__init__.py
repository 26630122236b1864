"""The host side: bus access, protocol codec, MotionCard API, scheduler, MCAP recording and replay."""
