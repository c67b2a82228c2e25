"""One source of kinematics at a time: a second publisher's samples are not merged in.

Two simulators (or a simulator and a replay) publishing on the same topic would otherwise
hand the estimator an interleaving of two motions, whose derivatives and fits mean nothing.
A ROS subscriber cannot tell the writer of a message under rclpy's EventsExecutor (no message
info), so a source is told by what the samples carry:

* ``frame_id`` (the header's): the first sample's frame is the source; samples of another
  frame are rejected (``other_source``). When another frame has been rejected for
  ``release_after`` seconds (arrival time) with no sample of the locked source in between, the
  lock passes to it (a restarted simulator with another frame is taken up). Each frame's clock
  starts at its own first rejection, not at the locked source's last sample, and does not run
  while no sample of any frame arrives for ``release_after`` or longer: a node that was
  stopped (a stall of its process or of the machine) and finds both sources' samples waiting
  keeps its source, since the locked source's backlog arrives within the release time, even
  when the other frame's clock had started just before the stall.
* two sources with the same frame: their stamps interleave (out of order, repeated or
  jumping). The estimator rejects the samples behind its track (``out_of_order``,
  ``repeated_stamp``) and holds, then forgets, those ahead (a stamp jump it does not follow),
  so it stays on the first source; ``interleaved`` counts such samples while more than one
  publisher is known, for the diagnostics.

``policy="all"`` turns the frame lock off (samples of any frame are used).
"""
from __future__ import annotations

import numpy as np

from ullt_ros.estimation.sample import RejectedSample, Sample

__all__ = ["SourceLock", "POLICIES", "RELEASE_AFTER"]

POLICIES = ("first", "all")
#: s for which another frame must be rejected, with no sample of the locked source, before it
#: is taken: longer than Fast DDS's reliable heartbeat period (3 s), after which a writer
#: resends what a reader lost, so a source whose samples wait for that resend (a burst that
#: overflowed a transport queue) is not released while a second source keeps arriving (seen
#: in CI with 2 s)
RELEASE_AFTER = 5.0
#: other frames whose rejection time is kept at once
MAX_CLOCKS = 16


class SourceLock:
    """The source whose samples are used (see the module docstring)."""

    def __init__(self, policy: str = "first", release_after: float = RELEASE_AFTER):
        if policy not in POLICIES:
            raise ValueError(f"source policy must be one of {', '.join(POLICIES)}")
        self.policy = policy
        self.release_after = float(release_after)
        self.frame_id: str | None = None     # the locked source's frame (None: not locked)
        self.other: str | None = None        # the last other frame seen
        self.rejected = 0                    # samples rejected as another source's
        # per other frame, its first rejection since the locked source's last sample (at most
        # MAX_CLOCKS frames: garbage frame ids cannot grow it)
        self._since: dict[str, float] = {}
        self._last: float | None = None      # arrival of the last sample of any frame

    def check(self, sample: Sample, now: float) -> None:
        """Raise ``RejectedSample('other_source')`` if ``sample`` (arrived at ``now`` [s],
        monotonic) is not the locked source's; otherwise note it."""
        if self.policy == "all":
            return
        self._check(sample.frame_id, now)

    def check_block(self, frame_id: str, now) -> np.ndarray:
        """``check`` of consecutive samples of one ``frame_id`` that arrived at ``now`` (n,)
        [s]: the mask of those used (the others are rejected as ``check`` would)."""
        n = len(now)
        ok = np.ones(n, dtype=bool)
        if self.policy == "all" or not n:
            return ok
        if self.frame_id is None or frame_id == self.frame_id:    # the source's own: only
            self.frame_id = frame_id                               # its arrivals are noted
            self._since.clear()
            self._last = float(now[-1])
            return ok
        for i, t in enumerate(np.asarray(now, dtype=float).tolist()):
            try:
                self._check(frame_id, t)
            except RejectedSample:
                ok[i] = False
        return ok

    def _check(self, frame: str, now: float) -> None:
        gap = 0.0 if self._last is None else now - self._last
        self._last = now
        if gap >= self.release_after and self._since:   # no input at all (a stall): says
            for f in self._since:                # nothing of which source is alive, so it is
                self._since[f] += gap            # not counted
        if self.frame_id is None or frame == self.frame_id:
            self.frame_id = frame
            if self._since:
                self._since.clear()
            return
        since = self._since.get(frame)
        if since is None:
            if len(self._since) < MAX_CLOCKS:
                self._since[frame] = now
        elif now - since >= self.release_after:  # this frame rejected that long: taken
            self.frame_id = frame
            self._since.clear()
            return
        self.other = frame
        self.rejected += 1
        raise RejectedSample(
            "other_source", f"frame_id '{frame}' is not the source in use "
            f"('{self.frame_id}'): a second publisher? (input_sources:=all merges them)")
