"""dlo.Planner from Python: a user's own loop on a nonlinear toy plant in numpy,
Planner.run, failures, and bad input."""

import numpy as np
import pytest

import dlo

N_T = 6


def toy_points(r):
    """A nonlinear toy "cable": N_T points that bend with a 3-DOF gripper (x, y, yaw)."""
    x, y, yaw = r
    s = np.linspace(0.0, 1.0, N_T)
    bend = 20.0 * s
    return np.stack(
        [
            x + bend * np.cos(yaw) + 0.002 * x * y * s,
            y + bend * np.sin(yaw) + 0.01 * x * s**2,
            0.5 * s * np.sin(0.05 * x),
        ],
        axis=1,
    )


def config(**kw):
    goal = toy_points([12.0, -6.0, 0.4])
    args = dict(
        goals=[goal],
        thresholds=[0.05],
        initial_paths=[[[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [1.0, 1.0, 0.1]]],
        n_max=400,
        t_max=100,
        sample_increment=0.2,
        step_bound=5.0,
    )
    args.update(kw)
    return dlo.PlannerConfig(**args)


def user_loop(planner, r, max_steps=20_000):
    """The loop a robot program writes: observe, step, execute."""
    r = np.array(r, dtype=float)
    kinds = []
    for _ in range(max_steps):
        command = planner.step(toy_points(r), r)
        kinds.append(command.kind)
        if command.kind == "move":
            assert command.dr.shape == (3,)
            r = r + command.dr
        elif command.kind in ("done", "failed"):
            return command, r, kinds
    raise AssertionError("the planner did not finish")


def test_user_loop_reaches_the_goal_on_a_nonlinear_plant():
    planner = dlo.Planner(config())
    assert planner.phase == "initial_motion"
    assert planner.initial_waypoint == (0, 0)
    assert planner.current_mse is None
    command, r, kinds = user_loop(planner, [0.0, 0.0, 0.0])
    assert command.kind == "done", command.message
    assert "goal_reached" in kinds
    assert planner.phase == "done"
    final = dlo.mse(toy_points(r), toy_points([12.0, -6.0, 0.4]))
    assert final <= 0.05
    assert planner.current_mse == pytest.approx(final, rel=1e-12)
    # Every executed increment is one sample of the trace, and no longer than 0.2.
    trace = planner.trace()
    assert len(trace["samples"]) == planner.samples == kinds.count("move")
    assert max(np.linalg.norm(s["dr"]) for s in trace["samples"]) <= 0.2 + 1e-12
    assert any("Done" in e for e in trace["events"])
    rows = planner.goal_rows()
    assert rows[0]["reached"] and rows[0]["final_mse"] <= 0.05
    assert "| 0 |" in planner.goal_table()
    assert planner.model.shape == (3, 3 * N_T)
    assert planner.jacobian is None  # inverse least squares has no forward model
    assert planner.dims == (3, 3 * N_T)


def test_the_same_inputs_give_bit_identical_commands_flat_or_not():
    a, b = dlo.Planner(config()), dlo.Planner(config())
    r = np.zeros(3)
    for _ in range(300):
        ca = a.step(toy_points(r), r)
        cb = b.step(toy_points(r).reshape(-1), list(r))
        assert ca.kind == cb.kind
        if ca.kind != "move":
            break
        assert np.array_equal(ca.dr, cb.dr)
        r = r + ca.dr


def test_forward_estimator_with_excitation_and_its_jacobian():
    # One straight initial segment: without the dither, forward least squares refuses
    # the rank-1 initial window; with it the goal is reached.
    straight = dict(initial_paths=[[[3.0, 0.0, 0.0]]], estimator="forward-ls")
    command, _, _ = user_loop(dlo.Planner(config(**straight)), [0.0, 0.0, 0.0])
    assert command.kind == "failed"
    assert command.failure["kind"] == "Estimator"
    assert "rank" in command.message
    planner = dlo.Planner(config(excitation=[0.5, 0.5, 0.3], **straight))
    command, _, _ = user_loop(planner, [0.0, 0.0, 0.0])
    assert command.kind == "done", command.message
    assert planner.jacobian.shape == (3 * N_T, 3)


def test_run_drives_callbacks_and_returns_the_trace():
    state = {"r": np.zeros(3)}

    def observe():
        return toy_points(state["r"]), state["r"]

    def apply(dr):
        state["r"] = state["r"] + dr

    planner = dlo.Planner(config())
    trace = planner.run(observe, apply)
    assert any("Done" in e for e in trace["events"])
    assert dlo.mse(toy_points(state["r"]), toy_points([12.0, -6.0, 0.4])) <= 0.05


def test_a_budget_failure_is_a_failed_command_and_a_planner_error():
    planner = dlo.Planner(config(max_samples_total=30))
    command, _, _ = user_loop(planner, [0.0, 0.0, 0.0])
    assert command.kind == "failed"
    assert command.failure["kind"] == "TotalBudgetExhausted"
    assert command.failure["budget"] == 30
    assert "budget" in command.message
    assert planner.phase == "failed"
    assert planner.failure == command.failure
    with pytest.raises(dlo.PlannerError, match="budget") as info:
        command.raise_for_failure()
    assert info.value.failure["kind"] == "TotalBudgetExhausted"
    # A failed planner keeps answering the same failure.
    again = planner.step(toy_points(np.zeros(3)), np.zeros(3))
    assert again.kind == "failed" and again.message == command.message


def test_run_raises_planner_error_with_the_trace():
    r = np.zeros(3)
    planner = dlo.Planner(config(max_samples_total=30))
    with pytest.raises(dlo.PlannerError) as info:
        planner.run(lambda: (toy_points(r), r), lambda dr: r.__iadd__(dr))
    assert info.value.failure["kind"] == "TotalBudgetExhausted"
    assert len(info.value.trace["samples"]) == 30


def test_a_plant_exception_fails_the_run_and_propagates():
    planner = dlo.Planner(config())
    r = np.zeros(3)

    def apply(dr):
        raise ConnectionError("robot controller went away")

    with pytest.raises(ConnectionError, match="went away"):
        planner.run(lambda: (toy_points(r), r), apply)
    assert planner.phase == "failed"
    assert planner.failure["kind"] == "Plant"
    assert planner.failure["operation"] == "Apply"
    assert "ConnectionError: robot controller went away" in planner.failure["message"]


def test_report_plant_error_from_a_user_loop():
    planner = dlo.Planner(config())
    planner.step(toy_points(np.zeros(3)), np.zeros(3))
    command = planner.report_plant_error("camera lost the cable", operation="observe")
    assert command.kind == "failed"
    assert command.failure["operation"] == "Observe"
    assert "camera lost the cable" in command.message
    with pytest.raises(ValueError, match="operation"):
        planner.report_plant_error("x", operation="teleport")


def test_forbidden_contact_fails_the_run():
    planner = dlo.Planner(config(forbidden=[7]))
    r = np.zeros(3)
    assert planner.step(toy_points(r), r, contacts=[]).kind == "move"
    command = planner.step(toy_points(r), r, contacts=[2, 7])
    assert command.kind == "failed"
    assert command.failure["kind"] == "ForbiddenContact"
    assert command.failure["obstacle"] == 7


def test_a_wrong_shape_raises_value_error_and_changes_nothing():
    planner = dlo.Planner(config())
    r = np.zeros(3)
    planner.step(toy_points(r), r)
    samples, phase = planner.samples, planner.phase
    with pytest.raises(ValueError, match=r"`points` has shape \(5, 3\): expected \(6, 3\)"):
        planner.step(toy_points(r)[:5], r)
    with pytest.raises(ValueError, match=r"`r` has shape \(2,\): expected \(3,\)"):
        planner.step(toy_points(r), r[:2])
    with pytest.raises(ValueError, match="`points` is not an array of numbers"):
        planner.step("not an array", r)
    assert (planner.samples, planner.phase) == (samples, phase)
    assert planner.step(toy_points(r), r).kind == "move"


def test_a_non_finite_visible_point_or_configuration_raises_and_changes_nothing():
    planner = dlo.Planner(config())
    r = np.zeros(3)
    planner.step(toy_points(r), r)
    points = toy_points(r)
    points[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"`points`\[2, 1\] = NaN: a visible tracking point"):
        planner.step(points, r)
    with pytest.raises(ValueError, match=r"`r`\[1\] = inf: must be finite"):
        planner.step(toy_points(r), [0.0, np.inf, 0.0])
    with pytest.raises(ValueError, match="`visible` must be a sequence of bools"):
        planner.step(toy_points(r), r, visible="all")
    assert (planner.samples, planner.phase, planner.failure) == (0, "initial_motion", None)
    # A hidden point may be NaN.
    visible = [True] * N_T
    visible[2] = False
    assert planner.step(points, r, visible=visible).kind == "move"


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (dict(thresholds=[0.05, 0.1]), r"`thresholds` has shape \(2,\): expected \(1,\)"),
        (dict(thresholds=[-1.0]), r"`goals\[0\].eps` = -1: must be finite and >= 0"),
        (dict(n_max=0), "`n_max` = 0: must be at least 1"),
        (dict(sample_increment=float("nan")), "`sample_increment` = NaN"),
        (dict(estimator="magic"), "`estimator` = magic: must be one of"),
        (dict(estimator_options={"rcond": 2.0}), "`rcond` = 2"),
        (dict(estimator_options={"bogus": 1}), "unknown field `bogus`"),
        (dict(initial_paths=[[[1.0, 0.0]]], dof=3), r"initial_paths\[0\]\[0\]"),
        (dict(initial_paths=[], dof=None), "cannot be inferred"),
        (dict(goals=[np.zeros((4, 2))]), r"`goals\[0\]` has shape \(4, 2\)"),
        (dict(limits=[(0.0, 10.0), None, (1.0, -1.0)]), r"`limits\[2\]`"),
        (dict(half_cycles=[3, 5, 7]), "without `excitation`"),
        (dict(trace="some"), "`trace` = \"some\""),
        (dict(trace=(0, 5)), "`trace.samples` = 0: must be at least 1"),
        (dict(trace=(1, 2, 3)), "`trace`: must be"),
        (dict(goal_test="often"), "`goal_test` = \"often\""),
    ],
)
def test_bad_configuration_raises_value_error_naming_the_field(change, message):
    with pytest.raises(ValueError, match=message):
        config(**change)


