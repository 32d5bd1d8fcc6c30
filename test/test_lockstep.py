"""The sim's stepping engine without DDS (aedist_ros.lockstep): lockstep determinism, stale
and dropped actions, the timeout fallback, episode ends, reset and pause, free mode."""
import numpy as np
import pytest

from aedist_ros.lockstep import LockstepEngine, make_slots
from aedist_ros.ros import codec

POINT = ["point_goal:goal=(0.3,-0.2)", "point_goal:goal=(-0.3,0.2)"]


class Clock:
    """A hand-set monotonic clock."""

    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def _engine(n=2, horizon=5, **kw):
    out = []
    clock = kw.pop("clock", Clock())
    slots = make_slots(["a", "b"][:n], POINT[:n], horizon=horizon, env_kwargs={}, seed=0)
    eng = LockstepEngine(slots, lambda k, r: out.append((k, r)), clock=clock, **kw)
    return eng, out, clock


def _pending(out):
    """The latest RUNNING observation per task."""
    last = {}
    for kind, r in out:
        if kind == "observation" and r.done == codec.RUNNING:
            last[r.task] = r
    return last


def _act(o, value=0.05, policy="meta"):
    """An action for ``o`` (point actions clip at +-0.1)."""
    return codec.Action(o.task, o.episode, o.step, np.full(2, value), policy)


def _serve(eng, out, steps, value=0.05):
    """Answer every pending observation ``steps`` times, task by task."""
    for _ in range(steps):
        for o in list(_pending(out).values()):
            if (o.episode, o.step) == (eng.by_id[o.task].episode, eng.by_id[o.task].step):
                assert eng.on_action(_act(o, value)) is None


def test_nothing_is_emitted_before_start_and_start_emits_each_first_state_once():
    eng, out, _ = _engine()
    assert out == [] and not eng.started
    eng.start()
    eng.start()
    assert [(k, r.task, r.step) for k, r in out] == [("observation", "a", 0),
                                                     ("observation", "b", 0)]
    assert eng.task_list().ids == ["a", "b"] and eng.task_list().dims == [(2, 2), (2, 2)]


def test_an_action_steps_its_task_exactly_once_and_emits_the_step_in_order():
    eng, out, _ = _engine()
    eng.start()
    o = _pending(out)["a"]
    out.clear()
    assert eng.on_action(_act(o)) is None
    assert [k for k, _ in out] == ["transition", "reward", "clock", "observation"]
    tr, rw, clk, nxt = (r for _, r in out)
    assert (tr.task, tr.episode, tr.step, tr.policy) == ("a", 0, 0, "meta")
    np.testing.assert_array_equal(tr.s, o.obs)
    np.testing.assert_array_equal(tr.s_next, nxt.obs)
    assert rw.total == tr.reward == nxt.reward and nxt.step == 1
    assert clk == 0.0     # the clock is the slowest task's sim time: b has not moved
    # the same action again is stale, one for another task's shape is dropped
    assert eng.on_action(_act(o)) == "stale"
    assert eng.on_action(codec.Action("a", 0, 1, np.zeros(3))) == "dropped"
    assert eng.on_action(codec.Action("zz", 0, 0, np.zeros(2))) == "dropped"
    assert eng.counters == {"steps": 1, "episodes": 0, "lockstep_timeouts": 0,
                            "dropped_actions": 2, "stale_actions": 1}


def test_the_clock_is_emitted_once_per_round_when_the_slowest_task_advances():
    eng, out, _ = _engine(max_episodes=1, horizon=4)
    eng.start()
    _serve(eng, out, 2)                    # two rounds, a then b
    clocks = [r for k, r in out if k == "clock"]
    assert clocks == [0.0, eng.dt, 2 * eng.dt]      # a's steps at b's time repeat nothing
    o = _pending(out)["a"]
    for step in range(2):                  # a finishes its only episode alone ...
        eng.on_action(_act(o))
        o = _pending(out)["a"]
    assert eng.by_id["a"].finished and [r for k, r in out if k == "clock"] == clocks
    _serve(eng, out, 2)                    # ... and the clock follows b, never backwards
    clocks = [r for k, r in out if k == "clock"]
    assert clocks == sorted(set(clocks)) and clocks[-1] == pytest.approx(4 * eng.dt)
    out.clear()
    eng.reset()                            # a reset starts the clock again at 0
    _serve(eng, out, 1)
    assert [r for k, r in out if k == "clock"] == [0.0, eng.dt]


def test_lockstep_runs_are_identical_whatever_the_order_actions_arrive_in():
    def run(order):
        eng, out, _ = _engine(max_episodes=2)
        eng.start()
        while not eng.finished:
            pend = _pending(out)
            for tid in order:
                o = pend.get(tid)
                s = eng.by_id[tid]
                if o is not None and not s.finished and \
                        (o.episode, o.step) == (s.episode, s.step):
                    eng.on_action(_act(o, 0.03 if tid == "a" else -0.02))
        return [(r.task, r.episode, r.step, r.reward, r.s_next.tobytes())
                for k, r in out if k == "transition"]

    ab, ba = run("ab"), run("ba")
    assert sorted(ab) == sorted(ba) and len(ab) == 2 * 2 * 5


def test_episode_end_emits_the_final_state_and_return_then_resets_or_finishes():
    eng, out, _ = _engine(n=1, horizon=3, max_episodes=2)
    eng.start()
    _serve(eng, out, 3)
    finals = [r for k, r in out if k == "observation" and r.done != codec.RUNNING]
    rets = [r for k, r in out if k == "episode_return"]
    assert len(finals) == 1 and finals[0].step == 3 and finals[0].done == codec.TRUNCATED
    assert len(rets) == 1 and rets[0].length == 3
    trs = [r for k, r in out if k == "transition"]
    assert rets[0].ret == pytest.approx(sum(t.reward for t in trs))
    assert _pending(out)["a"].episode == 1 and _pending(out)["a"].step == 0
    _serve(eng, out, 3)
    assert eng.finished and eng.counters["episodes"] == 2
    n = len(out)
    assert eng.on_action(_act(_pending(out)["a"])) == "stale" and len(out) == n


