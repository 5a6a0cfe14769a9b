"""dlo.Tracker: a user's own camera and segmentation into the point-cloud tracker;
and dlo.run's camera and friction, as `dlo run --camera`, `--friction`.

A synthetic cable (a sagging arc of 0.3 m, radius 2.5 mm) seen from above: points
on its upper surface, moved a few millimetres per frame; the tracked chain must stay
within a millimetre of the true centreline, the held node exactly where it is held,
and bad input must raise ValueError or be reported as lost.
"""

import numpy as np
import pytest

import dlo

RADIUS = 0.0025
N = 31


def centreline(shift):
    s = np.linspace(0.0, 0.3, N)
    return np.stack([s, shift + 0.02 * np.sin(np.pi * s / 0.3), np.full(N, 0.01)], axis=1)


def cloud_of(chain, rng, points=2000, noise=0.0005):
    """Points on the upper half of the tube about `chain`, seen from above."""
    seg = rng.integers(0, len(chain) - 1, points)
    t = rng.random(points)
    axis = chain[seg] + (chain[seg + 1] - chain[seg]) * t[:, None]
    u = rng.uniform(-1.0, 1.0, points) * RADIUS
    tangent = chain[seg + 1] - chain[seg]
    side = np.stack([-tangent[:, 1], tangent[:, 0], np.zeros(points)], axis=1)
    side /= np.linalg.norm(side, axis=1)[:, None]
    up = np.sqrt(RADIUS**2 - u**2)
    pts = axis + side * u[:, None] + np.array([0.0, 0.0, 1.0]) * up[:, None]
    pts[:, 2] += rng.normal(0.0, noise, points)
    return pts


def test_a_moving_cable_is_tracked_within_a_millimetre_with_its_end_held():
    rng = np.random.default_rng(1)
    tracker = dlo.Tracker(centreline(0.0), camera_position=[0.15, 0.0, 0.5])
    for frame in range(1, 31):
        truth = centreline(0.001 * frame)
        chain = tracker.update(cloud_of(truth, rng), held={0: truth[0]})
        assert chain.shape == (N, 3)
        np.testing.assert_array_equal(chain[0], truth[0])
    rms = np.sqrt(np.mean(np.sum((chain - truth) ** 2, axis=1)))
    assert rms < 1e-3, rms
    assert not tracker.lost
    assert tracker.visibility.shape == (N,) and tracker.visibility.min() > 0.5
    assert np.all(np.isfinite(tracker.variance)) and np.all(tracker.variance > 0)
    assert tracker.sigma2 > 0 and tracker.iterations >= 1


def test_the_same_clouds_give_the_same_chain():
    def track():
        rng = np.random.default_rng(5)
        tracker = dlo.Tracker(centreline(0.0))
        for frame in range(5):
            chain = tracker.update(cloud_of(centreline(0.001 * frame), rng))
        return chain

    np.testing.assert_array_equal(track(), track())


def test_an_empty_cloud_or_one_far_away_is_reported_lost_not_garbage():
    tracker = dlo.Tracker(centreline(0.0))
    before = tracker.nodes.copy()
    chain = tracker.update(np.zeros((0, 3)))
    assert tracker.lost and np.all(np.isfinite(chain))
    np.testing.assert_array_equal(chain, before)
    far = cloud_of(centreline(0.0), np.random.default_rng(2)) + np.array([5.0, 0.0, 0.0])
    chain = tracker.update(far)
    assert tracker.lost and np.all(np.isfinite(chain))
    assert any("Lost" in str(e) for e in tracker.events)


def test_nan_rows_are_dropped_and_reported():
    rng = np.random.default_rng(3)
    tracker = dlo.Tracker(centreline(0.0))
    cloud = cloud_of(centreline(0.0), rng)
    cloud[::10] = np.nan
    chain = tracker.update(cloud)
    assert np.all(np.isfinite(chain)) and not tracker.lost
    assert any("DroppedNonFinite" in str(e) for e in tracker.events)


def test_bad_input_raises_value_error_naming_it():
    tracker = dlo.Tracker(centreline(0.0))
    with pytest.raises(ValueError, match="cloud"):
        tracker.update(np.zeros((10, 2)))
    with pytest.raises(ValueError, match="max_input_points"):
        dlo.Tracker(centreline(0.0), max_input_points=1000, max_points=100).update(
            np.zeros((1001, 3))
        )
    with pytest.raises(ValueError):
        tracker.update(np.zeros((5, 3)), held={N + 3: [0.0, 0.0, 0.0]})
    with pytest.raises(ValueError, match="held"):
        tracker.update(np.zeros((5, 3)), held={0: [0.0, 0.0]})
    with pytest.raises(ValueError, match="tracker option"):
        dlo.Tracker(centreline(0.0), betta=0.1)
    with pytest.raises(ValueError):
        dlo.Tracker(centreline(0.0), outlier_weight=2.0)
    with pytest.raises(ValueError):
        dlo.Tracker(np.zeros((1, 3)))
    # A failed update leaves the tracker as it was.
    assert not tracker.lost
    np.testing.assert_array_equal(tracker.nodes, centreline(0.0))


def test_a_first_cloud_gives_an_ordered_chain():
    rng = np.random.default_rng(4)
    truth = centreline(0.0)
    tracker = dlo.Tracker.from_cloud(cloud_of(truth, rng, points=4000), N, expected_length=0.3)
    chain = tracker.nodes
    if np.linalg.norm(chain[0] - truth[0]) > np.linalg.norm(chain[0] - truth[-1]):
        chain = chain[::-1]
    rms = np.sqrt(np.mean(np.sum((chain - truth) ** 2, axis=1)))
    assert rms < 3e-3, rms
    assert "Tracker(nodes=31" in repr(tracker)


def test_a_run_through_the_camera_reports_its_tracking():
    summary = dlo.run("task-a", camera="top")
    assert summary["success"], summary["failure"]
    tracking = summary["tracking"]
    assert tracking["frames"] == summary["observations"]
    assert tracking["rms_error_mean"] < 1.0 and tracking["lost_events"] == 0
    assert "tracking" not in dlo.run("task-a", camera="off", max_samples_total=100)
    with pytest.raises(ValueError, match="camera"):
        dlo.run("task-a", camera="side")


def test_friction_on_the_table_is_checked():
    summary = dlo.run("task-a", friction=0.3)
    assert summary["success"], summary["failure"]
    with pytest.raises(ValueError, match="friction"):
        dlo.run("task-a", friction=-1.0)