def run_toy(planner):
    """Drives the toy cable from r = 0 until the run ends; returns the last r."""
    r = np.zeros(3)
    while (command := planner.step(toy_points(r), r)).kind in ("move", "goal_reached"):
        if command.kind == "move":
            r = r + command.dr
    assert command.kind == "done", command
    return r


def test_a_bounded_trace_keeps_the_newest_records_and_changes_no_command():
    full, recent, off = (dlo.Planner(config(trace=t)) for t in (None, (20, 4), "off"))
    r = [run_toy(p) for p in (full, recent, off)]
    assert np.array_equal(r[0], r[1]) and np.array_equal(r[0], r[2])
    whole, kept, none = full.trace(), recent.trace(), off.trace()
    assert 20 <= len(kept["samples"]) < 40 and 4 <= len(kept["events"]) < 8
    assert kept["samples"] == whole["samples"][kept["dropped_samples"]:]
    assert none["samples"] == [] and none["dropped_samples"] == len(whole["samples"])


def test_every_sample_goal_test_reaches_the_goal_within_its_threshold_in_fewer_samples():
    def reached(goal_test):
        planner = dlo.Planner(config(thresholds=[2.0], goal_test=goal_test))
        r, moves = np.zeros(3), 0
        while (command := planner.step(toy_points(r), r)).kind == "move":
            r, moves = r + command.dr, moves + 1
        assert command.kind == "goal_reached", command
        return command.mse, moves

    (mse_d, moves_d), (mse_s, moves_s) = reached("decisions"), reached("every-sample")
    assert mse_d <= 2.0 and mse_s <= 2.0
    assert moves_s <= moves_d
    assert config(goal_test="every-sample").to_dict()["planner"]["goal_test"] == "EverySample"


