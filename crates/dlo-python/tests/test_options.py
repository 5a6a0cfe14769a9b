"""The planner's options from Python, with the CLI's defaults: the goal test, the
decision (and the obstacle constraints it keeps), the window, the prior, the shape
filter; optional n_max and t_max; the MSEs a command reports; goal rows with a
bounded trace; bad observations from a plant."""

import numpy as np
import pytest

import dlo

from test_planner import N_T, toy_points  # the same nonlinear toy plant

GOALS = [toy_points([12.0, -6.0, 0.4]), toy_points([4.0, 8.0, -0.2])]


def config(**kw):
    args = dict(
        goals=GOALS[:1],
        thresholds=[0.05],
        initial_paths=[[[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [1.0, 1.0, 0.1]]],
        n_max=400,
        t_max=100,
        sample_increment=0.2,
        step_bound=5.0,
    )
    args.update(kw)
    return dlo.PlannerConfig(**args)


def run_toy(planner, r=(0.0, 0.0, 0.0), max_steps=20_000):
    """Drives the toy cable until the run ends; returns the last command and r."""
    r = np.array(r, dtype=float)
    for _ in range(max_steps):
        command = planner.step(toy_points(r), r)
        if command.kind == "move":
            r = r + command.dr
        elif command.kind in ("done", "failed"):
            return command, r
    raise AssertionError("the planner did not finish")


# ----- defaults: the CLI's ---------------------------------------------------------


def test_defaults_are_the_clis():
    planner = config().to_dict()["planner"]
    assert planner["goal_test"] == "EverySample"
    assert planner["decision"] == {"Constrained": {"tracking_points": True, "max_iterations": 50}}
    assert planner["window"] == "Fixed"
    assert planner["prior"] is None
    # Two standard errors in a goal test after every sample, as `dlo run` gives a
    # scenario without a shape_filter; the library's one before decisions only.
    assert dlo.EVERY_SAMPLE_GOAL_CONFIDENCE == 2.0
    assert planner["shape_filter"]["goal_confidence"] == dlo.EVERY_SAMPLE_GOAL_CONFIDENCE
    noisy = config(tracker_std=0.1).to_dict()["planner"]["shape_filter"]
    assert (noisy["measurement_std"], noisy["goal_confidence"]) == (0.1, 2.0)
    decisions = config(goal_test="decisions").to_dict()["planner"]
    assert decisions["shape_filter"]["goal_confidence"] == 1.0
    assert 'goal_test="every-sample", decision="constrained", window="fixed"' in repr(config())


def test_the_default_rules_are_those_a_scenario_run_reports():
    # Task A's file sets no decision, window or prior: what `dlo run` used for it.
    summary = dlo.run("task-a")
    planner = config().to_dict()["planner"]
    assert summary["decision"] == "constrained" and "Constrained" in planner["decision"]
    assert summary["window"] == "fixed" and planner["window"] == "Fixed"
    assert summary["prior"] == "none" and planner["prior"] is None


def test_n_max_and_t_max_are_optional_and_old_positional_calls_work():
    old = dlo.PlannerConfig(GOALS[:1], [0.05], [[[1.0, 0.0, 0.0], [1.0, 1.0, 0.1]]], 400, 100,
                            0.2, step_bound=5.0)
    assert (old.to_dict()["planner"]["n_max"], old.to_dict()["planner"]["t_max"]) == (400, 100)
    left_out = config(n_max=None, t_max=None).to_dict()["planner"]
    plain = dlo.PlannerConfig(GOALS[:1], [0.05], [[[1.0, 0.0, 0.0]]], sample_increment=0.2,
                              step_bound=5.0).to_dict()["planner"]
    # The library's defaults (whatever they are), not a value of the bindings.
    assert (left_out["n_max"], left_out["t_max"]) == (plain["n_max"], plain["t_max"])
    assert left_out["n_max"] >= 1 and left_out["t_max"] >= 1
    with pytest.raises(ValueError, match="`sample_increment` = None: required"):
        config(sample_increment=None)


# ----- each option works, and its bad values raise ----------------------------------


def test_window_options():
    # An adaptive window with n_max below the default min of 200 is accepted when min
    # is not written (the library takes a min above half of n_max as that half).
    short = config(n_max=100, window="adaptive").to_dict()["planner"]["window"]
    assert short == {"Adaptive": {"min": 200, "max_error": 0.5, "keep": 0.75}}
    given = config(window={"kind": "adaptive", "min": 50, "keep": 0.5}).to_dict()["planner"]
    assert given["window"] == {"Adaptive": {"min": 50, "max_error": 0.5, "keep": 0.5}}
    assert config(window={"min": 20}).to_dict()["planner"]["window"]["Adaptive"]["min"] == 20
    assert config(window="fixed").to_dict()["planner"]["window"] == "Fixed"
    command, _ = run_toy(dlo.Planner(config(n_max=100, window="adaptive")))
    assert command.kind == "done", command.message


@pytest.mark.parametrize(
    ("window", "message"),
    [
        ("sliding", r"`window` = \"sliding\": must be \"fixed\" or \"adaptive\""),
        ({"min": 0}, "`window.min` = 0: must be at least 1"),
        ({"keep": 1.5}, r"`window.keep` = 1.5: must lie in \(0, 1\)"),
        ({"max_error": -1.0}, "`window.max_error` = -1: must be finite and > 0"),
        ({"min": "many"}, "`window.min` = 'many': must be an int"),
        ({"bogus": 1}, "`window`: unknown field `bogus`"),
        ({"kind": "fixed", "min": 3}, "`window`: unknown field `min`"),
        (3, "`window` = 3: must be"),
    ],
)
def test_bad_windows_raise_naming_the_field(window, message):
    with pytest.raises(ValueError, match=message):
        config(window=window)


def test_decision_options():
    assert config(decision="unconstrained").to_dict()["planner"]["decision"] == "Unconstrained"
    rule = config(decision={"max_iterations": 10, "tracking_points": False})
    assert rule.to_dict()["planner"]["decision"] == {
        "Constrained": {"tracking_points": False, "max_iterations": 10}
    }
    assert 'decision="unconstrained"' in repr(config(decision="unconstrained"))


@pytest.mark.parametrize(
    ("decision", "message"),
    [
        ("qp", r"`decision` = \"qp\": must be \"constrained\" or \"unconstrained\""),
        ({"max_iterations": 0}, "`decision.max_iterations` = 0: must be in 1..=1000"),
        ({"max_iterations": -3}, "`decision.max_iterations` = -3: must be an int"),
        ({"tracking_points": "yes"}, "`decision.tracking_points` = 'yes': must be a bool"),
        ({"kind": "unconstrained", "max_iterations": 3}, "unknown field `max_iterations`"),
    ],
)
def test_bad_decisions_raise_naming_the_field(decision, message):
    with pytest.raises(ValueError, match=message):
        config(decision=decision)


def test_shape_filter_options():
    d = config(shape_filter={"measurement_std": 0.05, "gate": 9.0, "samples": "observations",
                             "goal_confidence": 0.0, "process_std": 0.01})
    f = d.to_dict()["planner"]["shape_filter"]
    assert (f["measurement_std"], f["gate"], f["samples"]) == (0.05, 9.0, "Observations")
    assert (f["goal_confidence"], f["process_std"], f["model_error"]) == (0.0, 0.01, 0.3)
    # tracker_std is the shorthand of measurement_std, and the rest may come with it.
    f = config(tracker_std=0.05, shape_filter={"max_rejections": 3}).to_dict()["planner"]
    assert f["shape_filter"]["measurement_std"] == 0.05
    assert f["shape_filter"]["max_rejections"] == 3


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        (dict(shape_filter={"gate": 0.0}), "`shape_filter.gate` = 0: must be finite and > 0"),
        (dict(shape_filter={"measurement_std": -1.0}), "`shape_filter.measurement_std` = -1"),
        (dict(shape_filter={"samples": "raw"}), r"`shape_filter.samples` = \"raw\""),
        (dict(shape_filter={"goal_confidense": 2}), "unknown field `goal_confidense`"),
        (dict(shape_filter=0.1), "`shape_filter` = 0.1: must be a dict"),
        (dict(tracker_std=0.1, shape_filter={"measurement_std": 0.1}), "`tracker_std`: given with"),
        (dict(tracker_std=float("nan")), "`shape_filter.measurement_std` = NaN"),
    ],
)
def test_bad_shape_filters_raise_naming_the_field(kw, message):
    with pytest.raises(ValueError, match=message):
        config(**kw)


