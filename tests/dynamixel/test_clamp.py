"""The last line of defence: no goal position outside the configured limits ever leaves the bus."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from keyrobot.dynamixel.bus import DynamixelBus
from keyrobot.dynamixel.emulator import emulated_bus
from keyrobot.dynamixel.joints import JointSpec
from keyrobot.dynamixel.protocol import parse_packet
from keyrobot.dynamixel.stream_frames import SyncWriteFrame
from keyrobot.errors import InputError


class RecordingTransport:
    """Stands in for the SDK transport and keeps every sync/bulk write."""

    is_open = True

    def __init__(self):
        self.sent: list[dict[int, bytes]] = []

    def sync_write(self, address, length, data):
        self.sent.append(dict(data))
        return 0

    @property
    def stream(self):
        return self

    pending = False

    @staticmethod
    def write_frame(address, size, ids):
        return SyncWriteFrame(address, size, ids)

    def send(self, packet, reply=None):
        """The streaming path: keep what its packet puts on the wire."""
        params = parse_packet(packet).params
        size = params[2] | params[3] << 8
        self.sent.append({params[k]: params[k + 1 : k + 1 + size] for k in range(4, len(params), size + 1)})
        return 0

    def bulk_write(self, items):
        self.sent.append({sid: raw for sid, _, raw in items})
        return 0


joint_configs = st.lists(
    st.tuples(
        st.sampled_from(["XM430-W350", "XL330-M288", "XL-320", "MX-64"]),
        st.sampled_from([1, -1]),
        st.integers(-300, 300),
        st.floats(-2.5, 2.4),
        st.floats(0.01, 2.5),
    ),
    min_size=1,
    max_size=6,
)
goal_values = st.floats(allow_nan=True, allow_infinity=True) | st.floats(-10, 10)


def make_joints(configs):
    joints = []
    for k, (model, sign, offset, lo, width) in enumerate(configs):
        hi = min(lo + width, 2.5)
        if model == "XL-320":  # 300° servo: 512 -+ (20 + 2.3 rad x 195.4) stays inside 0..1023
            offset, lo, hi = offset // 15, max(lo, -2.3), min(hi, 2.3)
        if hi - lo < 0.01:
            lo = hi - 0.01
        joints.append(JointSpec(f"j{k}", k + 1, model, sign, offset, lo, hi))
    return joints


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(configs=joint_configs, data=st.data())
def test_every_sent_goal_is_inside_the_limits(configs, data):
    joints = make_joints(configs)
    bus = DynamixelBus("/dev/null", joints)
    fake = RecordingTransport()
    bus._transport = fake  # the bus's only path to the wire
    q = np.array(data.draw(st.lists(goal_values, min_size=len(joints), max_size=len(joints))))
    if np.isnan(q).any():
        with pytest.raises(InputError, match="NaN"):
            bus.write_goal_positions(q)
        assert fake.sent == []
        return
    clamped = bus.write_goal_positions(q)
    (sent,) = fake.sent
    for k, j in enumerate(bus.joints):
        ticks = j.model.register("goal_position").decode(sent[j.servo_id])
        assert j.tick_low <= ticks <= j.tick_high
        position = (ticks - j.model.position_centre - j.offset_ticks) * j.sign / j.model.ticks_per_radian
        assert j.min_position - 1e-9 <= position <= j.max_position + 1e-9
        with np.errstate(over="ignore"):
            exact = j.ticks(q[k]) if math.isfinite(q[k]) else math.copysign(math.inf, q[k] * j.sign)
        inside = j.tick_low - 0.5 <= exact <= j.tick_high + 0.5
        assert clamped[k] == (not inside or not j.tick_low <= round(exact) <= j.tick_high)
        if not clamped[k]:
            assert ticks == round(exact)


def test_wrong_shape_and_direct_register_writes_are_refused():
    bus = DynamixelBus("/dev/null", [JointSpec("a", 1), JointSpec("b", 2)])
    bus._transport = RecordingTransport()
    with pytest.raises(InputError, match=r"shape \(3,\); expected \(2,\)"):
        bus.write_goal_positions([0.0, 0.0, 0.0])
    with pytest.raises(
        InputError, match=r"servo 1 \(a\): goal_position=4000 ticks outside the configured limits 1024..3072"
    ):
        bus.write_register("a", "goal_position", 4000)
    with pytest.raises(InputError, match=r"goal_position=10 ticks outside the configured limits"):
        bus.write_group("goal_position", [10, 2048])
    assert bus._transport.sent == []


def test_clamp_end_to_end_through_the_emulator():
    joints = [
        JointSpec("a", 1, min_position=-0.3, max_position=0.2),
        JointSpec("b", 2, sign=-1, min_position=-1.0),
    ]
    with emulated_bus(joints) as emu, DynamixelBus(emu.port, joints) as bus:
        for q in ([5.0, -5.0], [-np.inf, np.inf], [0.1, 0.1], [1e300, -1e300]):
            bus.write_goal_positions(q)
        record = emu.goal_record()
        for j in bus.joints:
            ticks = [t for _, t in record[j.servo_id]]
            assert len(ticks) == 4 and all(j.tick_low <= t <= j.tick_high for t in ticks)
        assert bus.stats.clamped == 6