def test_overdue_tasks_get_the_fallback_and_are_counted():
    clock = Clock()
    eng, out, _ = _engine(action_timeout_s=1.0, fallback="zero", clock=clock)
    eng.start()
    o = _pending(out)["a"]
    clock.t = 0.5
    assert eng.tick() == 0
    eng.on_action(_act(o, 0.04))                     # a answered at 0.5, b never
    clock.t = 1.2
    assert eng.tick() == 1                          # b overdue (1.2 > 1.0), a not (0.7)
    fb = [r for k, r in out if k == "transition" and r.policy == "fallback"]
    assert [t.task for t in fb] == ["b"] and not fb[0].a.any()
    assert eng.counters["lockstep_timeouts"] == 1 and eng.by_id["b"].timeouts == 1
    eng.fallback = "hold"
    o = _pending(out)["a"]
    eng.on_action(_act(o, 0.04))
    clock.t = 10.0
    assert eng.tick() == 2
    held = [r for k, r in out if k == "transition" and r.policy == "fallback"][-2:]
    a_held = next(t for t in held if t.task == "a")
    np.testing.assert_allclose(a_held.a, 0.04)     # hold: a's last action
    with pytest.raises(ValueError, match="fallback 'none': allowed zero, hold"):
        eng.fallback = "none"


def test_pause_keeps_the_action_and_resume_reemits_the_pending_states():
    eng, out, clock = _engine(n=1)
    eng.start()
    o = _pending(out)["a"]
    eng.set_paused(True)
    clock.t = 100.0
    assert eng.tick() == 0                          # no timeouts while paused
    assert eng.on_action(_act(o)) is None and eng.counters["steps"] == 0
    out.clear()
    eng.set_paused(False)
    assert [(k, r.step) for k, r in out] == [("observation", 0)]


def test_reset_returns_every_task_to_episode_zero_with_the_same_first_state():
    eng, out, _ = _engine()
    eng.start()
    first = {t: o.obs.copy() for t, o in _pending(out).items()}
    _serve(eng, out, 7)
    out.clear()
    eng.reset()
    again = _pending(out)
    assert set(again) == {"a", "b"}
    for t in first:
        assert (again[t].episode, again[t].step) == (0, 0)
        np.testing.assert_array_equal(again[t].obs, first[t])


def test_free_mode_steps_every_task_with_the_latest_action():
    eng, out, _ = _engine(mode="free")
    assert eng.on_action(codec.Action("a", 9, 9, np.full(2, 0.07))) is None  # any step
    eng.free_tick()
    trs = [r for k, r in out if k == "transition"]
    assert [(t.task, t.policy) for t in trs] == [("a", "free"), ("b", "free")]
    np.testing.assert_allclose(trs[0].a, 0.07)
    assert not trs[1].a.any()
    assert eng.tick() == 0


def test_bad_construction_is_a_clear_value_error():
    with pytest.raises(ValueError, match="task 'a' .*env_kwargs"):
        make_slots(["a"], POINT[:1], horizon=5, env_kwargs={"nope": 1}, seed=0)
    slots = make_slots(["a"], POINT[:1], horizon=5, env_kwargs={}, seed=0)
    with pytest.raises(ValueError, match="mode 'fast': allowed lockstep, free"):
        LockstepEngine(slots, print, mode="fast")
    with pytest.raises(ValueError, match="at least one task"):
        LockstepEngine([], print)


def _records(out):
    """Per task, its records in emission order (the interleaving of tasks aside)."""
    per: dict = {}
    for kind, r in out:
        if kind != "clock":
            per.setdefault(r.task, []).append((kind, repr(r)))
    return per


def test_batched_stepping_on_threads_gives_each_task_the_same_run():
    def run(threads, order):
        eng, out, _ = _engine(max_episodes=2, step_threads=threads)
        eng.start()
        while not eng.finished:
            pend = _pending(out)
            for tid in order:
                o, s = pend.get(tid), eng.by_id[tid]
                if o is not None and not s.finished and \
                        (o.episode, o.step) == (s.episode, s.step):
                    eng.on_action(_act(o, 0.03 if tid == "a" else -0.02))
        eng.close()
        return _records(out), dict(eng.counters)

    one, c1 = run(1, "ab")
    for threads, order in ((2, "ab"), (2, "ba"), (3, "ba")):
        many, c2 = run(threads, order)
        assert many == one and c2 == c1


def test_batched_stepping_waits_for_every_awaiting_task_and_times_out_the_late_one():
    eng, out, clock = _engine(step_threads=2, action_timeout_s=1.0)
    eng.start()
    a = _pending(out)["a"]
    assert eng.on_action(_act(a)) is None
    assert eng.counters["steps"] == 0                 # b has not answered yet
    assert eng.on_action(_act(a)) == "stale"          # one action per pending step
    clock.t = 2.0
    assert eng.tick() == 1                            # b overdue: fallback, both step
    assert eng.counters["steps"] == 2 and eng.by_id["b"].timeouts == 1
    assert eng.by_id["a"].timeouts == 0
    tr = [r for k, r in out if k == "transition"]
    assert [(r.task, r.policy) for r in tr] == [("a", "meta"), ("b", "fallback")]
    eng.close()
    with pytest.raises(ValueError, match="step_threads"):
        _engine(step_threads=0)
