"""Protobuf wire-format reading for the two Foxglove messages a bodyscan dataset holds.

`foxglove.PointCloud` and `foxglove.RawImage` are decoded straight from their wire bytes, so the loader
needs neither the `protobuf` package nor the schemas. The field numbers below are those of the Foxglove
`.proto` files (foxglove/PointCloud.proto, foxglove/PackedElementField.proto, foxglove/RawImage.proto).

Proto3 writers leave out every field that holds its default value (0, an empty string, empty bytes), so
each field here starts at that default: a point field at offset 0 has no offset on the wire at all.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Iterator, List, Tuple, Union

import numpy as np

# Wire types (https://protobuf.dev/programming-guides/encoding/).
VARINT, I64, LEN, I32 = 0, 1, 2, 5

Buffer = Union[bytes, bytearray, memoryview]


class WireError(ValueError):
    """Bytes that are not a well-formed protobuf message of the expected type."""


def read_varint(buf: memoryview, pos: int) -> Tuple[int, int]:
    """The unsigned varint at `pos` and the position after it."""
    result = 0
    shift = 0
    while True:
        if pos >= len(buf):
            raise WireError("message ends inside a varint")
        byte = buf[pos]
        pos += 1
        result |= (byte & 0x7F) << shift
        if not byte & 0x80:
            return result, pos
        shift += 7
        if shift >= 70:
            raise WireError("varint longer than 10 bytes")


def iter_fields(data: Buffer) -> Iterator[Tuple[int, int, Union[int, memoryview]]]:
    """Yields `(field_number, wire_type, value)` for each field of one message, in wire order.

    Varint, 32-bit and 64-bit values are unsigned ints (see `as_int64` for signed ones); a
    length-delimited value is a memoryview into `data`, so large `bytes` fields are not copied.
    """
    buf = memoryview(data).cast("B")
    pos = 0
    end = len(buf)
    while pos < end:
        key, pos = read_varint(buf, pos)
        number, wire_type = key >> 3, key & 7
        if number == 0:
            raise WireError("field number 0")
        if wire_type == VARINT:
            value, pos = read_varint(buf, pos)
        elif wire_type == I64:
            if pos + 8 > end:
                raise WireError(f"field {number}: message ends inside a 64-bit value")
            (value,) = struct.unpack_from("<Q", buf, pos)
            pos += 8
        elif wire_type == LEN:
            size, pos = read_varint(buf, pos)
            if pos + size > end:
                raise WireError(f"field {number}: {size} bytes declared, {end - pos} left")
            value = buf[pos:pos + size]
            pos += size
        elif wire_type == I32:
            if pos + 4 > end:
                raise WireError(f"field {number}: message ends inside a 32-bit value")
            (value,) = struct.unpack_from("<I", buf, pos)
            pos += 4
        else:
            # 3 and 4 are the long-deprecated groups, which no Foxglove schema uses.
            raise WireError(f"field {number}: unsupported wire type {wire_type}")
        yield number, wire_type, value


def as_int64(value: int) -> int:
    """A varint read as a two's-complement int64 (protobuf `int64`, `int32` when negative)."""
    return value - (1 << 64) if value >= 1 << 63 else value


def _expect(number: int, wire_type: int, expected: int, message: str) -> None:
    if wire_type != expected:
        raise WireError(f"{message} field {number}: wire type {wire_type}, expected {expected}")


def decode_timestamp_ns(data: Buffer) -> int:
    """A `google.protobuf.Timestamp` (1 seconds int64, 2 nanos int32) as integer nanoseconds."""
    seconds = nanos = 0
    for number, wire_type, value in iter_fields(data):
        if number == 1:
            _expect(number, wire_type, VARINT, "Timestamp")
            seconds = as_int64(value)
        elif number == 2:
            _expect(number, wire_type, VARINT, "Timestamp")
            nanos = as_int64(value)
    return seconds * 1_000_000_000 + nanos


# foxglove.PackedElementField.NumericType -> little-endian numpy type.
NUMERIC_TYPES = {1: "u1", 2: "i1", 3: "<u2", 4: "<i2", 5: "<u4", 6: "<i4", 7: "<f4", 8: "<f8"}


@dataclass(frozen=True)
class PackedElementField:
    """One per-point field: its name, byte offset within a point and Foxglove NumericType."""

    name: str
    offset: int
    type: int


@dataclass(frozen=True)
class PointCloud:
    """A decoded `foxglove.PointCloud`; `data` is a view into the message bytes.

    Fields: 1 timestamp, 2 frame_id, 3 pose (skipped: bodyscan's clouds are in the frame named by
    `frame_id`), 4 point_stride fixed32, 5 fields (repeated PackedElementField), 6 data bytes.
    """

    timestamp_ns: int
    frame_id: str
    point_stride: int
    fields: List[PackedElementField]
    data: memoryview

    @property
    def dtype(self) -> np.dtype:
        """The structured numpy type of one point, built from `fields` and `point_stride`."""
        return point_dtype(self.fields, self.point_stride)

    def to_numpy(self) -> np.ndarray:
        """The points as a structured array over the message bytes (no copy, read-only)."""
        dtype = self.dtype
        if len(self.data) % dtype.itemsize:
            raise WireError(f"{len(self.data)} bytes of point data is not a whole number of "
                            f"{dtype.itemsize}-byte points")
        return np.frombuffer(self.data, dtype=dtype)


