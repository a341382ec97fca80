"""The initial guess of a turn's motion from its image and the previous turn's: yaw by polar
cross-correlation, translation by phase correlation. A part of the odometry, no I/O.

A ship yaws several degrees between turns, which moves echoes at 2-3 km by tens of metres, beyond
any correspondence distance ICP could keep; so the yaw comes from the circular cross-correlation of
consecutive polar images, the previous one re-centred on the predicted position (without the
re-centring a near coast abeam biases the yaw by degrees). The translation is the mean of constant
velocity and the phase correlation of the two frames (along a coast parallel to the track the
registration corrects only part of a wrong guess, so the guess's error matters). Both work on
downsampled images, each moved to the vessel frame at its stamp by its turn's motion
(``deskew.deskew_image``): a turn of the ship during the antenna's turn shears the image by up to a
degree, which would bias the correlation.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..geometry import se2
from ..radar.points import N_AZIMUTH
from ..radar.polar import cartesian_to_polar
from ..radar.rotation import RotationEstimate, azimuth_spectrum, rotation_from_spectra
from ..types import RadarFrame, RadarSettings
from .config import OdometryConfig
from .deskew import deskew_image, motion_per_turn

PRIOR_DESKEW_ROUNDS = 2
"""The current image is deskewed by the predicted motion, then by the motion its priors found."""

NO_MODEL_ROUNDS = 3
"""(translation, yaw) rounds without a motion model (first turn, after a gap): phase correlation decides."""

ROTATION_PRIOR = True
"""ICP's yaw is seeded by cross-correlating consecutive polar images, instead of the constant-velocity yaw."""
ROTATION_DOWNSAMPLE = 4
"""The image priors work on frames downsampled by this factor (area average): for speed; the azimuth
resolution (``radar.points.N_AZIMUTH``) is kept."""
ROTATION_RANGE_WEIGHTING = True
"""The yaw prior weights polar columns by range: far echoes pin the yaw best (a translation error moves
them least in bearing)."""
PRIOR_ITERATIONS = 1
"""(translation, yaw) rounds of prior refinement per frame once a motion model exists."""
TRANSLATION_MIN_RESPONSE = 0.05
"""Phase-correlation peak needed to use its translation (as the first step's guess, before a motion model
exists)."""


@dataclass
class PriorGuess:
    """The guess of one turn's motion since the previous turn."""

    delta: np.ndarray
    """3x3 SE(2) guessed motion since the previous turn's stamp."""
    yaw_rad: float
    """The polar cross-correlation's yaw since the previous turn, NaN when not available or not trusted."""
    peak_ratio: float
    image: np.ndarray | None
    """This turn's downsampled image as the priors saw it (deskewed by the guess where they deskew)."""
    raw: np.ndarray | None
    """The same image as recorded (None when the priors are off): what ``keep`` deskews for the next turn."""


