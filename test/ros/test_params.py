"""Node parameter table (no ROS): validation and the wing the node builds."""
import math

import pytest

from ullt_ros.ros import params as P


def test_every_default_is_valid():
    for p in P.PARAMS:
        assert P.validate(p.name, p.default) is None, p.name


@pytest.mark.parametrize("name, value", [("lesp_critical", -1.0), ("n_stations", 0),
                                         ("planform", "triangle"), ("estimator_mode", "x"),
                                         ("chord_samples", [0.1]), ("chord_samples", [0.0, 0.1]),
                                         ("span", 0.0), ("moment_reference", 1.5)])
def test_out_of_range_refused(name, value):
    assert P.validate(name, value)


@pytest.mark.parametrize("planform", ["rectangular", "elliptic", "tapered", "samples"])
def test_wing_keeps_span_and_mean_chord(planform):
    v = P.defaults()
    v.update(planform=planform, span=0.3, chord=0.1, taper=0.4,
             chord_samples=[0.2, 0.18, 0.15, 0.05])
    w = P.build_wing(v)
    assert w.span == pytest.approx(0.3, rel=1e-12)
    assert w.mean_chord == pytest.approx(0.1, rel=1e-3)
    assert w.area == pytest.approx(0.03, rel=1e-3)


def test_samples_planform_shape_is_kept():
    v = P.defaults()
    v.update(planform="samples", span=0.4, chord=0.05, chord_samples=[2.0, 1.0])
    w = P.build_wing(v)
    root, tip = w.chord([0.0])[0], w.chord([0.2])[0]
    assert root / tip == pytest.approx(2.0)
    assert math.isclose(w.mean_chord, 0.05, rel_tol=1e-3)


def test_simulator_parameters_are_read_only():
    """kinematics_sim reads its parameters at start: a change at run time is refused, not
    accepted and ignored."""
    from ullt_ros.ros.declare import descriptor
    assert all(p.read_only and descriptor(p).read_only for p in P.SIM_PARAMS)


def test_double_arrays_from_the_parameter_service_are_lists():
    import array
    assert P.validate("wrench_reference", array.array("d", [0.0, 0.1, 0.0])) is None
    assert P.validate("harmonic_amplitudes", array.array("d", [0.3]), P.SIM_PARAMS) is None
    assert P.validate("wrench_reference", array.array("d", [0.0])) is not None
    assert P.coerce("wrench_reference", array.array("d", [1.0, 2.0, 3.0])) == [1.0, 2.0, 3.0]
