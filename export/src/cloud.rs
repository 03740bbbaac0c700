//! LiDAR points and their packed layout in `foxglove.PointCloud` messages.
//!
//! Positions are in the sensor frame (REP-103: x forward, y left, z up), metres. A cloud is
//! *organised*: every ray of the sweep has a point, in firing order, and a miss is a point whose
//! x, y and z are NaN (readers drop those when drawing). The packed record of one point is 28
//! bytes, little-endian, with no padding and every field at an offset that is a multiple of its
//! size, so structured-array readers (numpy, Arrow) can view the data without copying:
//!
//! | field       | offset | type    | unit / meaning                                   |
//! |-------------|--------|---------|--------------------------------------------------|
//! | `x`         | 0      | FLOAT32 | metres, sensor frame                             |
//! | `y`         | 4      | FLOAT32 | metres, sensor frame                             |
//! | `z`         | 8      | FLOAT32 | metres, sensor frame                             |
//! | `intensity` | 12     | FLOAT32 | sensor-model return strength (unitless)          |
//! | `time`      | 16     | FLOAT32 | seconds since the sweep's start                  |
//! | `instance`  | 20     | UINT32  | 0 = background, else person id                   |
//! | `ring`      | 24     | UINT16  | beam (laser) index                               |
//! | `part`      | 26     | UINT16  | body part 1–16, worn part 17–21, 0 = none         |

use foxglove::messages::packed_element_field::NumericType;
use foxglove::messages::PackedElementField;

use bodyscan_sensors::SweepPoint;

/// Bytes between consecutive points in `PointCloud.data`.
pub const POINT_STRIDE_BYTES: u32 = 28;

/// `(name, byte offset, Foxglove numeric type)` of every packed field, in offset order.
///
/// The type codes are Foxglove's `PackedElementField.NumericType` (FLOAT32 = 7, UINT16 = 3,
/// UINT32 = 5), which are *not* ROS `sensor_msgs/PointField` codes (there FLOAT32 = 7 too, but
/// UINT16 = 4 and UINT32 = 6): always go through the enum.
pub const POINT_FIELDS: [(&str, u32, NumericType); 8] = [
    ("x", 0, NumericType::Float32),
    ("y", 4, NumericType::Float32),
    ("z", 8, NumericType::Float32),
    ("intensity", 12, NumericType::Float32),
    ("time", 16, NumericType::Float32),
    ("instance", 20, NumericType::Uint32),
    ("ring", 24, NumericType::Uint16),
    ("part", 26, NumericType::Uint16),
];

/// The `fields` of a bodyscan `PointCloud` message.
pub(crate) fn packed_fields() -> Vec<PackedElementField> {
    POINT_FIELDS
        .iter()
        .map(|&(name, offset, ty)| PackedElementField {
            name: name.to_string(),
            offset,
            r#type: ty as i32,
        })
        .collect()
}

/// Packs points into the layout of [`POINT_FIELDS`]. NaN bit patterns are copied as they are.
pub(crate) fn pack_points(points: &[SweepPoint]) -> Vec<u8> {
    let mut data = Vec::with_capacity(points.len() * POINT_STRIDE_BYTES as usize);
    for p in points {
        data.extend_from_slice(&p.position.x.to_le_bytes());
        data.extend_from_slice(&p.position.y.to_le_bytes());
        data.extend_from_slice(&p.position.z.to_le_bytes());
        data.extend_from_slice(&p.intensity.to_le_bytes());
        data.extend_from_slice(&p.time_s.to_le_bytes());
        data.extend_from_slice(&p.instance.to_le_bytes());
        data.extend_from_slice(&p.ring.to_le_bytes());
        data.extend_from_slice(&p.part.to_le_bytes());
    }
    debug_assert_eq!(data.len(), points.len() * POINT_STRIDE_BYTES as usize);
    data
}

#[cfg(test)]
mod tests {
    use super::*;

    fn type_size(ty: NumericType) -> u32 {
        match ty {
            NumericType::Uint8 | NumericType::Int8 => 1,
            NumericType::Uint16 | NumericType::Int16 => 2,
            NumericType::Uint32 | NumericType::Int32 | NumericType::Float32 => 4,
            NumericType::Float64 => 8,
            NumericType::Unknown => 0,
        }
    }

    #[test]
    fn fields_tile_the_stride_without_gaps_and_are_aligned() {
        let mut next = 0;
        for &(name, offset, ty) in &POINT_FIELDS {
            assert_eq!(offset, next, "{name} leaves a gap or overlaps");
            assert_eq!(offset % type_size(ty), 0, "{name} is misaligned");
            next = offset + type_size(ty);
        }
        assert_eq!(next, POINT_STRIDE_BYTES);
    }

    #[test]
    fn foxglove_type_codes_are_not_ros_codes() {
        // Guards against someone "fixing" the codes to ROS PointField values.
        assert_eq!(NumericType::Float32 as i32, 7);
        assert_eq!(NumericType::Uint16 as i32, 3);
        assert_eq!(NumericType::Uint32 as i32, 5);
    }

    #[test]
    fn packing_puts_each_field_at_its_offset() {
        let p = SweepPoint {
            position: glam::Vec3::new(1.5, -2.0, f32::NAN),
            range_m: 2.5,
            intensity: 0.25,
            ring: 513,
            time_s: 0.05,
            instance: 70_000,
            part: 9,
        };
        let data = pack_points(&[p, p]);
        assert_eq!(data.len(), 2 * POINT_STRIDE_BYTES as usize);
        let rec = &data[POINT_STRIDE_BYTES as usize..];
        let f32_at = |o: usize| f32::from_le_bytes([rec[o], rec[o + 1], rec[o + 2], rec[o + 3]]);
        assert_eq!(f32_at(0), 1.5);
        assert_eq!(f32_at(4), -2.0);
        assert!(f32_at(8).is_nan());
        assert_eq!(f32_at(12), 0.25);
        assert_eq!(f32_at(16), 0.05);
        assert_eq!(
            u32::from_le_bytes([rec[20], rec[21], rec[22], rec[23]]),
            70_000
        );
        assert_eq!(u16::from_le_bytes([rec[24], rec[25]]), 513);
        assert_eq!(u16::from_le_bytes([rec[26], rec[27]]), 9);
    }
}
