"""Tomizuka's zero-phase-error tracking controller as a motioncard control case (tomizuka_zpetc.case)."""
