"""The safety half of the §8 check on hand-built runs: the step and the words of each first break."""

from __future__ import annotations

import numpy as np

from drmpc.report import SAFETY, FirstBreaks, check_safety, earliest_break
from synthetic_logs import make_log, square, stationary


def test_distance_breaks_name_the_first_step_and_the_pair():
    X = stationary([(0.0, 0.0, 0.0), (2.0, 0.0, 0.0)], 6)  # unit boxes 1 m apart
    X[1, 2:, 0] = [1.03, 1.03, 0.9, 0.9, 0.9]  # 0.03 m apart from step 2, overlapping by 0.1 m from step 4
    chk = check_safety(make_log(X, d_min=0.05))
    assert list(chk["first_break"]) == ["collision", "d_min"]
    # the continuous motion (steps 1 -> 2 and 3 -> 4) breaks before the sampled instants 2 and 4 show it
    assert chk["first_break"]["d_min"]["step"] == 1
    assert chk["first_break"]["d_min"]["detail"].startswith("r1-r2 distance ")
    assert chk["first_break"]["d_min"]["detail"].endswith(" < d_min 0.05 between steps 1 and 2")
    assert chk["first_break"]["collision"]["step"] == 3
    assert chk["first_break"]["collision"]["detail"].endswith("between steps 3 and 4")
    assert chk["first"]["metric"] == "d_min" and chk["first"]["step"] == 1
    assert chk["counts"] == {"injected": 0, "infeasible": 0}


def test_sampled_breaks_are_named_when_the_motion_between_samples_is_clear():
    """A pair that is too close at one instant only, with no motion into it (both robots stand still the
    whole run): the sampled check finds it at that instant; the continuous check finds the same distance."""
    X = stationary([(0.0, 0.0, 0.0), (1.03, 0.0, 0.0)], 3)  # 0.03 m apart throughout
    chk = check_safety(make_log(X, d_min=0.05))
    assert chk["first_break"]["d_min"] == {"step": 0, "detail": "r1-r2 distance 0.03 m < d_min 0.05"}
    assert "collision" not in chk["first_break"]


def test_an_obstacle_touched_is_a_collision_and_a_d_min_break_at_the_same_step():
    X = stationary([(0.0, 0.0, 0.0)], 3)
    X[0, 3, 0] = 0.5  # the body's right face reaches x = 1.0, the obstacle's left face
    chk = check_safety(make_log(X, obstacles=[square(1.5, 0.0)], goals=[(0.0, 0.0)]))
    assert chk["first_break"]["collision"]["step"] == 2  # during the motion 2 -> 3, touching at its end
    assert "touches obstacle o1" in chk["first_break"]["collision"]["detail"]
    # a tie at one step goes to the metric listed first in SAFETY
    assert chk["first"]["metric"] == "collision" and SAFETY.index("collision") < SAFETY.index("d_min")


def test_state_and_input_breaks_respect_their_tolerances():
    X = stationary([(0.0, 0.0, 0.0)], 4)
    X[0, 3, 0] = 1.5  # 0.5 m outside the workspace [-1, 1]
    U = np.zeros((1, 4, 2))
    U[0, 1, 0] = 1.0 + 5e-7  # inside the input tolerance
    U[0, 2, 1] = 1.5 + 0.2  # omega beyond its bound
    log = make_log(X, U, workspace=(-1.0, 1.0, -1.0, 1.0), goals=[(0.0, 0.0)])
    chk = check_safety(log)
    assert chk["first_break"]["state"] == {"step": 3, "detail": "r1 0.5 m outside the workspace"}
    assert chk["first_break"]["input"] == {"step": 2, "detail": "r1 input 0.2 beyond its bound"}
    assert "input" not in check_safety(log, input_tol=0.3)["first_break"]
    assert "state" not in check_safety(log, state_tol=0.6)["first_break"]


def test_injected_failures_are_counted_but_only_real_fallbacks_break_feasibility():
    status = np.full((2, 5), "ok", dtype=object)
    status[0, 1] = status[1, 3] = "fallback"
    log = make_log(stationary([(0.0, 0.0, 0.0), (3.0, 0.0, 0.0)], 5), status=status)
    log.events = [
        {"kind": "fallback", "agent": "r1", "step": 1, "detail": "injected failure"},
        {"kind": "fallback", "agent": "r2", "step": 3, "detail": "Maximum_Iterations_Exceeded"},
    ]
    chk = check_safety(log)
    assert chk["counts"] == {"injected": 1, "infeasible": 1}
    assert chk["first_break"] == {
        "infeasible": {"step": 3, "detail": "r2 solve failed (Maximum_Iterations_Exceeded); fallback applied"}
    }


def test_first_breaks_keep_the_earliest_step_and_the_first_of_a_tie():
    b = FirstBreaks()
    b.hit("d_min", 5, "later")
    b.hit("d_min", 3, "earlier")
    b.hit("d_min", 3, "same step, recorded second")
    b.hit("collision", 3, "tie")
    assert b.ordered(("collision", "d_min", "state")) == {
        "collision": {"step": 3, "detail": "tie"},
        "d_min": {"step": 3, "detail": "earlier"},
    }
    assert "state" not in b and "d_min" in b
    assert earliest_break(b.breaks, ("d_min", "collision")) == {"metric": "d_min", "step": 3, "detail": "earlier"}
    assert earliest_break(b.breaks, ("state",)) is None
