"""The batch decoder gives exactly what rosbags' generic deserialiser and bagio's decoders give.

Each bag is read twice: by ``BagReader`` (whose messages go through diffbot.bag_decode) and by a
reference that deserialises every message with rosbags and decodes it with bagio's per-message
functions, as BagReader did before. The items must agree field for field, bit for bit.
"""
import math
import struct

import numpy as np
import pytest

from diffbot import bag_decode, bagio
from diffbot.bag_columns import item_row, read_columns
from diffbot.bagio import ITEM_KINDS, BagReader, BagWriter, Topics
from diffbot.types import BodyTwist, ImuSample, Pose2D, WheelAngles

WANTED = {'/joint_states': 'wheels', '/imu/data': 'imu', '/cmd_vel': 'cmd_vel',
          '/ground_truth/odom': 'truth', '/odom': 'odometry'}
TOPICS = Topics(odometry='/odom')


def generic_items(path):
    """Every wanted message through rosbags' deserialiser and bagio's decoders, in bag order, and
    the reader that decoded them, holding rosbags' count of them and the rejections."""
    from rosbags.rosbag1 import Reader
    reader = BagReader(path, TOPICS)
    store = bagio._typestore()
    items = []
    with Reader(path) as bag:
        conns = [c for c in bag.connections if c.topic in WANTED]
        reader.message_count = sum(c.msgcount for c in conns)
        for c in conns:
            reader._check_type(store, c.topic, c.msgtype, c.msgdef.data, c.msgtype)
        for conn, t_ns, raw in bag.messages(connections=conns):
            items.extend(reader._decode(store, WANTED[conn.topic], conn.topic, conn.msgtype, t_ns * 1e-9, raw))
    return items, reader