def test_config_reads_back():
    cfg = config(dof_scales=[1.0, 1.0, 0.05], stall=False, limits=[None, (-20.0, 20.0), None])
    assert (cfg.dof, cfg.n_tracking, cfg.n_goals, cfg.estimator) == (3, N_T, 1, "inverse-ls")
    d = cfg.to_dict()
    assert d["planner"]["n_max"] == 400
    assert d["planner"]["stall"] is None
    assert d["planner"]["limits"][1] == {"min": -20.0, "max": 20.0}
    # The planner's scales reach the estimator too.
    assert d["estimator"]["scales"] == [1.0, 1.0, 0.05]
    assert "PlannerConfig(goals=1" in repr(cfg)


def test_a_noisy_tracker_with_a_hidden_point_reaches_the_goal_on_the_truth():
    """With tracker_std the planner filters the points and predicts a hidden one."""
    rng = np.random.default_rng(4)
    sigma = 0.01
    goal = toy_points([12.0, -6.0, 0.4])
    # One standard error in the goal test, not the two of the every-sample default:
    # point 2 is never seen, so its variance stays large, and at two the widened MSE
    # never gets below the threshold (the run stalls at a true MSE near 1e-6).
    planner = dlo.Planner(config(tracker_std=sigma, shape_filter={"goal_confidence": 1.0}))
    r = np.zeros(3)
    visible = [True] * N_T
    visible[2] = False
    for _ in range(20_000):
        points = toy_points(r) + rng.normal(0.0, sigma, (N_T, 3))
        points[2] = np.nan
        command = planner.step(points, r, visible=visible)
        if command.kind == "move":
            r = r + command.dr
        elif command.kind != "goal_reached":
            break
    assert command.kind == "done", command.message
    true_mse = np.mean(np.sum((toy_points(r) - goal) ** 2, axis=1))
    assert true_mse <= 0.05
    assert planner.trace()["samples"][-1]["hidden"] == 1


def test_a_visible_mask_of_the_wrong_length_is_a_value_error():
    planner = dlo.Planner(config(tracker_std=0.05))
    with pytest.raises(ValueError, match="visible"):
        planner.step(toy_points([0.0, 0.0, 0.0]), np.zeros(3), visible=[True] * (N_T - 1))


def test_complex_arrays_are_refused_not_cast_to_their_real_parts():
    planner = dlo.Planner(config())
    points = toy_points([0.0, 0.0, 0.0]).astype(complex) + 1j
    with pytest.raises(ValueError, match="complex"):
        planner.step(points, np.zeros(3))
    with pytest.raises(ValueError, match="complex"):
        dlo.fit(np.ones((5, 2), dtype=complex), np.ones((5, 3)))