PRIOR = {"grasps": [0.0], "dofs": ["x", "y", "yaw"], "length": 20.0}


def test_a_prior_starts_without_initial_motions_and_reaches_the_goal():
    cfg = config(initial_paths=[], prior=PRIOR)
    assert cfg.dof == 3  # from the prior's dofs
    prior = cfg.to_dict()["planner"]["prior"]
    # As dlo run's: points evenly over the length, 2 e-foldings over it.
    assert prior["geometry"]["point_arc_lengths"] == pytest.approx(np.linspace(0, 20, N_T))
    assert prior["model"] == {"translation": 0.1, "rotation": 0.1}
    assert prior["geometry"]["dofs"][2] == {"Rotation": {"gripper": 0, "axis": [0.0, 0.0, 1.0]}}
    assert prior["usage"] == {"Regularised": {"samples": 200.0, "half_life": 2000.0}}
    # The toy cable is a rigid bent rod: its points move with the gripper undiminished.
    planner = dlo.Planner(config(initial_paths=[], prior={**PRIOR, "translation": 0.0,
                                                          "rotation": 0.0}))
    assert planner.phase == "tracking"
    command, r = run_toy(planner)
    assert command.kind == "done", command.message
    assert dlo.mse(toy_points(r), GOALS[0]) <= 0.05
    # Without the prior, no initial motions is no model: the initial fit fails.
    command = dlo.Planner(config(initial_paths=[], dof=3)).step(toy_points(np.zeros(3)),
                                                                 np.zeros(3))
    assert (command.kind, command.failure["stage"]) == ("failed", "InitialFit")


