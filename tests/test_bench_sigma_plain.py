"""The bench's plain transcription of eqs. (31)-(34) is the ``sigma`` law, so that the bench
compares two forms of one law (``qpguide bench guidance``)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from qpguide.bench.sigma_plain import PlainSigma
from qpguide.guidance.registry import make_controller
from qpguide.guidance.sigma_law import SigmaGuidance
from tests.factories import poses, references, robots

gains = st.one_of(st.floats(0.1, 10.0),
                  st.tuples(st.floats(0.1, 10.0), st.floats(-0.9, 0.9), st.floats(0.1, 10.0))
                  .map(lambda g: [[g[0], g[1] * math.sqrt(g[0] * g[2])],
                                  [g[1] * math.sqrt(g[0] * g[2]), g[2]]]))


@settings(max_examples=150, deadline=None)
@given(robot=robots(), pose=poses(), ref=references(), t=st.floats(0.0, 30.0),
       priority=st.sampled_from(["position", "heading"]), kr=gains, kphi=st.floats(0.1, 10.0),
       far=st.sampled_from([0.0, 1.0, 20.0]))
def test_plain_transcription_is_the_sigma_law(robot, pose, ref, t, priority, kr, kphi,
                                              far) -> None:  # type: ignore[no-untyped-def]
    """Random robots, poses (near and far: saturated and not), references, gains."""
    x = (pose[0] * far, pose[1] * far, pose[2])
    law = SigmaGuidance(robot, priority=priority, kr=kr, kphi=kphi)
    plain = PlainSigma(robot, priority=priority, kr=kr, kphi=kphi)
    q = law.command(t, x, ref)
    q_plain = plain.command(t, x, ref)
    assert q_plain.shape == q.shape
    assert np.max(np.abs(q_plain - q)) <= 1e-12 * float(np.max(robot.qdot_max))


def test_plain_transcription_saturates_as_the_law_does() -> None:
    """A far pose: the law scales a task (a weight below 1), and so does the transcription."""
    from tests.factories import paper_reference, volksbot

    robot = volksbot()
    law, plain = SigmaGuidance(robot), PlainSigma(robot)
    q = law.command(0.0, (-5.0, 3.0, 1.0), paper_reference())
    assert law.saturated and min(law.weights) < 1.0
    q_plain = plain.command(0.0, (-5.0, 3.0, 1.0), paper_reference())
    assert np.max(np.abs(q_plain - q)) <= 1e-12 * float(np.max(robot.qdot_max))
    # The scaling changed the command: it is not the plain sum of the tasks.
    raw = make_controller("unsaturated", robot).command(0.0, (-5.0, 3.0, 1.0), paper_reference())
    assert np.max(np.abs(raw - q)) > 1.0
