"""The batch decoder gives exactly what rosbags' generic deserialiser gives, field for field.

Each bag is read twice: by ``read_bag`` (whose messages are decoded many at a time by
diffbot.bag.decode where they have the contract's layout) and by a reference that deserialises
every message with rosbags and decodes it one by one (diffbot.bag.decode.decode_message). The
readings and the ground truth must agree, bit for bit, and so must the counts of what could not
be decoded.
"""
import math
import struct

import numpy as np
import pytest
from rosbags.rosbag1 import Reader
from rosbags.typesys import Stores, get_typestore

from diffbot.bag import BagWriter, Topics, decode, read_bag, reader as bag_reader
from diffbot.bag.contract import MSG_IMU, MSG_JOINT_STATE
from diffbot.estimation import records
from diffbot.types import BodyTwist, ImuSample, Pose2D, WheelAngles

TOPICS = Topics(odometry='/odom')
WANTED = TOPICS.kinds()


def generic(path):
    """Every wanted message through rosbags' deserialiser and decode_message, in bag order:
    (readings, truth, rejected)."""
    store = get_typestore(Stores.ROS1_NOETIC)
    rows, truth, rejected = [], [], {}
    with Reader(path) as bag:
        conns = [c for c in bag.connections if c.topic in WANTED]
        for conn, t_ns, raw in bag.messages(connections=conns):
            kind = WANTED[conn.topic]
            try:
                msg = store.deserialize_ros1(raw, conn.msgtype)
            except Exception as exc:
                key = f'{conn.topic}/undecodable ({type(exc).__name__})'
                rejected[key] = rejected.get(key, 0) + 1
                continue
            try:
                if kind == 'truth':
                    truth.append(decode.decode_truth(msg))
                else:
                    rows += decode.decode_message(kind, msg, t_ns * 1e-9, lambda: records.readings(1)[0])
            except ValueError as exc:
                key = f'{conn.topic}/{exc}'
                rejected[key] = rejected.get(key, 0) + 1
    return np.array(rows, dtype=records.READING).reshape(-1), np.array(truth, dtype=float).reshape(-1, 4), rejected


def assert_fast_equals_generic(path):
    data = read_bag(path, TOPICS)
    readings, truth, rejected = generic(path)
    assert data.error is None
    assert len(data.readings) == len(readings)
    mismatched = [i for i in range(len(readings)) if data.readings[i].tobytes() != readings[i].tobytes()]
    assert not mismatched, (data.readings[mismatched[0]], readings[mismatched[0]])
    assert data.truth.tobytes() == truth.tobytes()
    assert data.rejected == rejected
    return data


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
    data = assert_fast_equals_generic(path)
    assert set(data.readings['kind'].tolist()) == {records.IMU, records.WHEELS, records.COMMAND, records.ODOMETRY}
    assert len(data.truth) == 12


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
            msg = T[MSG_JOINT_STATE](header=bag._header(t, ''), name=list(names),
                                           position=np.array(positions, dtype=float) * k,
                                           velocity=np.array([], dtype=float), effort=np.array([1.0, 2.0]))
            bag.write_message('/joint_states', MSG_JOINT_STATE, t, msg)


def one_by_one(monkeypatch):
    """The calls of the generic path (one message at a time) while a bag is read."""
    calls, original = [], bag_reader._Read._one

    def spy(self, *args):
        calls.append(args)
        return original(self, *args)
    monkeypatch.setattr(bag_reader._Read, '_one', spy)
    return calls


@pytest.mark.parametrize('names, positions', [
    (('right_wheel_joint', 'left_wheel_joint'), (0.2, 0.1)),                      # other order
    (('caster', 'left_wheel_joint', 'right_wheel_joint'), (9.0, 0.1, 0.2)),       # more joints
    (('left_wheel_joint', 'right_wheel_joint'), (0.1, 0.2, 0.3)),                 # lengths disagree
    (('left_wheel_joint',), (0.1,)),                                              # a wheel missing
])
def test_joint_states_other_than_the_contract_fall_back_and_decode_alike(tmp_path, names, positions, monkeypatch):
    path = tmp_path / 'joints.bag'
    _joint_state_bag(path, names, positions)
    calls = one_by_one(monkeypatch)
    read_bag(path)
    assert len(calls) == 5                      # every message took the generic path
    assert_fast_equals_generic(path)


def test_joint_states_in_the_contract_layout_take_the_batch_path(tmp_path, monkeypatch):
    path = tmp_path / 'contract_joints.bag'
    _joint_state_bag(path, ('left_wheel_joint', 'right_wheel_joint'), (0.1, 0.2))
    calls = one_by_one(monkeypatch)
    data = read_bag(path)
    assert not calls and data.readings['right'].tolist() == pytest.approx([0.2 * k for k in range(5)])


def test_a_cut_message_is_rejected_as_the_generic_path_rejects_it(tmp_path):
    path = tmp_path / 'cut.bag'
    with BagWriter(path) as bag:
        for k in range(4):
            bag.imu(10.0 + k, imu(10.0 + k))
        raw = bytes(bag.store.serialize_ros1(
            bag.store.deserialize_ros1(bytes(bag.store.serialize_ros1(_imu_msg(bag), MSG_IMU)),
                                       MSG_IMU), MSG_IMU))
        bag._writer.write(bag._conn('/imu/data', MSG_IMU), int(20e9), raw[:-8])   # 8 bytes short
        bag._writer.write(bag._conn('/imu/data', MSG_IMU), int(21e9), raw + b'\0')  # 1 byte long
    data = assert_fast_equals_generic(path)
    assert len(data.readings) == 4


def _imu_msg(bag):
    T = bag.store.types
    V, Q = T['geometry_msgs/msg/Vector3'], T['geometry_msgs/msg/Quaternion']
    return T[MSG_IMU](header=bag._header(20.0, 'imu_link'), orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0),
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
    data = assert_fast_equals_generic(packed)
    assert data.readings.tobytes() == assert_fast_equals_generic(plain).readings.tobytes()


def test_bag_time_ties_keep_the_connection_order(tmp_path):
    path = tmp_path / 'ties.bag'
    with BagWriter(path) as bag:
        for k in range(10):
            t = 7.0 + 0.1 * k
            bag.wheels(t, WheelAngles(t, 0.01 * k, 0.01 * k))
            bag.imu(t, imu(t))
            bag.cmd_vel(t, BodyTwist(t, 0.1, 0.0))
    data = assert_fast_equals_generic(path)
    assert data.readings['kind'][:3].tolist() == [records.WHEELS, records.IMU, records.COMMAND]


def test_record_header_check_rejects_a_record_that_disagrees_with_the_index():
    record = (struct.pack('<I', 4) + b'op=\x02')
    buf = struct.pack('<I', len(record)) + record + struct.pack('<I', 0)
    with pytest.raises(ValueError):
        bag_reader._record_data(buf, 0, 0)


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
    data = read_bag(path)
    assert 'breaks off' in data.error
    assert len(data.readings) == 12