def test_prior_forms():
    general = dict(
        grasps=[0.0, 20.0],
        point_arc_lengths=np.linspace(0.0, 20.0, N_T),
        dofs=[(0, "x"), {"kind": "translation", "axis": [0.0, 1.0, 0.0], "gripper": 1},
              {"kind": "rotation", "axis": [0, 0, 2]}],
        translation=1.0,
        rotation=4.0,
        usage={"samples": 50.0, "half_life": float("inf")},
        kind="diminishing-rigidity",
    )
    prior = config(prior=general).to_dict()["planner"]["prior"]
    assert prior["model"] == {"translation": 0.05, "rotation": 0.2}
    assert prior["geometry"]["dofs"][1] == {
        "Translation": {"gripper": 1, "axis": [0.0, 1.0, 0.0]}
    }
    assert prior["usage"]["Regularised"]["samples"] == 50.0
    for usage, serde in (("start", "Start"), ("alone", "Alone")):
        got = config(prior={**PRIOR, "usage": usage}).to_dict()["planner"]["prior"]["usage"]
        assert got == serde


@pytest.mark.parametrize(
    ("prior", "message"),
    [
        ("diminishing-rigidity", "must be a dict with at least `grasps` and `dofs`"),
        ({"dofs": ["x", "y", "yaw"], "length": 20.0}, "`prior.grasps` = None: required"),
        ({"grasps": [0.0], "length": 20.0}, "`prior.dofs` = None: required"),
        ({**PRIOR, "dofs": ["x", "w", "yaw"]}, r"`prior.dofs\[1\]` = \"w\""),
        ({**PRIOR, "dofs": ["x", "y"]}, "dimension mismatch for `prior.dofs`: expected 3, got 2"),
        ({**PRIOR, "dofs": ["x", "y", (2, "yaw")]}, r"`prior.dofs\[2\].gripper` = 2"),
        ({**PRIOR, "dofs": ["x", "y", {"kind": "rotation", "axis": [0, 0, 0]}]},
         r"`prior.dofs\[2\].axis`"),
        ({**PRIOR, "translation": -1.0}, r"`prior.translation` = -1: must be finite and in \[0, 50\]"),
        ({**PRIOR, "rotation": 51.0}, "`prior.rotation` = 51"),
        ({**PRIOR, "length": 0.0}, "`prior.length` = 0: must be finite and > 0"),
        ({"grasps": [0.0], "dofs": ["x", "y", "yaw"]}, "`prior.point_arc_lengths` = None"),
        ({**PRIOR, "point_arc_lengths": [0.0, 1.0]}, r"`prior.point_arc_lengths` has shape \(2,\)"),
        ({**PRIOR, "point_arc_lengths": [0, 1, 2, 2, 3, 4]},
         r"`prior.point_arc_lengths\[3\]` = 2: must be greater than the one before"),
        ({**PRIOR, "usage": "sometimes"}, r"`prior.usage` = \"sometimes\""),
        ({**PRIOR, "usage": {"samples": 0.0}}, "`prior.usage.samples` = 0: must be finite and > 0"),
        ({**PRIOR, "stiffness": 3}, "`prior`: unknown field `stiffness`"),
        ({**PRIOR, "kind": "finite-elements"}, r"`prior` = \"finite-elements\""),
    ],
)
def test_bad_priors_raise_naming_the_field(prior, message):
    with pytest.raises(ValueError, match=message):
        config(prior=prior)