def same(a, b) -> bool:
    if type(a) is not type(b):
        return False
    if isinstance(a, np.ndarray):
        return a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True)
    if hasattr(a, '__dataclass_fields__'):
        return all(same(getattr(a, f), getattr(b, f)) for f in a.__dataclass_fields__)
    if isinstance(a, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return a == b


def assert_fast_equals_generic(path):
    reader = BagReader(path, TOPICS)
    fast = list(reader)
    reference, generic = generic_items(path)
    assert len(fast) == len(reference)
    assert reader.message_count == generic.message_count
    mismatched = [i for i, (a, b) in enumerate(zip(fast, reference)) if not same(a, b)]
    assert not mismatched, (fast[mismatched[0]], reference[mismatched[0]])
    assert reader.rejected == generic.rejected
    assert_columns_equal_items(path)
    return fast


def assert_columns_equal_items(path):
    """bag_columns' tables hold what iterating the reader gives, item for item (no odometry:
    it has no table), and the same error where the bag breaks off."""
    reader, items, error = BagReader(path), [], None
    try:
        for item in reader:
            items.append(item)
    except bagio.BagError as exc:
        error = str(exc)
    columns = read_columns(path)
    assert columns.error == error
    assert (columns.rejected, columns.message_count) == (reader.rejected, reader.message_count)
    assert len(columns.code) == len(items)
    for i, item in enumerate(items):
        assert (ITEM_KINDS[columns.code[i]], columns.bag_time[i]) == (item.kind, item.bag_time)
        row = columns.tables[item.kind][columns.row[i]]
        assert np.array_equal(row, np.array(item_row(item)), equal_nan=True), (item, row)


def imu(stamp, rate=0.3, orientation=None, cov=np.diag([4e-4] * 3)):
    return ImuSample(stamp, np.array([0.01, -0.02, rate]), cov,
                     None if orientation is None else np.array(orientation),
                     None if orientation is None else np.diag([1e-3] * 3), np.array([0.1, 0.0, -9.81]))


def write_contract_bag(path, n=60, imu_frame='imu_link'):
    with BagWriter(path) as bag:
        for k in range(n):
            t = 100.0 + 0.01 * k
            bag.imu(t + 0.001, imu(t, 0.3 + 0.01 * k, [0.0, 0.0, math.sin(0.01 * k), math.cos(0.01 * k)]
                                   if k % 2 else None), frame=imu_frame)
            bag.wheels(t + 0.002, WheelAngles(t, 0.1 * k, 0.12 * k), velocities=(0.5, 0.6))
            if k % 5 == 0:
                bag.cmd_vel(t + 0.003, BodyTwist(t, 0.2, -0.4))
                bag.odometry(t + 0.004, t, Pose2D(0.01 * k, -0.02 * k, 0.03 * k), 0.2, -0.4)
                bag.odometry(t + 0.005, t, Pose2D(0.0, 0.0, 0.0), 0.21, -0.39, topic='/odom',
                             twist_cov=np.diag([1e-3, 0, 0, 0, 0, 2e-3]))


def test_contract_bag_decodes_field_for_field_like_the_generic_path(tmp_path):
    path = tmp_path / 'contract.bag'
    write_contract_bag(path)
    items = assert_fast_equals_generic(path)
    assert {i.kind for i in items} == {'imu', 'wheels', 'cmd_vel', 'truth', 'odometry'}


@pytest.mark.parametrize('frame', ['', 'a_rather_long_frame_id_' * 20, 'imu_l\u00efnk'])
def test_empty_long_and_non_ascii_frame_ids_decode_alike(tmp_path, frame):
    path = tmp_path / 'frames.bag'
    write_contract_bag(path, n=12, imu_frame=frame)
    assert_fast_equals_generic(path)


def _joint_state_bag(path, names, positions):
    with BagWriter(path) as bag:
        T = bag.store.types
        for k in range(5):
            t = 50.0 + 0.01 * k
            msg = T[bagio.MSG_JOINT_STATE](header=bag._header(t, ''), name=list(names),
                                           position=np.array(positions, dtype=float) * k,
                                           velocity=np.array([], dtype=float), effort=np.array([1.0, 2.0]))
            bag.write_message('/joint_states', bagio.MSG_JOINT_STATE, t, msg)


@pytest.mark.parametrize('names, positions', [
    (('right_wheel_joint', 'left_wheel_joint'), (0.2, 0.1)),                      # other order
    (('caster', 'left_wheel_joint', 'right_wheel_joint'), (9.0, 0.1, 0.2)),       # more joints
    (('left_wheel_joint', 'right_wheel_joint'), (0.1, 0.2, 0.3)),                 # lengths disagree
    (('left_wheel_joint',), (0.1,)),                                              # a wheel missing
])
def test_joint_states_other_than_the_contract_fall_back_and_decode_alike(tmp_path, names, positions):
    path = tmp_path / 'joints.bag'
    _joint_state_bag(path, names, positions)
    calls = []
    reader = BagReader(path)
    original = bag_decode._chunk_items

    def spy(buf, connections, kinds, generic, *rest):
        return original(buf, connections, kinds, lambda *a: calls.append(a) or generic(*a), *rest)

    bag_decode._chunk_items = spy
    try:
        list(reader)
    finally:
        bag_decode._chunk_items = original
    assert len(calls) == 5                      # every message took the generic path
    assert_fast_equals_generic(path)


def test_joint_states_in_the_contract_layout_take_the_batch_path(tmp_path):
    path = tmp_path / 'contract_joints.bag'
    _joint_state_bag(path, ('left_wheel_joint', 'right_wheel_joint'), (0.1, 0.2))
    calls = []
    with bag_decode.ArrayIndexReader(path) as bag:
        conns = list(bag.connections)
        items = list(bag_decode.read_items(path, bag, conns, {c.id: 'wheels' for c in conns},
                                           lambda *a: calls.append(a) or []))
    assert not calls and [i.reading.right for i in items] == pytest.approx([0.2 * k for k in range(5)])


def test_a_cut_message_is_rejected_as_the_generic_path_rejects_it(tmp_path):
    path = tmp_path / 'cut.bag'
    with BagWriter(path) as bag:
        for k in range(4):
            bag.imu(10.0 + k, imu(10.0 + k))
        raw = bytes(bag.store.serialize_ros1(
            bag.store.deserialize_ros1(bytes(bag.store.serialize_ros1(_imu_msg(bag), bagio.MSG_IMU)),
                                       bagio.MSG_IMU), bagio.MSG_IMU))
        bag._writer.write(bag._conn('/imu/data', bagio.MSG_IMU), int(20e9), raw[:-8])   # 8 bytes short
        bag._writer.write(bag._conn('/imu/data', bagio.MSG_IMU), int(21e9), raw + b'\0')  # 1 byte long
    fast = assert_fast_equals_generic(path)
    assert len(fast) == 4


def _imu_msg(bag):
    T = bag.store.types
    V, Q = T['geometry_msgs/msg/Vector3'], T['geometry_msgs/msg/Quaternion']
    return T[bagio.MSG_IMU](header=bag._header(20.0, 'imu_link'), orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0),
                            orientation_covariance=np.zeros(9), angular_velocity=V(x=0.0, y=0.0, z=0.1),
                            angular_velocity_covariance=np.zeros(9), linear_acceleration=V(x=0.0, y=0.0, z=0.0),
                            linear_acceleration_covariance=np.zeros(9))


