"""What a failed start tells the therapist: a udp link that does not answer is the controller
unreachable; a task refused as it is (a drawer with the arm away from its handle) says so itself."""
import pytest

from haptics.drivers.base import DriverLost
from studio.dashboard.live_worker import _message
from studio.session import SessionError

UDP = {"robot": "udp", "controller": ("10.0.0.5", 50000)}


@pytest.mark.parametrize("error", [TimeoutError("udp: no valid state within 10 s"), ConnectionRefusedError(111, "refused"),
                                   DriverLost("udp: no answer")])
def test_a_link_that_fails_is_the_controller_unreachable(error):
    assert _message(error, UDP).startswith("robot: the udp controller at 10.0.0.5:50000 is unreachable (")


def test_a_refused_task_on_the_real_robot_says_why_itself():
    refusal = SessionError("robot: the tool is 0.315 m from the held site 'drawer/grasp/handle' of goal 'open'")
    assert _message(refusal, UDP) == str(refusal)
    assert _message(SessionError("robot: the approach stopped: safety tripped 'force'"), UDP).startswith(
        "robot: the approach stopped")


def test_a_sim_failure_is_reported_as_it_is():
    assert _message(ValueError("difficulty: no level 'x'"), {"robot": "sim"}) == "difficulty: no level 'x'"
