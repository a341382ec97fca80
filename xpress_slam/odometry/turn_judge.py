"""Judging a radar turn before its pose is believed. A part of the odometry, no I/O.

A recorder can deliver a turn that is no radar image of the scene: blank, saturated, a burst of
noise, a turn with too few echoes, or one whose registration lands far from where the ship can be.
Such a turn is bridged like a missing one (the odometry keeps the last good turn's state and predicts
across it); it never becomes the next turn's prior nor enters the map. Each verdict names its reason.

Two kinds of test, both against what a radar image of sea and coast can be:

* the image alone (``judge_image``): flat (every pixel alike: blank, white, a stuck grey level), most
  of the swept area bright (saturation or noise: sea, coast and even heavy rain leave most of it dark),
  too few points;
* the registration (``judge_registration``): too few of the turn's points found the map compared
  with the recent good turns (noise registers onto nothing), or a pose farther than a ship moves in one
  turn both from the constant-velocity prediction and from the image priors' guess (a sharp manoeuvre
  leaves the prediction behind, but the polar correlation, which searches every yaw, sees it).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ..geometry import se2_inverse, se2_params

FLAT_STD_LEVELS = 1.0
"""An image whose swept area varies by less than this (8-bit levels, standard deviation) shows nothing."""

BRIGHT_LEVEL = 128
"""An 8-bit level above which a pixel counts as bright."""

MAX_BRIGHT_SHARE = 0.5
"""More of the swept area bright than this: saturation or noise, not sea and coast (rain cells and a rough
sea cover less; a coast is a thin band at the radar's range resolution)."""

MIN_MATCH_RATIO = 0.35
"""A turn whose share of points with a map point is below this fraction of the recent good turns' median
registered onto nothing it shares with them (noise, a corrupt turn)."""

MATCH_HISTORY_TURNS = 20
"""Good turns the median share of matched points is taken over."""

MIN_HISTORY_TURNS = 5
"""Both registration tests wait for this many good turns: the first turns have no typical share of matched
points yet, and the motion model of the first steps (registered without one) may itself be off."""

MAX_TRANSLATION_JUMP_M = 30.0
"""Farther from the constant-velocity prediction than this per turn: a ship accelerates by about 1 m/s^2
at most (3 m over a 2.5 s turn); tens of metres are a registration lost in clutter."""

MAX_YAW_JUMP_DEG = 15.0
"""Farther in yaw from the prediction than this per turn: the rate of turn of a ship entering a U-turn
changes by a few degrees per second at most."""

MAX_JUMPS_IN_ROW = 3
"""After this many turns in a row refused for their jump, the next is believed: the prediction drifts
while turns are bridged, and a longer stretch would refuse the ship's true motion too."""


@dataclass
class TurnJudge:
    """Judges turns against the image rules and the recent good turns; counts what it bridged."""

    min_points: int = 30
    bridged: list[tuple[int, int, str]] = field(default_factory=list)
    """(frame index, stamp ns, reason) of every bridged turn, in order."""
    _match_shares: deque = field(default_factory=lambda: deque(maxlen=MATCH_HISTORY_TURNS))
    _jumps_in_row: int = 0

    def judge_image(self, image: np.ndarray, swept: np.ndarray, n_points: int) -> str | None:
        """Why the turn's image cannot be registered (None: it can); ``swept`` masks the radar's annulus."""
        values = image[swept]
        if values.size == 0 or float(values.std()) < FLAT_STD_LEVELS:
            level = float(values.mean()) if values.size else 0.0
            return f"flat image (every pixel near level {level:.0f})"
        bright = float(np.mean(values > BRIGHT_LEVEL))
        if bright > MAX_BRIGHT_SHARE:
            return f"saturated or noise ({100 * bright:.0f} % of the swept area bright)"
        if n_points < self.min_points:
            return f"too few points ({n_points} < {self.min_points})"
        return None

    def judge_registration(self, n_points: int, n_matched: int, pose: np.ndarray, predicted: np.ndarray | None,
                           turns: float, guessed: np.ndarray | None = None) -> str | None:
        """Why a registered turn cannot be believed (None: it can); ``predicted`` is the constant-velocity
        pose (None: no motion model yet), ``guessed`` the image priors' (the polar correlation searches every
        yaw, so a sharp manoeuvre the prediction misses is in it), ``turns`` the time since the last good turn
        in antenna turns. A pose far from the prediction is refused only when it is far from the guess too."""
        share = n_matched / max(n_points, 1)
        if len(self._match_shares) >= MIN_HISTORY_TURNS:
            usual = float(np.median(self._match_shares))
            if share < MIN_MATCH_RATIO * usual:
                return (f"poor overlap with the map ({100 * share:.0f} % of its points matched, "
                        f"{100 * usual:.0f} % usually)")
        off = _offset(pose, predicted)
        far = off is not None and _beyond(off, turns) and (guessed is None or _beyond(_offset(pose, guessed), turns))
        if far and len(self._match_shares) >= MIN_HISTORY_TURNS and self._jumps_in_row < MAX_JUMPS_IN_ROW:
            self._jumps_in_row += 1
            return (f"far from the motion model and the image priors ({off[0]:.0f} m, {off[1]:.1f} deg off the "
                    "prediction)")
        self._jumps_in_row = 0
        self._match_shares.append(share)
        return None

    def bridge(self, index: int, stamp_ns: int, reason: str) -> None:
        self.bridged.append((int(index), int(stamp_ns), reason))


def _offset(pose: np.ndarray, reference: np.ndarray | None) -> tuple[float, float] | None:
    """(metres, degrees) between ``pose`` and ``reference`` (None without a reference)."""
    if reference is None:
        return None
    x, y, yaw = se2_params(se2_inverse(reference) @ pose)
    return float(np.hypot(x, y)), float(abs(np.rad2deg(yaw)))


def _beyond(offset: tuple[float, float], turns: float) -> bool:
    """Whether an offset is more than a ship moves off its course in ``turns`` antenna turns."""
    scale = max(1.0, turns)
    return offset[0] > MAX_TRANSLATION_JUMP_M * scale or offset[1] > MAX_YAW_JUMP_DEG * scale
