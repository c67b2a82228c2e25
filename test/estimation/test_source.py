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


def test_lock_passes_to_a_frame_rejected_for_the_release_time():
    """A silent source keeps the lock until another frame has been rejected for
    RELEASE_AFTER: the clock starts at that frame's first rejection."""
    lock = SourceLock()
    lock.check(_s("wing", 0), 0.0)
    with pytest.raises(RejectedSample):
        lock.check(_s("sim_b", 1), 0.5 * RELEASE_AFTER)
    with pytest.raises(RejectedSample):          # "wing" silent for longer, but "sim_b" has
        lock.check(_s("sim_b", 2), 1.01 * RELEASE_AFTER)     # been rejected for only half
    lock.check(_s("sim_b", 3), 1.51 * RELEASE_AFTER)         # ... now for the whole time
    assert lock.frame_id == "sim_b" and lock.rejected == 2
    with pytest.raises(RejectedSample):
        lock.check(_s("wing", 4), 1.52 * RELEASE_AFTER)


def test_the_release_clock_is_each_frame_s_own():
    """A third frame is not taken on the clock another frame started."""
    lock = SourceLock()
    lock.check(_s("wing", 0), 0.0)
    for i, t in enumerate((0.2, 0.6)):
        with pytest.raises(RejectedSample):
            lock.check(_s("sim_b", 1 + i), t * RELEASE_AFTER)
    with pytest.raises(RejectedSample):
        lock.check(_s("sim_c", 3), 1.21 * RELEASE_AFTER)     # sim_b's clock has run out
    assert lock.frame_id == "wing"
    lock.check(_s("sim_b", 4), 1.22 * RELEASE_AFTER)         # ... and sim_b takes it
    assert lock.frame_id == "sim_b"
    with pytest.raises(RejectedSample):                      # every clock started afresh
        lock.check(_s("sim_c", 5), 2.3 * RELEASE_AFTER)


def test_a_stalled_node_keeps_its_source():
    """The node stopped for longer than RELEASE_AFTER (SIGSTOP, a VM stall) while both
    sources published: when it resumes, the other source's backlog may come first, but the
    locked source's follows within milliseconds, so the lock stays (the arrival-time
    silence of the locked source alone would have handed it to whichever came first)."""
    lock = SourceLock()
    for i in range(100):
        lock.check(_s("wing", i), i * 1e-3)
    resume = 0.099 + 3 * RELEASE_AFTER
    for i in range(100, 200):                    # the backlog: sim_b's first, then interleaved
        with pytest.raises(RejectedSample):
            lock.check(_s("sim_b", i), resume + (i - 100) * 2e-6)
    for i in range(200, 400):
        t = resume + 2e-4 + (i - 200) * 1e-5
        if i % 2:
            with pytest.raises(RejectedSample):
                lock.check(_s("sim_b", i), t)
        else:
            lock.check(_s("wing", i), t)
    assert lock.frame_id == "wing" and lock.rejected == 200


def test_a_stall_right_after_the_other_frame_keeps_the_source():
    """The same stall, but the last sample before it was the other frame's (its clock had
    started): the stall's silence is not counted, so its backlog coming first does not take
    the lock (before, it did at once: seen in CI, test_sources over DDS with a core hogged).
    Without the locked source after the stall, the other frame is taken RELEASE_AFTER later."""
    def stalled():
        lock = SourceLock()
        for i in range(100):
            lock.check(_s("wing", i), i * 1e-3)
            with pytest.raises(RejectedSample):
                lock.check(_s("sim_b", i), i * 1e-3 + 5e-4)
        return lock, 0.0995 + RELEASE_AFTER + 1.0
    lock, resume = stalled()
    for i in range(100, 200):
        with pytest.raises(RejectedSample):
            lock.check(_s("sim_b", i), resume + (i - 100) * 2e-6)
    lock.check(_s("wing", 200), resume + 1e-3)
    assert lock.frame_id == "wing"
    lock, resume = stalled()                      # the locked source does not come back
    with pytest.raises(RejectedSample):
        lock.check(_s("sim_b", 100), resume)
    with pytest.raises(RejectedSample):
        lock.check(_s("sim_b", 101), resume + 0.99 * RELEASE_AFTER)
    lock.check(_s("sim_b", 102), resume + 1.01 * RELEASE_AFTER)
    assert lock.frame_id == "sim_b"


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
