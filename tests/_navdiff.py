"""Differences between two navigation solutions (NED state rows [lat, lon, h, vN, vE, vD,
quat_nb]): the tests comparing frames or runs use these."""

import numpy as np

from irsfusion import earth


def pos_diff(a, b):
    """Distance (m) between the positions of each row, through ECEF."""
    ra = np.column_stack(earth.lla_to_ecef(a[:, 0], a[:, 1], a[:, 2]))
    rb = np.column_stack(earth.lla_to_ecef(b[:, 0], b[:, 1], b[:, 2]))
    return np.linalg.norm(ra - rb, axis=1)


def att_diff(a, b):
    """Angle (rad) of the rotation between the attitudes of each row (attitude.attitude_error)."""
    from irsfusion.attitude import attitude_error

    return np.linalg.norm(attitude_error(a[:, 6:10], b[:, 6:10])[0], axis=1)
