"""Set consistency of loops (PCM): exact loops close their cycles, one loop that cannot be true with
the others is the one dropped, the clique search is exact, a drifted trajectory recovers when the
consistent loops go into the pose graph; and the odometry-proximity candidate is the right keyframe."""

from __future__ import annotations

import numpy as np
import pytest

from xpress_slam.backend.config import PoseGraphConfig
from xpress_slam.backend.consistency import (LOOP_SIGMA_XY_M, LOOP_SIGMA_YAW_DEG, adjoint, consistent_loops,
                                            cycle_errors, max_clique)
from xpress_slam.backend.pose_graph import chain_graph
from xpress_slam.geometry import relative_pose, se2, se2_params



def two_laps(n: int = 200, lap: int = 100, step_m: float = 15.0, drift_deg_per_step: float = 0.2,
             seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """True poses of two laps round a circle, the odometry of them with a known heading drift (and a
    little noise), and the odometry distance travelled per frame."""
    rng = np.random.default_rng(seed)
    truth = [np.eye(3)]
    for _ in range(n - 1):
        truth.append(truth[-1] @ se2(step_m, 0.0, 2 * np.pi / lap))
    truth = np.array(truth)
    odom = [truth[0]]
    for a, b in zip(truth[:-1], truth[1:]):
        p = se2_params(relative_pose(a, b))
        odom.append(odom[-1] @ se2(p[0] + rng.normal(0, 0.1), p[1] + rng.normal(0, 0.1),
                                   p[2] + np.deg2rad(drift_deg_per_step)))
    odom = np.array(odom)
    dist = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(odom[:, :2, 2], axis=0).T))])
    return truth, odom, dist


