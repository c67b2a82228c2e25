"""The WingLoads of a block of estimates (``messages.loads_block_bytes`` over
``cdr.encode_loads_block``) are, message for message, the bytes ``loads_bytes`` gives for each
estimate, and rclpy reads them back."""
import numpy as np
import pytest

from ullt_ros import Wing
from ullt_ros.estimation.block import SampleBlock
from ullt_ros.estimation.estimator import EstimatorConfig, LoadEstimator, RejectedSample
from ullt_ros.formats.cdr import encode_loads_block
from ullt_ros.formats.messages import loads_block_bytes, loads_bytes
from support.streams import CHORD, U, faulty_stream


@pytest.mark.parametrize("mode", ["harmonic", "state_space"])
def test_block_messages_are_the_per_estimate_bytes(mode):
    cfg = EstimatorConfig(Wing.rectangular(3, CHORD), speed=U, n_stations=8, mode=mode)
    a = LoadEstimator(cfg)
    b = LoadEstimator(cfg, table=a.table, model=a.model)
    samples = faulty_stream(n=2300)
    want = []
    for s in samples:
        try:
            want.append(loads_bytes(a.push(s), "wing"))
        except RejectedSample:
            pass
    got, sizes = [], set()
    for i in range(0, len(samples), 500):
        blk = b.push_block(SampleBlock.of(samples[i:i + 500]))
        for rows, data, size in loads_block_bytes(blk, "wing", mode):
            assert len(data) == rows.size * size
            got += [data[j * size:(j + 1) * size] for j in range(rows.size)]
            sizes.add(size)
    assert got == want
    assert len(sizes) == (2 if mode == "harmonic" else 1)   # with and without the amplitude


@pytest.mark.ros
def test_encode_loads_block_reads_back_with_rclpy():
    from rclpy.serialization import deserialize_message
    from ullt_msgs.msg import WingLoads
    m, n = 3, 4
    rng = np.random.default_rng(1)
    scalars = rng.standard_normal((m, 12))
    arrays = [rng.standard_normal((m, n)) for _ in range(5)] + [np.zeros((m, 0))]
    flags = rng.random((m, n)) > 0.5
    stamps = np.array([-1_500_000_000, 0, 1_700_000_000_123_456_789])
    data, size = encode_loads_block(stamps, "left_wing", mode=1, scalars=scalars,
                                    arrays=arrays, lev_flags=flags,
                                    lev_warning=flags.any(axis=1), status=[0, 64, 3],
                                    valid=[True, False, False])
    for i in range(m):
        msg = deserialize_message(data[i * size:(i + 1) * size], WingLoads)
        assert msg.header.frame_id == "left_wing"
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamps[i]
        assert msg.estimator_mode == 1 and msg.lift_coefficient == scalars[i, 0]
        assert msg.reduced_frequency == scalars[i, 11]
        assert list(msg.suction) == list(arrays[4][i]) and len(msg.lesp_amplitude) == 0
        assert list(msg.lev_flags) == list(flags[i])
        assert msg.status == [0, 64, 3][i] and msg.valid == (i == 0)
    with pytest.raises(ValueError):
        encode_loads_block([2**31 * 10**9], "w", mode=0, scalars=np.zeros((1, 12)),
                           arrays=[np.zeros((1, 0))] * 6, lev_flags=np.zeros((1, 0)),
                           lev_warning=[False], status=[1], valid=[False])