def decode_packed_element_field(data: Buffer) -> PackedElementField:
    """A `foxglove.PackedElementField`: 1 name string, 2 offset fixed32, 3 type enum (varint)."""
    name, offset, numeric_type = "", 0, 0
    for number, wire_type, value in iter_fields(data):
        if number == 1:
            _expect(number, wire_type, LEN, "PackedElementField")
            name = bytes(value).decode("utf-8")
        elif number == 2:
            _expect(number, wire_type, I32, "PackedElementField")
            offset = value
        elif number == 3:
            _expect(number, wire_type, VARINT, "PackedElementField")
            numeric_type = value
    return PackedElementField(name, offset, numeric_type)


def decode_point_cloud(data: Buffer) -> PointCloud:
    """Decodes the wire bytes of one `foxglove.PointCloud` message."""
    timestamp_ns, frame_id, stride, fields, points = 0, "", 0, [], memoryview(b"")
    for number, wire_type, value in iter_fields(data):
        if number == 1:
            _expect(number, wire_type, LEN, "PointCloud")
            timestamp_ns = decode_timestamp_ns(value)
        elif number == 2:
            _expect(number, wire_type, LEN, "PointCloud")
            frame_id = bytes(value).decode("utf-8")
        elif number == 4:
            _expect(number, wire_type, I32, "PointCloud")
            stride = value
        elif number == 5:
            _expect(number, wire_type, LEN, "PointCloud")
            fields.append(decode_packed_element_field(value))
        elif number == 6:
            _expect(number, wire_type, LEN, "PointCloud")
            points = value
    return PointCloud(timestamp_ns, frame_id, stride, fields, points)


def point_dtype(fields: List[PackedElementField], point_stride: int) -> np.dtype:
    """A structured dtype with one member per field at its offset, `point_stride` bytes per point.

    Bytes no field covers (padding) are skipped, so any layout a writer picks decodes the same way.
    """
    if point_stride <= 0:
        raise WireError(f"point_stride {point_stride}")
    names, formats, offsets = [], [], []
    for field in fields:
        fmt = NUMERIC_TYPES.get(field.type)
        if fmt is None:
            raise WireError(f"point field {field.name!r}: unknown NumericType {field.type}")
        if field.name in names:
            raise WireError(f"point field {field.name!r} appears twice")
        if field.offset + np.dtype(fmt).itemsize > point_stride:
            raise WireError(f"point field {field.name!r} at offset {field.offset} runs past the "
                            f"{point_stride}-byte stride")
        names.append(field.name)
        formats.append(fmt)
        offsets.append(field.offset)
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_stride})


# RawImage encodings -> (little-endian numpy type, channels).
IMAGE_ENCODINGS = {
    "32FC1": ("<f4", 1), "16UC1": ("<u2", 1), "mono16": ("<u2", 1), "8UC1": ("u1", 1),
    "mono8": ("u1", 1), "rgb8": ("u1", 3), "bgr8": ("u1", 3), "rgba8": ("u1", 4), "bgra8": ("u1", 4),
}


@dataclass(frozen=True)
class RawImage:
    """A decoded `foxglove.RawImage`; `data` is a view into the message bytes.

    Fields: 1 timestamp, 7 frame_id, 2 width fixed32, 3 height fixed32, 4 encoding, 5 step fixed32
    (bytes per row), 6 data.
    """

    timestamp_ns: int
    frame_id: str
    width: int
    height: int
    encoding: str
    step: int
    data: memoryview

    def to_numpy(self) -> np.ndarray:
        """The image as a (height, width) array (height, width, channels for colour), top row first.

        No copy: rows longer than the pixels (`step` > width × pixel size) become a strided view.
        """
        if self.encoding not in IMAGE_ENCODINGS:
            raise WireError(f"unsupported image encoding {self.encoding!r}")
        fmt, channels = IMAGE_ENCODINGS[self.encoding]
        dtype = np.dtype(fmt)
        row_bytes = self.width * channels * dtype.itemsize
        needed = self.step * (self.height - 1) + row_bytes if self.height else 0
        if self.step < row_bytes or len(self.data) < needed:
            raise WireError(f"{self.width} x {self.height} {self.encoding} image with step {self.step} "
                            f"does not fit its {len(self.data)} bytes")
        shape = (self.height, self.width) if channels == 1 else (self.height, self.width, channels)
        strides = (self.step, channels * dtype.itemsize) + ((dtype.itemsize,) if channels > 1 else ())
        array = np.ndarray(shape, dtype=dtype, buffer=self.data, strides=strides)
        array.flags.writeable = False
        return array


def decode_raw_image(data: Buffer) -> RawImage:
    """Decodes the wire bytes of one `foxglove.RawImage` message."""
    timestamp_ns, frame_id, width, height, encoding, step = 0, "", 0, 0, "", 0
    pixels = memoryview(b"")
    for number, wire_type, value in iter_fields(data):
        if number == 1:
            _expect(number, wire_type, LEN, "RawImage")
            timestamp_ns = decode_timestamp_ns(value)
        elif number == 7:
            _expect(number, wire_type, LEN, "RawImage")
            frame_id = bytes(value).decode("utf-8")
        elif number in (2, 3, 5):
            _expect(number, wire_type, I32, "RawImage")
            if number == 2:
                width = value
            elif number == 3:
                height = value
            else:
                step = value
        elif number == 4:
            _expect(number, wire_type, LEN, "RawImage")
            encoding = bytes(value).decode("utf-8")
        elif number == 6:
            _expect(number, wire_type, LEN, "RawImage")
            pixels = value
    return RawImage(timestamp_ns, frame_id, width, height, encoding, step, pixels)