# ----- the constrained decision keeps the rows given to step ------------------------


def line(r):
    """A linear 2-DOF toy: two tracking points that follow the gripper (x, y)."""
    return np.array([[r[0], r[1], 0.0], [0.5 * r[0], 0.5 * r[1] + 0.1 * r[0], 0.0]])


def line_config(**kw):
    args = dict(goals=[line([20.0, 10.0])], thresholds=[0.01],
                initial_paths=[[[1.0, 0.0], [1.0, 1.0]]], n_max=2000, t_max=50,
                sample_increment=0.5, step_bound=5.0, max_samples_total=600, stall=False,
                goal_test="decisions")
    args.update(kw)
    return dlo.PlannerConfig(**args)


def drive_line(planner, constraints):
    """The loop of a robot whose safety layer knows an obstacle: returns the largest x
    the gripper (and its first tracking point) reached, the last command, the trace."""
    r, largest = np.zeros(2), 0.0
    while True:
        command = planner.step(line(r), r, **constraints(r))
        if command.kind == "move":
            r = r + command.dr
            largest = max(largest, r[0])
        elif command.kind != "goal_reached":
            return largest, command, planner.trace()


def test_the_constrained_decision_keeps_a_row_the_thesiss_law_breaks():
    # The wall x <= 10 between the gripper and its goal at x = 20: one row
    # a . dr <= b, [1, 0] . dr <= 10 - x, linearised at each observation.
    def wall(r):
        return dict(a=[[1.0, 0.0]], b=[10.0 - r[0]], row_ids=[7])

    crossed, _, _ = drive_line(dlo.Planner(line_config(decision="unconstrained")), wall)
    assert crossed > 15.0  # the thesis's law ignores the row and goes through
    kept, command, trace = drive_line(dlo.Planner(line_config()), wall)
    assert kept <= 10.0 + 1e-9
    assert kept > 9.0  # it went up to the wall
    assert command.kind == "failed"  # the goal is behind the wall
    active = [e["ConstrainedDecision"]["active"] for e in trace["events"]
              if "ConstrainedDecision" in e]
    assert {"Other": {"id": 7}} in [kind for a in active for kind in a]


PEG, PEG_RADIUS = np.array([10.5, 6.5]), 2.0


def peg(r):
    """Tracking point 0's gap to a round peg on the straight way to the goal (less a
    margin of 0.2 for the model's error) and the peg's outward normal there."""
    v = line(r)[0][:2] - PEG
    d = np.linalg.norm(v)
    return dict(gaps=[d - PEG_RADIUS - 0.2], normals=[[v[0] / d, v[1] / d, 0.0]],
                gap_points=[0], gap_obstacles=[3])


def closest_to_peg(planner):
    """Runs the line plant with the peg's gap; the point's closest approach to the
    peg's centre and the last command."""
    r, closest = np.zeros(2), np.inf
    while True:
        command = planner.step(line(r), r, **peg(r))
        if command.kind == "move":
            r = r + command.dr
            closest = min(closest, np.linalg.norm(line(r)[0][:2] - PEG))
        elif command.kind != "goal_reached":
            return closest, command


