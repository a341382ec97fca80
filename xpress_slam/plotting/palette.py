"""The colours of xpress_slam's figures, one per thing shown, so that every plot and the notebook agree.

Use ``color_of(label)``: it takes a legend label such as ``"loop-closed (umeyama)"`` and returns the
colour of its first word group (``"loop-closed"``); unknown labels get ``None`` (matplotlib's cycle).
"""

from __future__ import annotations

TRACK_COLORS = {
    "gps": "0.25",             # the GPS reference: dark grey, drawn wide and half transparent
    "ground truth": "tab:purple",
    "odometry": "tab:orange",
    "loop-closed": "tab:blue",
}
"""Trajectories, by what they are."""

DECISION_COLORS = {"accepted": "tab:green", "wrong": "tab:red", "rejected": "0.65"}
"""Loop candidates, by decision ('wrong' = accepted, but its relative pose is wrong against ground truth)."""

GATE_COLORS = {"inconsistent": "tab:purple", "implausible": "tab:orange", "ambiguous": "tab:olive",
               "degenerate": "tab:cyan", "residual": "tab:brown", "overlap": "tab:pink",
               "coarse overlap": "0.65", "too far apart": "tab:blue"}
"""Rejected candidates, by the gate that rejected them (others: grey)."""

LOOP_EDGE_COLOR = DECISION_COLORS["accepted"]
UNCERTAINTY_COLOR = "tab:red"
"""The 3-sigma ellipses of the loop-closed poses (over the blue track, so a small one still shows)."""
MAP_POINT_COLOR = "0.45"


def color_of(label: str) -> str | None:
    """The palette colour of a trajectory label ('odometry', 'loop-closed (first)', 'GPS', ...)."""
    key = label.lower().split(" (")[0].strip()
    if key in TRACK_COLORS:
        return TRACK_COLORS[key]
    first = key.split(" ")[0]
    return TRACK_COLORS.get(first)
