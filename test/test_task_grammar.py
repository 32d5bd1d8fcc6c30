"""The one task grammar (aedist_ros.sim.grammar) and the per-family records
(aedist_ros.sim.families): parsing both spellings, derived ids and labels, held-out tasks."""
from __future__ import annotations

import pytest

from aedist_ros.graph_tasks import parse_task_spec
from aedist_ros.learn.experts import DEFAULT_GRIDS, parse_task_name
from aedist_ros.sim import FAMILIES, Task
from aedist_ros.sim.families import RECORDS, family, held_out_tasks, task_id, task_label
from aedist_ros.sim.grammar import format_task, is_task_text, parse_task


@pytest.mark.parametrize("task", [
    Task.make("tensegrity_incline", incline=10.0, heading=0.0),
    Task.make("ant_goal", goal=(1.5, -2.0)),
    Task.make("ant_direction", direction=-1.0),
    Task.make("point_goal", goal=(0.1, -0.2)),
])
def test_both_spellings_parse_to_the_same_task(task):
    assert parse_task(format_task(task)) == task
    assert parse_task(task.name) == task
    # the graph, the experts and the study all use the one parser
    assert parse_task_spec(format_task(task)) == task and parse_task_name(task.name) == task
    assert is_task_text(task.name) and is_task_text(format_task(task))


def test_bad_task_text():
    for text, words in [("walker:speed=1", "unknown task family 'walker'"),
                        ("ant_direction:direction=left", "number or a tuple"),
                        ("ant_direction:direction", "not key=value"),
                        ("point_goal(goal=1)", "not a task name"), ("", "family:key=value")]:
        with pytest.raises(ValueError, match=words):
            parse_task(text)
    assert not is_task_text("velocity: 1.5") and not is_task_text("{goal: [1, 2]}")


def test_derived_ids_and_labels():
    cases = [(Task.make("ant_direction", direction=1), "dir_p1", "forward (+1)"),
             (Task.make("ant_direction", direction=-1), "dir_m1", "backward (-1)"),
             (Task.make("ant_velocity", velocity=1.5), "vel_1p5", "velocity 1.5"),
             (Task.make("tensegrity_incline", incline=-10, heading=0), "incline_m10",
              "incline -10"),
             (Task.make("tensegrity_incline", incline=5, heading=90), "incline_5_h90",
              "incline 5"),
             (Task.make("ant_goal", goal=(1, -2)), "goal_1_m2", "ant_goal[goal=(1,-2)]"),
             (Task.make("point_goal", goal=(0.1, 0)), "pgoal_0p1_0", "point_goal[goal=(0.1,0)]")]
    for task, tid, label in cases:
        assert (task_id(task), task_label(task)) == (tid, label)


def test_every_family_has_a_record():
    assert set(RECORDS) == set(FAMILIES) == set(DEFAULT_GRIDS)
    for name, rec in RECORDS.items():
        assert rec.env_class().__name__ == FAMILIES[name].split(":")[1]
    assert family("ant_velocity").param_ranges() == {"velocity": (0.0, 3.0)}
    assert family("tensegrity_incline").param_ranges()["incline"] == (-30.0, 30.0)
    with pytest.raises(ValueError, match="unknown task family 'x'; allowed"):
        family("x")


def test_held_out_tasks_come_from_the_record():
    assert [t.p["direction"] for t in held_out_tasks("ant_direction", 4)] == [1, -1, 1, -1]
    with pytest.raises(ValueError, match="even"):
        held_out_tasks("ant_direction", 3)
    a = held_out_tasks("point_goal", 3, seed=1)
    assert a == held_out_tasks("point_goal", 3, seed=1) != held_out_tasks("point_goal", 3, 2)
