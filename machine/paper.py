"""Numbers published in Yeh & Sun (2013), Section IV: the known answers tests and reports compare to."""

import numpy as np

V_X_NUM = np.array([0.0, -0.00437948, 0.04225802, 0.09618655])
V_X_DEN = np.array([1.0, -0.88944678, 0.23980063, -0.19529895])
V_Y_NUM = np.array([0.0, -0.00141126, 0.04402946, 0.09340968])
V_Y_DEN = np.array([1.0, -0.83356582, -0.04295967, 0.03239339])

# Case B observer filters (the paper prints 0.024859747 for Q_x num[1]; every other entry has 8 digits)
Q_X_NUM = np.array([0.00497194, 0.024859747, 0.04971949, 0.04971949, 0.02485974, 0.00497194])
Q_X_DEN = np.array([1.0, -2.94719898, 3.23989221, -1.20983151, -0.4541163, 0.52748002, -0.14373367, 0.00883831])
Q_Y_NUM = np.array([0.00511975, 0.02559877, 0.05119755, 0.05119755, 0.02559877, 0.00511975])
Q_Y_DEN = np.array([1.0, -2.91517429, 3.16186245, -1.1599981, -0.41974012, 0.46329684, -0.11089379, 0.00293275])

# Table I: RMS (contour, tracking) errors in mm by (feed in mm/min, case)
TABLE_I = {
    (5000.0, "A"): (0.0242, 1.2028), (5000.0, "B"): (0.0145, 1.1750), (5000.0, "C"): (0.0041, 0.0052),
    (600.0, "A"): (0.0321, 0.2046), (600.0, "B"): (0.0016, 0.1521), (600.0, "C"): (0.0016, 0.0019),
}
