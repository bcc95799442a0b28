"""PointCloud2 <-> numpy: the layout the node publishes, and decoding of clouds from anyone else."""
from __future__ import annotations

import array

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

from fountain_sim.ros import pointcloud as pc


def _particles(n, seed=0, dtype=np.float64):
    rng = np.random.default_rng(seed)
    return dict(positions=rng.uniform(-1, 2, (n, 3)).astype(dtype),
                velocities=rng.normal(0, 3, (n, 3)).astype(dtype),
                density=rng.uniform(900, 1100, n).astype(dtype),
                pressure=rng.uniform(0, 5e4, n).astype(dtype),
                age=rng.uniform(0, 8, n).astype(dtype))


def test_encode_layout_is_packed_little_endian_float32():
    msg = pc.encode(Header(frame_id="fountain"), **_particles(7))
    assert [f.name for f in msg.fields] == list(pc.FIELDS)
    assert all(f.datatype == PointField.FLOAT32 and f.count == 1 for f in msg.fields)
    assert [f.offset for f in msg.fields] == [4 * i for i in range(len(pc.FIELDS))]
    assert (msg.height, msg.width, msg.point_step, msg.row_step) == (1, 7, 44, 7 * 44)
    assert msg.is_bigendian is False and msg.is_dense is True
    assert msg.header.frame_id == "fountain"
    assert isinstance(msg.data, array.array) and len(msg.data) == 7 * 44


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_roundtrip_through_cdr_keeps_every_field(dtype):
    src = _particles(1000, dtype=dtype)
    header = Header(frame_id="fountain")
    header.stamp.sec, header.stamp.nanosec = 12, 500_000_000
    wire = serialize_message(pc.encode(header, **src))
    msg = deserialize_message(wire, PointCloud2)
    points = pc.decode(msg)
    assert points.shape == (1000,)
    f32 = lambda a: np.asarray(a, dtype=np.float32)  # noqa: E731
    np.testing.assert_array_equal(pc.xyz(points), f32(src["positions"]))
    for i, name in enumerate(("vx", "vy", "vz")):
        np.testing.assert_array_equal(points[name], f32(src["velocities"][:, i]))
    speed = np.linalg.norm(f32(src["velocities"]).astype(np.float64), axis=1)
    np.testing.assert_allclose(points["speed"], speed, rtol=1e-6)
    np.testing.assert_array_equal(points["intensity"], points["speed"])
    for name in ("density", "pressure", "age"):
        np.testing.assert_array_equal(points[name], f32(src[name]))
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 500_000_000)


def test_empty_cloud():
    msg = pc.encode(Header(), np.empty((0, 3)), np.empty((0, 3)), [], [], [])
    assert msg.width == 0 and len(msg.data) == 0
    points = pc.decode(deserialize_message(serialize_message(msg), PointCloud2))
    assert points.shape == (0,) and points.dtype.names == pc.FIELDS
    assert pc.xyz(points).shape == (0, 3)


def _foreign_cloud(records: np.ndarray, fields, height, width, row_step, bigendian):
    """A cloud as another driver might build it, rows padded to ``row_step`` bytes."""
    raw = records.tobytes()
    step = records.dtype.itemsize
    data = b"".join(raw[r * width * step:(r + 1) * width * step].ljust(row_step, b"\xee") for r in range(height))
    return PointCloud2(height=height, width=width, fields=fields, is_bigendian=bigendian, point_step=step,
                       row_step=row_step, data=array.array("B", data), is_dense=False)


@pytest.mark.parametrize("bigendian", [False, True])
def test_decode_foreign_layout(bigendian):
    """float64 xyz, a uint16 ring, a 3-count float32 normal, padding inside points and after rows."""
    order = ">" if bigendian else "<"
    dtype = np.dtype({"names": ["x", "y", "z", "ring", "normal"],
                      "formats": [order + "f8"] * 3 + [order + "u2", (order + "f4", (3,))],
                      "offsets": [0, 8, 16, 26, 28], "itemsize": 48})
    fields = [PointField(name="x", offset=0, datatype=PointField.FLOAT64, count=1),
              PointField(name="y", offset=8, datatype=PointField.FLOAT64, count=1),
              PointField(name="z", offset=16, datatype=PointField.FLOAT64, count=1),
              PointField(name="ring", offset=26, datatype=PointField.UINT16, count=1),
              PointField(name="normal", offset=28, datatype=PointField.FLOAT32, count=3)]
    height, width = 3, 5
    records = np.zeros(height * width, dtype=dtype)
    records["x"] = np.arange(15) * 0.5
    records["y"] = -np.arange(15)
    records["z"] = 1e-3 * np.arange(15)
    records["ring"] = np.arange(15) % 4
    records["normal"] = np.arange(45, dtype=np.float32).reshape(15, 3)
    msg = _foreign_cloud(records, fields, height, width, row_step=width * 48 + 16, bigendian=bigendian)
    points = pc.decode(deserialize_message(serialize_message(msg), PointCloud2))
    assert points.shape == (15,)
    for name in ("x", "y", "z", "ring", "normal"):
        np.testing.assert_array_equal(points[name], records[name])
    np.testing.assert_array_equal(pc.xyz(points)[:, 0], (np.arange(15) * 0.5).astype(np.float32))


def test_decode_rejects_truncated_data_and_unknown_datatype():
    msg = pc.encode(Header(), **_particles(4))
    msg.data = array.array("B", msg.data[:100])
    with pytest.raises(ValueError, match="need 176"):
        pc.decode(msg)
    bad = PointCloud2(height=1, width=1, point_step=4, row_step=4, data=array.array("B", bytes(4)),
                      fields=[PointField(name="x", offset=0, datatype=42, count=1)])
    with pytest.raises(ValueError, match="'x': unknown datatype 42"):
        pc.decode(bad)