def true_loops(truth: np.ndarray, pairs: list[tuple[int, int]], seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.array([relative_pose(truth[i], truth[j]) @ se2(rng.normal(0, 1.0), rng.normal(0, 1.0),
                                                              rng.normal(0, np.deg2rad(0.2)))
                     for i, j in pairs])


def test_adjoint_moves_a_perturbation_across_a_pose():
    """T Exp(d) = Exp(Ad_T d) T to first order."""
    t, d = se2(30.0, -12.0, 0.7), np.array([1e-4, -2e-4, 3e-5])
    left = t @ se2(*d)
    right = se2(*(adjoint(t) @ d)) @ t
    np.testing.assert_allclose(left, right, atol=1e-8)


def test_exact_loops_close_their_cycles():
    truth, _, dist = two_laps()
    pairs = [(k, k + 100) for k in range(0, 100, 10)]
    rel = np.array([relative_pose(truth[i], truth[j]) for i, j in pairs])
    m2 = cycle_errors([p[0] for p in pairs], [p[1] for p in pairs], rel, truth, dist)
    np.testing.assert_allclose(m2, 0.0, atol=1e-9)


def test_one_inconsistent_loop_is_the_one_dropped():
    truth, odom, dist = two_laps()
    pairs = [(k, k + 100) for k in range(2, 100, 8)]
    rel = true_loops(truth, pairs)
    bad = 5
    rel[bad] = rel[bad] @ se2(40.0, -25.0, np.deg2rad(3.0))  # a wrong ICP fit: 47 m and 3 deg off
    res = consistent_loops([p[0] for p in pairs], [p[1] for p in pairs], rel, odom, dist)
    assert res.kept == [k for k in range(len(pairs)) if k != bad]
    # its neighbours through short odometry stretches contradict it; far ones cannot tell (drift)
    assert not res.consistent[bad, bad - 1] and not res.consistent[bad, bad + 1]
    assert res.agreement(bad) < len(res.kept)


def test_max_clique_is_exact_on_a_known_graph():
    rng = np.random.default_rng(4)
    n = 40
    adj = rng.random((n, n)) < 0.3
    adj = adj | adj.T
    planted = [1, 5, 8, 13, 21, 22, 30, 34, 39]
    for a in planted:
        for b in planted:
            adj[a, b] = True
    np.fill_diagonal(adj, False)
    clique = max_clique(adj)
    assert clique == planted
    assert all(adj[a, b] for a in clique for b in clique if a != b)
    assert max_clique(np.zeros((0, 0), bool)) == []
    assert len(max_clique(np.zeros((3, 3), bool))) == 1


@pytest.mark.parametrize("with_wrong", [False, True])
def test_a_known_drift_recovers_under_consistent_loop_closure(with_wrong):
    """Odometry with 0.2 deg/step heading drift (40 deg over 200 steps); loops from the truth (1 m noise)
    and, in one case, a wrong one: after PCM and the
    pose graph the second lap lies on the first again (to a fifth of the odometry's error)."""
    truth, odom, dist = two_laps()
    pairs = [(k, k + 100) for k in range(2, 100, 8)]
    rel = true_loops(truth, pairs)
    if with_wrong:
        pairs.append((50, 190))
        rel = np.concatenate([rel, [relative_pose(truth[50], truth[190]) @ se2(120.0, 60.0, 0.3)]])
    res = consistent_loops([p[0] for p in pairs], [p[1] for p in pairs], rel, odom, dist)
    assert len(res.kept) == (len(pairs) - 1 if with_wrong else len(pairs))
    graph = chain_graph(odom, PoseGraphConfig())
    for k in res.kept:
        graph.add_loop(pairs[k][0], pairs[k][1], rel[k])
    poses = graph.optimize().poses

    def lap_to_lap_error(p: np.ndarray) -> float:
        """Worst error of where the second lap is seen from the first (what loops on laps observe)."""
        k = np.arange(100)
        e = se2_params(relative_pose(relative_pose(truth[k], truth[k + 100]), relative_pose(p[k], p[k + 100])))
        return float(np.hypot(e[:, 0], e[:, 1]).max())

    before, after = lap_to_lap_error(odom), lap_to_lap_error(poses)
    assert before > 50.0
    assert after < 0.2 * before  # the graph's odometry noise model expects less drift than injected


def test_odometry_proximity_candidate_is_the_nearest_old_keyframe_within_the_radius():
    from xpress_slam.backend.loop_closure import LoopClosure
    from xpress_slam.backend.verification import KeyframeData

    lc = LoopClosure()
    for k, x in enumerate([0.0, 100.0, 200.0, 900.0]):
        lc._poses[k] = se2(x, 0.0, 0.0)
        lc.keyframes[k] = KeyframeData(k, np.zeros((0, 2)), np.zeros((4, 4), np.uint8))
    here = se2(180.0, 50.0, 1.0)
    assert lc._nearest_keyframe(here, max_id=3, exclude=set()) == 2
    assert lc._nearest_keyframe(here, max_id=3, exclude={2}) == 1  # already a place-recognition match
    assert lc._nearest_keyframe(here, max_id=0, exclude=set()) == 0  # only frames outside the recent window
    assert lc._nearest_keyframe(se2(5000.0, 0.0, 0.0), max_id=3, exclude=set()) is None  # beyond 500 m


def test_loop_covariances_weigh_the_cycle_by_direction():
    """A loop off by 40 m along its own x is inconsistent under the fixed 3 m sigma, consistent when its
    covariance says x is unknown (a slide along a coast), inconsistent again when that says y is."""
    truth, odom, dist = two_laps()
    pairs = [(k, k + 100) for k in range(2, 100, 8)]
    rel = true_loops(truth, pairs)
    bad = 5
    rel[bad] = rel[bad] @ se2(40.0, 0.0, 0.0)
    i, j = [p[0] for p in pairs], [p[1] for p in pairs]
    fixed = np.diag([LOOP_SIGMA_XY_M ** 2, LOOP_SIGMA_XY_M ** 2, np.deg2rad(LOOP_SIGMA_YAW_DEG) ** 2])
    covs = np.tile(fixed, (len(pairs), 1, 1))
    np.testing.assert_allclose(cycle_errors(i, j, rel, odom, dist, covs), cycle_errors(i, j, rel, odom, dist))
    assert bad not in consistent_loops(i, j, rel, odom, dist, covs).kept
    covs[bad] = np.diag([100.0 ** 2, 3.0 ** 2, np.deg2rad(0.5) ** 2])
    assert bad in consistent_loops(i, j, rel, odom, dist, covs).kept
    covs[bad] = np.diag([3.0 ** 2, 100.0 ** 2, np.deg2rad(0.5) ** 2])
    assert bad not in consistent_loops(i, j, rel, odom, dist, covs).kept