def test_the_constrained_decision_keeps_a_tracking_points_gap():
    # The thesis's law drives tracking point 0 straight through the peg.
    through, command = closest_to_peg(dlo.Planner(line_config(decision="unconstrained")))
    assert command.kind == "done" and through < PEG_RADIUS
    # The constrained decision keeps the point's predicted gap and goes around.
    planner = dlo.Planner(line_config())
    around, command = closest_to_peg(planner)
    assert command.kind == "done", command.message
    assert around >= PEG_RADIUS
    active = [kind for e in planner.trace()["events"] if "ConstrainedDecision" in e
              for kind in e["ConstrainedDecision"]["active"]]
    assert {"TrackingPoint": {"point": 0, "obstacle": 3}} in active


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        (dict(a=[[1.0, 0.0]]), "`a` and `b` go together"),
        (dict(b=[1.0]), "`a` and `b` go together"),
        (dict(a=[[1.0, 0.0]], b=[1.0, 2.0]), r"`b` has shape \(2,\): expected \(1,\)"),
        (dict(a=[[1.0, 0.0, 0.0]], b=[1.0]), r"`a` has shape \(1, 3\): expected \(rows, 2\)"),
        (dict(a=[[1.0, np.nan]], b=[1.0]), r"`a`\[0, 1\] = NaN: must be finite"),
        (dict(a=[[1.0, 0.0]], b=[np.inf]), r"`b`\[0\] = inf: must be finite"),
        (dict(a=[[1.0, 0.0]], b=[1.0], row_ids=[1, 2]), "`row_ids` has 2 entries, expected 1"),
        (dict(row_ids=[1]), "`row_ids` given without the rows"),
        (dict(gaps=[1.0]), "`gaps` and `normals` go together"),
        (dict(gaps=[1.0], normals=[[1.0, 0.0, 0.0]]), "`gap_points` = None: required unless"),
        (dict(gaps=[1.0], normals=[[1.0, 0.0]], gap_points=[0]),
         r"`normals` has shape \(1, 2\): expected \(rows, 3\)"),
        (dict(gaps=[1.0, 2.0], normals=[[1.0, 0.0, 0.0]]), "`normals` has 1 rows, expected one per gap"),
        (dict(gaps=[1.0], normals=[[1.0, 0.0, 0.0]], gap_points=[2]),
         r"`gap_points`\[0\] = 2: must be a tracking point index below 2"),
        (dict(gaps=[np.nan, 1.0], normals=np.zeros((2, 3))), r"`gaps`\[0\] = NaN"),
        (dict(gap_obstacles=[1]), "`gap_points` or `gap_obstacles` given without"),
        (dict(contacts=["peg"]), "`contacts` must be a sequence of ints"),
    ],
)
def test_bad_constraints_raise_naming_the_argument_and_change_nothing(kw, message):
    planner = dlo.Planner(line_config())
    r = np.zeros(2)
    planner.step(line(r), r)
    with pytest.raises(ValueError, match=message):
        planner.step(line(r), r, **kw)
    assert planner.samples == 0 and planner.phase == "initial_motion"
    assert planner.step(line(r), r).kind == "move"


# ----- the MSEs of a command --------------------------------------------------------


def test_mse_is_the_estimates_and_observed_mse_the_observations():
    planner = dlo.Planner(config())
    r = np.zeros(3)
    command = planner.step(toy_points(r), r)
    assert command.mse == command.observed_mse == planner.current_mse == planner.observed_mse
    assert command.mse == pytest.approx(dlo.mse(toy_points(r), GOALS[0]), rel=1e-12)
    # With a tracker's noise, mse is the filter's estimate, observed_mse the raw points'.
    rng = np.random.default_rng(1)
    noisy = dlo.Planner(config(tracker_std=0.3))
    commands = []
    for _ in range(30):
        points = toy_points(r) + rng.normal(0.0, 0.3, (N_T, 3))
        commands.append(noisy.step(points, r))
        r = r + commands[-1].dr
        assert commands[-1].observed_mse == pytest.approx(dlo.mse(points, GOALS[0]), rel=1e-12)
    assert noisy.observed_mse == commands[-1].observed_mse
    assert any(c.mse != c.observed_mse for c in commands)
    assert "observed_mse=" in repr(commands[-1])


# ----- goal rows with a bounded trace ------------------------------------------------


@pytest.mark.parametrize("trace", [(2000, 200), (5, 2), "off"])
def test_goal_rows_are_whole_with_a_bounded_trace(trace):
    two = dict(goals=GOALS, thresholds=[0.05, 0.05])
    full, bounded = dlo.Planner(config(**two)), dlo.Planner(config(trace=trace, **two))
    for planner in (full, bounded):
        command, _ = run_toy(planner)
        assert command.kind == "done", command.message
    rows = full.goal_rows()
    assert len(rows) == 2 and all(row["reached"] for row in rows)
    assert bounded.goal_rows() == rows
    assert bounded.goal_table() == full.goal_table()
    if trace != (2000, 200):
        assert len(bounded.trace()["events"]) < len(full.trace()["events"])


# ----- bad observations, and a plant's exceptions ------------------------------------


class Toy:
    """A plant object for run(plant): the toy cable, failing on request."""

    def __init__(self, fail_apply_after=None, bad_observation_after=None):
        self.r = np.zeros(3)
        self.moves = 0
        self.observations = 0
        self.fail_apply_after = fail_apply_after
        self.bad_observation_after = bad_observation_after

    def observe(self):
        self.observations += 1
        points = toy_points(self.r)
        if self.bad_observation_after is not None and self.observations > self.bad_observation_after:
            points[0, 0] = np.nan
        return points, self.r

    def apply(self, dr):
        if self.fail_apply_after is not None and self.moves >= self.fail_apply_after:
            raise ConnectionError("robot controller went away")
        self.r = self.r + dr
        self.moves += 1


