"""The paper's published numbers (one copy, in machine/paper.py)."""

from machine.paper import *  # noqa: F401,F403
from machine.paper import TABLE_I, V_X_DEN, V_X_NUM, V_Y_DEN, V_Y_NUM  # noqa: F401
