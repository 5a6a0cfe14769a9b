"""dlo.run, dlo.check and dlo.tasks: the simulated tasks from Python."""

import json

import pytest

import dlo


def test_tasks_are_the_thesis_tasks():
    assert dlo.tasks() == ["task-a", "task-b", "task-c", "task-d"]


def test_run_task_a_succeeds_and_returns_summary_json(tmp_path):
    summary = dlo.run("task-a", out=tmp_path)
    assert summary["success"] is True
    assert summary["failure"] is None
    assert summary["scenario"] == "task-a"
    assert all(g["reached"] for g in summary["goals"])
    assert all(g["final_mse"] <= g["threshold"] for g in summary["goals"])
    assert summary["total_samples"] > summary["initial_samples"] > 0
    # The same content as the file the run wrote.
    with open(tmp_path / "summary.json") as f:
        assert json.load(f) == summary
    for name in ("trace.csv", "mse.svg", "shapes.svg"):
        assert (tmp_path / name).stat().st_size > 0


def test_run_is_deterministic_and_takes_overrides():
    a = dlo.run("task-a", n_max=1500)
    b = dlo.run("task-a", n_max=1500)
    assert a["n_max"] == 1500
    for s in (a, b):
        s.pop("wall_seconds")
        s.pop("teach_seconds")
    assert a == b


def test_check_describes_a_task():
    text = dlo.check("task-c")
    assert text.startswith("task-c:")
    assert "N_t = 85" in text


def test_bad_scenarios_raise(tmp_path):
    with pytest.raises(ValueError, match="neither a built-in task nor a file"):
        dlo.run("task-z")
    with pytest.raises(FileNotFoundError, match="cannot read scenario file"):
        dlo.check(tmp_path / "missing.ron")
    bad = tmp_path / "bad.ron"
    bad.write_text("Scenario(\n  name: 3,\n)\n")
    with pytest.raises(ValueError, match=r"bad.ron:\d+:\d+"):
        dlo.check(bad)
    with pytest.raises(ValueError, match="must be one of"):
        dlo.run("task-a", estimator="nope")
    with pytest.raises(ValueError, match="without `estimator`"):
        dlo.run("task-a", estimator_options={"rcond": 1e-6})


def test_run_refuses_sample_counts_past_the_file_formats_limit():
    with pytest.raises(ValueError, match="n_max"):
        dlo.run("task-a", n_max=10**12)
    with pytest.raises(ValueError, match="t_max"):
        dlo.run("task-a", t_max=0)
