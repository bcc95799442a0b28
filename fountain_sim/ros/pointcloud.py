"""sensor_msgs/PointCloud2 <-> numpy, with no per-point Python work (no sensor_msgs_py here).

Encoding writes the particle arrays into the message's own ``array('B')`` buffer, viewed as an
(N, 11) float32 array whose rows are ``POINT_DTYPE`` records, so the bytes are produced once (one
numpy concatenate) and never copied again.
Decoding builds a structured dtype from the message's ``PointField`` list (names, offsets,
datatypes, counts, endianness) and views the data through it: any PointCloud2 decodes.

Layout written by ``encode`` (little-endian, packed, 44 bytes a point, ``is_dense`` true):
float32 x, y, z [m], vx, vy, vz [m/s], speed [m/s], density [kg/m^3], pressure [Pa], age [s],
and ``intensity`` (= speed), the field RViz2's "Intensity" colour transformer uses by default.
"""
from __future__ import annotations

import array

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField

#: Field names in the order ``encode`` writes them.
FIELDS = ("x", "y", "z", "vx", "vy", "vz", "speed", "density", "pressure", "age", "intensity")
#: One point as ``encode`` writes it: packed little-endian float32 fields.
POINT_DTYPE = np.dtype({"names": list(FIELDS), "formats": ["<f4"] * len(FIELDS)})

#: PointField datatype constant -> numpy scalar type code (REP-less, but fixed by sensor_msgs).
_DATATYPES = {
    PointField.INT8: "i1", PointField.UINT8: "u1",
    PointField.INT16: "i2", PointField.UINT16: "u2",
    PointField.INT32: "i4", PointField.UINT32: "u4",
    PointField.FLOAT32: "f4", PointField.FLOAT64: "f8",
}


def point_fields() -> list[PointField]:
    """The ``PointField`` list describing ``POINT_DTYPE``."""
    return [PointField(name=name, offset=POINT_DTYPE.fields[name][1], datatype=PointField.FLOAT32, count=1)
            for name in FIELDS]


def encode(header, positions, velocities, density, pressure, age) -> PointCloud2:
    """A PointCloud2 of N particles: positions/velocities (N, 3), density/pressure/age (N,), SI units.

    ``header`` (std_msgs/Header) is used as given: stamp = simulation time, frame_id = fixed frame.
    """
    n = len(positions)
    # The message keeps this buffer as its data; numpy writes into it in place (one float32 row a point,
    # columns in FIELDS order), in a single concatenate: the fastest of the numpy ways measured.
    buffer = array.array("B", [0]) * (n * POINT_DTYPE.itemsize)
    if n:
        rows = np.frombuffer(buffer, dtype=np.float32).reshape(n, len(FIELDS))
        velocities = np.asarray(velocities)
        speed = np.sqrt(np.einsum("ij,ij->i", velocities, velocities)).reshape(n, 1)
        columns = [np.asarray(c).reshape(n, 1) for c in (density, pressure, age)]
        np.concatenate([positions, velocities, speed, *columns, speed], axis=1, out=rows, casting="same_kind")
    # check_fields=True makes the data setter take the array('B') as is instead of copying it.
    return PointCloud2(header=header, height=1, width=n, fields=point_fields(), is_bigendian=False,
                       point_step=POINT_DTYPE.itemsize, row_step=n * POINT_DTYPE.itemsize, data=buffer,
                       is_dense=True, check_fields=True)


def cloud_dtype(msg: PointCloud2) -> np.dtype:
    """The structured dtype of one point of ``msg``, from its fields, point_step and endianness."""
    order = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for field in msg.fields:
        code = _DATATYPES.get(field.datatype)
        if code is None:
            raise ValueError(f"PointCloud2 field {field.name!r}: unknown datatype {field.datatype} "
                             f"(allowed: {sorted(_DATATYPES)})")
        names.append(field.name)
        formats.append((order + code, (field.count,)) if field.count > 1 else order + code)
        offsets.append(field.offset)
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": msg.point_step})


def decode(msg: PointCloud2) -> np.ndarray:
    """The points of any PointCloud2 as a 1-D structured array (``points['speed']`` etc.).

    A view of the message's buffer when rows are contiguous (always, for one-row clouds);
    rows with padding (row_step > width * point_step) are gathered into a copy.
    """
    dtype = cloud_dtype(msg)
    height, width = msg.height, msg.width
    if height * width == 0:
        return np.empty(0, dtype=dtype)
    needed = (height - 1) * msg.row_step + width * msg.point_step
    if len(msg.data) < needed:
        raise ValueError(f"PointCloud2 data: {len(msg.data)} bytes, but {height}x{width} points "
                         f"of {msg.point_step} bytes (row_step {msg.row_step}) need {needed}")
    if height == 1 or msg.row_step == width * msg.point_step:
        return np.frombuffer(msg.data, dtype=dtype, count=height * width)
    rows = np.ndarray((height, width), dtype=dtype, buffer=msg.data, strides=(msg.row_step, msg.point_step))
    return rows.reshape(-1)


def xyz(points: np.ndarray) -> np.ndarray:
    """(N, 3) float32 positions of decoded ``points`` (a copy; contiguous, as viewers want it)."""
    out = np.empty((len(points), 3), dtype=np.float32)
    out[:, 0], out[:, 1], out[:, 2] = points["x"], points["y"], points["z"]
    return out