def test_special_values_survive_bit_for_bit(tmp_path):
    path = tmp_path / 'special.bag'
    with BagWriter(path) as bag:
        bag.imu(1.0, imu(1.0, rate=math.nan, cov=np.full((3, 3), -1.0)))
        bag.imu(2.0, imu(2.0, rate=-0.0, orientation=[math.nan, 0.0, 0.0, 0.0]))
        bag.imu(3.0, imu(3.0, rate=math.inf, cov=None))
        bag.wheels(4.0, WheelAngles(4.0, -1e300, 5e-324))
        bag.cmd_vel(5.0, BodyTwist(5.0, math.nan, -math.inf))
    assert_fast_equals_generic(path)


def test_lz4_bag_in_many_small_chunks_decodes_alike(tmp_path):
    from rosbags.rosbag1 import Reader, Writer
    plain, packed = tmp_path / 'plain.bag', tmp_path / 'lz4.bag'
    write_contract_bag(plain, n=80)
    writer = Writer(packed)
    writer.set_compression(Writer.CompressionFormat.LZ4)
    writer.chunk_threshold = 2048
    writer.open()
    with Reader(plain) as bag:
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, md5sum=c.digest)
                 for c in bag.connections}
        for conn, t_ns, raw in bag.messages():
            writer.write(conns[conn.id], t_ns, raw)
    writer.close()
    items = assert_fast_equals_generic(packed)
    assert len(items) == len(assert_fast_equals_generic(plain))


def test_bag_time_ties_keep_the_connection_order(tmp_path):
    path = tmp_path / 'ties.bag'
    with BagWriter(path) as bag:
        for k in range(10):
            t = 7.0 + 0.1 * k
            bag.wheels(t, WheelAngles(t, 0.01 * k, 0.01 * k))
            bag.imu(t, imu(t))
            bag.cmd_vel(t, BodyTwist(t, 0.1, 0.0))
    items = assert_fast_equals_generic(path)
    assert [i.kind for i in items[:3]] == ['wheels', 'imu', 'cmd_vel']


def test_record_header_check_rejects_a_record_that_disagrees_with_the_index():
    record = (struct.pack('<I', 4) + b'op=\x02')
    buf = struct.pack('<I', len(record)) + record + struct.pack('<I', 0)
    with pytest.raises(ValueError):
        bag_decode._record_data(buf, 0, 0)


def test_a_damaged_record_ends_the_bag_after_the_messages_before_it(tmp_path):
    from rosbags.rosbag1 import Reader
    path = tmp_path / 'damaged.bag'
    with BagWriter(path) as bag:
        for k in range(20):
            bag.imu(30.0 + 0.01 * k, imu(30.0 + 0.01 * k))
    with Reader(path) as bag:
        entry = bag.indexes[bag.connections[0].id][12]
        at = bag.chunks[entry.chunk_pos].datapos + entry.offset
    data = bytearray(path.read_bytes())
    assert data[at + 8:at + 11] == b'op='
    data[at + 11] = 5                         # the 13th record is no longer message data
    path.write_bytes(bytes(data))
    items = []
    with pytest.raises(bagio.BagError, match='breaks off'):
        for item in BagReader(path):
            items.append(item)
    assert len(items) == 12
    assert_columns_equal_items(path)


def test_header_stamp_reads_the_stamp_of_any_message_with_a_header_and_nan_without_one():
    header = struct.pack('<3I', 7, 1700000000, 250000000) + struct.pack('<I', 4) + b'odom'
    assert bag_decode.header_stamp(header + b'\x00' * 40) == pytest.approx(1700000000.25, abs=1e-6)
    assert bag_decode.header_stamp(header[:12]) == pytest.approx(1700000000.25, abs=1e-6)
    assert math.isnan(bag_decode.header_stamp(header[:11]))
    assert math.isnan(bag_decode.header_stamp(b''))