def test_run_takes_a_plant_object():
    plant = Toy()
    trace = dlo.Planner(config()).run(plant)
    assert any("Done" in e for e in trace["events"])
    assert dlo.mse(toy_points(plant.r), GOALS[0]) <= 0.05
    with pytest.raises(TypeError, match="observe\\(\\) and apply\\(dr\\) methods"):
        dlo.Planner(config()).run(object())


def test_a_plant_exception_propagates_and_the_planner_keeps_its_trace():
    planner = dlo.Planner(config(trace="off"))
    plant = Toy(fail_apply_after=40)  # while tracking goal 0
    with pytest.raises(ConnectionError, match="went away"):
        planner.run(plant)
    assert planner.failure["kind"] == "Plant" and planner.failure["operation"] == "Apply"
    assert planner.samples == 40
    trace = planner.trace()
    assert trace["dropped_samples"] == 40 and trace["samples"] == []
    rows = planner.goal_rows()
    assert len(rows) == 1 and not rows[0]["reached"] and rows[0]["samples"] > 0
    assert "| 0 |" in planner.goal_table()


def test_a_bad_observation_in_run_is_a_plant_failure_that_propagates():
    planner = dlo.Planner(config())
    with pytest.raises(ValueError, match=r"`points`\[0, 0\] = NaN"):
        planner.run(Toy(bad_observation_after=60))
    assert planner.failure["operation"] == "Observe"
    assert "ValueError" in planner.failure["message"]
    assert len(planner.trace()["samples"]) == 59
    assert planner.goal_rows()[0]["samples"] > 0


def test_observe_may_return_a_dict_with_constraints():
    state = {"r": np.zeros(2)}

    def observe():
        r = state["r"]
        return {"points": line(r), "r": r, "a": [[1.0, 0.0]], "b": [10.0 - r[0]],
                "contacts": None}

    def apply(dr):
        state["r"] = state["r"] + dr

    planner = dlo.Planner(line_config(max_samples_total=300))
    with pytest.raises(dlo.PlannerError):
        planner.run(observe, apply)
    assert state["r"][0] <= 10.0 + 1e-9
    with pytest.raises(ValueError, match='unknown key "rows"'):
        dlo.Planner(line_config()).run(lambda: {"points": line([0, 0]), "r": [0, 0], "rows": 1},
                                       apply)
    with pytest.raises(ValueError, match="without `points` and `r`"):
        dlo.Planner(line_config()).run(lambda: {"points": line([0, 0])}, apply)


# ----- travel window, recovery, zero step (the library's defaults) ----------------


def test_travel_recovery_and_zero_step():
    default = config().to_dict()["planner"]
    assert default["travel"] is not None and default["recovery"] is not None
    off = config(travel="off", recovery=False).to_dict()["planner"]
    assert off["travel"] is None and off["recovery"] is None
    on = config(travel=True, recovery="on").to_dict()["planner"]
    assert (on["travel"], on["recovery"]) == (default["travel"], default["recovery"])
    given = config(travel={"window": 20.0}, recovery={"patience": 2}, zero_step=0.05)
    planner = given.to_dict()["planner"]
    assert planner["travel"]["window"] == 20.0
    assert planner["travel"]["refit"] == default["travel"]["refit"]
    assert planner["recovery"]["patience"] == 2 and planner["zero_step"] == 0.05


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        (dict(travel="sometimes"), r"`travel` = \"sometimes\": must be \"on\", \"off\""),
        (dict(travel={"window": 0.0}), "`travel.window` = 0"),
        (dict(travel={"windw": 3.0}), "`travel`: unknown field `windw`"),
        (dict(recovery={"patience": 0}), "`recovery.patience` = 0: must be at least 1"),
        (dict(recovery={"patience": "often"}), "`recovery`: invalid type"),
        (dict(recovery=3), "`recovery` = 3: must be"),
        (dict(zero_step=1.0), r"`zero_step` = 1: must lie in \[0, 1\)"),
    ],
)
def test_bad_travel_recovery_and_zero_step_raise(kw, message):
    with pytest.raises(ValueError, match=message):
        config(**kw)
