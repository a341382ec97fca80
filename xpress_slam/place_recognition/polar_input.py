"""The polar image every baseline starts from: the frame resampled about the own ship, blind zone zeroed."""

from __future__ import annotations

import numpy as np

from ..radar.polar import cartesian_to_polar
from ..types import RadarFrame


def frame_polar(frame: RadarFrame, n_azimuth: int, mask_blind_zone: bool = True) -> tuple[np.ndarray, int]:
    """(polar float32 (n_azimuth, n_range), index of the first range bin outside the blind zone).

    The range axis keeps the Cartesian resolution and ends at the inscribed circle of the image or
    the radar's maximum range, whichever is nearer.
    """
    image = np.asarray(frame.image)
    res = float(frame.settings.resolution_m)
    max_range_m = min(image.shape[0] / 2.0 * res, float(frame.settings.max_range_m))
    polar = cartesian_to_polar(image, res, n_azimuth=n_azimuth, max_range_m=max_range_m).astype(np.float32)
    first = 0
    if mask_blind_zone:
        bin_m = max_range_m / polar.shape[1]
        first = min(polar.shape[1], int(np.ceil(frame.settings.min_range_m / bin_m - 0.5)))
        polar[:, :first] = 0.0
    return polar, first