class ImagePriors:
    """Yaw and translation priors between consecutive turns; keeps the last good turn's small image."""

    def __init__(self, config: OdometryConfig):
        self.config = config
        self.previous: np.ndarray | None = None
        """The last good turn's downsampled image, in the vessel frame at its stamp."""

    def guess(self, frame: RadarFrame, dt_s: float, predicted: np.ndarray, model_known: bool) -> PriorGuess:
        """The guessed motion from the previous good turn to ``frame``; ``predicted`` is the constant-velocity
        motion over ``dt_s``."""
        if not ROTATION_PRIOR:
            return PriorGuess(predicted.copy(), float("nan"), 0.0, None, None)
        small = self._downsampled(frame.image)
        prev = self.previous
        if prev is None or prev.shape != small.shape:
            return PriorGuess(predicted.copy(), float("nan"), 0.0, small, small)
        settings = frame.settings
        motion, image = predicted, small
        rounds = PRIOR_DESKEW_ROUNDS if model_known and settings.intra_scan_motion and dt_s > 0 else 1
        for _ in range(rounds):
            if rounds > 1:
                image = deskew_image(small, settings, motion_per_turn(motion, dt_s, settings.rotation_period_s))
            yaw, peak, translation = self._priors(prev, image, predicted, model_known, settings)
            motion = self._guess_delta(predicted, model_known, yaw, translation)
        return PriorGuess(motion, yaw, peak, image, small)

    def keep(self, guess: PriorGuess, per_turn: np.ndarray | None, settings: RadarSettings) -> None:
        """Keep this turn's image for the next turn's priors, deskewed by the turn's estimated motion."""
        if guess.image is None:
            return
        small = guess.raw
        if per_turn is not None and settings.intra_scan_motion:
            small = deskew_image(small, settings, per_turn)
        self.previous = small

    def forget(self) -> None:
        """The next turn's priors start afresh (no trusted previous image)."""
        self.previous = None

    # ------------------------------------------------------------------ the two correlations
    def _priors(self, prev: np.ndarray, small: np.ndarray, predicted: np.ndarray, model_known: bool,
                settings: RadarSettings) -> tuple[float, float, np.ndarray | None]:
        """(yaw prior or NaN when not trusted, its peak ratio, phase-correlation translation or None)."""
        translation = None
        spec = azimuth_spectrum(self._polar(small, settings))
        est = self._yaw(prev, spec, predicted[:2, 2], settings)
        if not model_known or self.config.translation_prior != "constant_velocity":
            for _ in range(PRIOR_ITERATIONS if model_known else NO_MODEL_ROUNDS):
                t_pc = self._translation(prev, small, est.yaw_rad, settings)
                if t_pc is None:
                    break
                translation = t_pc
                est = self._yaw(prev, spec, t_pc, settings)
        yaw = est.yaw_rad if est.peak_ratio >= self.config.rotation_min_peak_ratio else float("nan")
        return yaw, est.peak_ratio, translation

    def _guess_delta(self, predicted: np.ndarray, model_known: bool, yaw: float,
                     translation: np.ndarray | None) -> np.ndarray:
        """Constant velocity with its yaw from the prior and its translation blended with (or replaced by)
        the phase correlation's: the two err independently."""
        x, y = predicted[0, 2], predicted[1, 2]
        theta = float(np.arctan2(predicted[1, 0], predicted[0, 0])) if np.isnan(yaw) else yaw
        if translation is not None:
            if model_known and self.config.translation_prior == "blend":
                x, y = 0.5 * (translation[0] + x), 0.5 * (translation[1] + y)
            else:
                x, y = translation
        return se2(x, y, theta)

    def _yaw(self, prev: np.ndarray, spectrum: np.ndarray, t_pred_m: np.ndarray,
             settings: RadarSettings) -> RotationEstimate:
        """Yaw since the previous turn: its image re-centred on the predicted position, then the circular
        cross-correlation of the two polar images."""
        res = self._resolution(prev, settings)
        tx, ty = float(t_pred_m[0]) / res, float(t_pred_m[1]) / res
        if abs(tx) > 1e-3 or abs(ty) > 1e-3:
            m = np.array([[1.0, 0.0, -ty], [0.0, 1.0, -tx]])
            prev = cv2.warpAffine(prev, m, prev.shape[::-1], flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                  borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        a = azimuth_spectrum(self._polar(prev, settings))
        return rotation_from_spectra(a, spectrum, N_AZIMUTH)

    def _translation(self, prev: np.ndarray, small: np.ndarray, yaw_rad: float,
                     settings: RadarSettings) -> np.ndarray | None:
        """Translation since the previous turn (its vessel frame, metres) by phase correlation of the
        previous image with the current one turned back by ``yaw_rad``; None when the peak is weak."""
        res = self._resolution(small, settings)
        c = (small.shape[0] - 1) / 2.0
        turned = cv2.warpAffine(small, cv2.getRotationMatrix2D((c, c), float(np.rad2deg(yaw_rad)), 1.0),
                                small.shape[::-1], flags=cv2.INTER_LINEAR)
        window = cv2.createHanningWindow(small.shape[::-1], cv2.CV_32F)
        (shift_cols, shift_rows), response = cv2.phaseCorrelate(prev.astype(np.float32), turned.astype(np.float32),
                                                                window)
        if response < TRANSLATION_MIN_RESPONSE:
            return None
        return np.array([shift_rows * res, shift_cols * res])

    # ------------------------------------------------------------------ images
    def _downsampled(self, image: np.ndarray) -> np.ndarray:
        """The frame at 1/``ROTATION_DOWNSAMPLE`` resolution (area average)."""
        k = ROTATION_DOWNSAMPLE
        if k <= 1:
            return image
        size = image.shape[0] // k
        return cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA)

    @staticmethod
    def _resolution(small: np.ndarray, settings: RadarSettings) -> float:
        return settings.resolution_m * (settings.image_size_px / small.shape[0])

    def _polar(self, small: np.ndarray, settings: RadarSettings) -> np.ndarray:
        """Polar image of a downsampled frame: blind zone zeroed, columns weighted by range (far echoes
        pin the yaw best: a translation error moves them least in bearing)."""
        res = self._resolution(small, settings)
        max_range = float(settings.max_range_m)
        n_range = max(8, int(max_range / res))
        polar = cartesian_to_polar(small, res, n_azimuth=N_AZIMUTH, n_range=n_range,
                                   max_range_m=n_range * res).astype(np.float32)
        rng = (np.arange(n_range) + 0.5) * res
        min_range = float(settings.min_range_m)
        weight = np.where(rng < min_range, 0.0, rng / max_range if ROTATION_RANGE_WEIGHTING else 1.0)
        return polar * weight[None, :].astype(np.float32)

