"""SourceLock: the first source's samples are used, another frame's are rejected."""
import pytest

from ullt_ros.estimation.sample import RejectedSample, Sample
from ullt_ros.estimation.source import RELEASE_AFTER, SourceLock


def _s(frame: str, i: int) -> Sample:
    return Sample(i * 1_000_000, heave=0.0, frame_id=frame)


def test_first_frame_is_the_source_and_another_is_rejected():
    lock = SourceLock()
    lock.check(_s("wing", 0), 0.0)
    for i in range(1, 50):
        lock.check(_s("wing", i), i * 1e-3)
        with pytest.raises(RejectedSample) as exc:
            lock.check(_s("sim_b", i), i * 1e-3 + 1e-4)
        assert exc.value.reason == "other_source" and "sim_b" in str(exc.value)
    assert lock.frame_id == "wing" and lock.rejected == 49 and lock.other == "sim_b"


def test_lock_released_after_the_source_falls_silent():
    lock = SourceLock()
    lock.check(_s("wing", 0), 0.0)
    with pytest.raises(RejectedSample):
        lock.check(_s("sim_b", 1), 0.5 * RELEASE_AFTER)
    lock.check(_s("sim_b", 2), 1.01 * RELEASE_AFTER)      # "wing" silent for longer: taken
    assert lock.frame_id == "sim_b"
    with pytest.raises(RejectedSample):
        lock.check(_s("wing", 3), 1.02 * RELEASE_AFTER)


def test_rejections_do_not_keep_the_lock_alive():
    """Only the locked source's own samples refresh it: a flood of another frame does not
    keep a dead source locked."""
    lock = SourceLock()
    lock.check(_s("wing", 0), 0.0)
    t = 0.0
    while t < RELEASE_AFTER - 0.02:
        t += 0.01
        with pytest.raises(RejectedSample):
            lock.check(_s("sim_b", 1), t)
    lock.check(_s("sim_b", 2), RELEASE_AFTER + 0.02)
    assert lock.frame_id == "sim_b"


def test_policy_all_merges_and_unknown_policy_is_refused():
    lock = SourceLock("all")
    for i, f in enumerate(["wing", "sim_b", "", "wing"]):
        lock.check(_s(f, i), i * 1e-3)
    assert lock.rejected == 0
    with pytest.raises(ValueError):
        SourceLock("newest")
