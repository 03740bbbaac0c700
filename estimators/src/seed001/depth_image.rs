//! Seed 001's §4.1: one person's point cloud mapped to a small gray-scale depth image, the input of the
//! paper's CNNs.
//!
//! The image plane is vertical, passes through the cloud's centre and faces the sensor; each pixel holds
//! the mean signed distance of the points that fall into it, mapped to [0, 1]. The paper leaves some of
//! the geometry open (how points are projected, how far above the highest point the top lies, which way
//! the columns run); [`DepthImageSpec::render`] says what is chosen here.

use glam::{DVec3, Vec2, Vec3};

/// Geometry of the image (defaults = the paper's: 1.0 m wide × 0.6 m tall, 30 × 15 pixels, ±0.5 m depth
/// range, top 0.05 m above the highest point).
///
/// The paper gives the size, the resolution and the depth range; "slightly above the highest point" is
/// all it says of the top, and 0.05 m is this crate's reading. With the defaults a pixel is 1/30 m wide
/// and 0.04 m tall, so the highest point lands in row 1 and row 0 is always empty.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DepthImageSpec {
    /// Columns (the paper's 30).
    pub width_px: usize,
    /// Rows (the paper's 15).
    pub height_px: usize,
    /// Width of the window on the image plane, metres (the paper's 1 m).
    pub width_m: f32,
    /// Height of the window on the image plane, metres (the paper's 0.6 m: head and upper torso).
    pub height_m: f32,
    /// How far the window's top edge lies above the highest point, metres.
    pub top_margin_m: f32,
    /// Signed distance from the plane that maps to pixel value 1 (towards the sensor) or 0 (away), metres
    /// (the paper's 0.5 m).
    pub max_depth_m: f32,
}

impl Default for DepthImageSpec {
    fn default() -> Self {
        DepthImageSpec {
            width_px: 30,
            height_px: 15,
            width_m: 1.0,
            height_m: 0.6,
            top_margin_m: 0.05,
            max_depth_m: 0.5,
        }
    }
}

/// A depth image, row-major, top row first, `width_px` columns; each pixel in [0, 1]: 0 = no point, else
/// 0.5 + mean signed distance / (2 · max_depth_m), clamped to [0, 1]; distances positive towards the
/// sensor.
///
/// Pixel (row, column) is `pixels[row * width + column]`. Columns run left to right as the sensor sees the
/// person (the image is not mirrored). A pixel whose points lie on average `max_depth_m` or more behind
/// the plane also reads 0, the same as an empty one: the paper's mapping cannot tell them apart.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthImage {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// `width · height` values in [0, 1], row-major, top row first.
    pub pixels: Vec<f32>,
}

/// Images with at most this many pixels count their points in an array on the stack, so that rendering
/// allocates only the image it returns (the paper's image has 450).
const STACK_PIXELS: usize = 1024;

impl DepthImageSpec {
    /// The depth image of one person's points, sensor frame (REP-103: x forward, y left, z up, metres; the
    /// sensor at the origin).
    ///
    /// Exactly:
    /// 1. Points with a non-finite coordinate are ignored everywhere below. No point left → an all-zero
    ///    image.
    /// 2. The centre c is the mean of all the points, including those that fall outside the window (legs,
    ///    a bag).
    /// 3. The plane's normal n is the horizontal unit vector from c towards the sensor, so the plane is
    ///    vertical, passes through c and is perpendicular to the horizontal line from the sensor to c. If c
    ///    lies straight above or below the sensor that line has no direction, and n = −x, as for a person
    ///    straight ahead (a choice; the paper does not meet the case).
    /// 4. The horizontal image axis is u = z × n: it points to the sensor's right as the sensor looks at
    ///    the person, and columns grow along it, so column 0 is on the sensor's left and the image is the
    ///    person as the sensor sees them, not mirrored.
    /// 5. Points are projected along n (orthographically, not through the sensor: the paper does not say
    ///    which, and along n a pixel is the same size at every range). With z_top = highest z +
    ///    `top_margin_m`, a point's column is ⌊(u·(p − c) + width_m / 2) · width_px / width_m⌋ and its row
    ///    is ⌊(z_top − p.z) · height_px / height_m⌋. A point whose column or row lies outside the grid is
    ///    dropped: the window is centred horizontally on c, its top is z_top and it extends `height_m`
    ///    down. A point on the border between two pixels goes to the right or lower one, and one on the
    ///    window's right or bottom edge is dropped.
    /// 6. A point's signed distance is d = (p − c)·n, positive when it is closer to the sensor than the
    ///    plane. Points are kept whatever their distance; only the pixel value is clamped.
    /// 7. A pixel with no point is 0; otherwise it is 0.5 + mean(d) / (2 · `max_depth_m`), clamped to
    ///    [0, 1]. A mean of exactly −`max_depth_m` or less also gives 0, indistinguishable from empty.
    ///
    /// Sums are taken in point order, so the image is deterministic. A spec with a size that is not
    /// positive and finite (or a non-finite margin) drops every point and gives an all-zero image.
    /// Rendering allocates only the returned image for images of up to 1024 pixels.
    ///
    /// ```
    /// use bodyscan_estimators::seed001::DepthImageSpec;
    /// use glam::Vec3;
    ///
    /// // One point 3 m ahead at head height: it is the centre, so it lies on the plane (0.5), in the
    /// // middle column, one row down (the top is 0.05 m above it, a row is 0.04 m).
    /// let image = DepthImageSpec::default().render(&[Vec3::new(3.0, 0.0, 1.7)]);
    /// assert_eq!((image.width, image.height), (30, 15));
    /// assert_eq!(image.pixels[30 + 15], 0.5);
    /// assert_eq!(image.pixels.iter().filter(|&&v| v != 0.0).count(), 1);
    /// ```
    pub fn render(&self, points: &[Vec3]) -> DepthImage {
        let (width, height) = (self.width_px, self.height_px);
        let mut pixels = vec![0.0f32; width * height];
        let positive = |v: f32| v.is_finite() && v > 0.0;
        if pixels.is_empty()
            || !positive(self.width_m)
            || !positive(self.height_m)
            || !positive(self.max_depth_m)
            || !self.top_margin_m.is_finite()
        {
            return DepthImage {
                width,
                height,
                pixels,
            };
        }

        // Centre and highest point. The sum is in f64 so that the mean of many points at long range keeps
        // its millimetres.
        let (mut sum, mut n_points, mut top_z) = (DVec3::ZERO, 0usize, f32::NEG_INFINITY);
        for p in points.iter().filter(|p| p.is_finite()) {
            sum += p.as_dvec3();
            n_points += 1;
            top_z = top_z.max(p.z);
        }
        if n_points == 0 {
            return DepthImage {
                width,
                height,
                pixels,
            };
        }
        let centre = (sum / n_points as f64).as_vec3();
        let normal = (-centre.truncate()).try_normalize().unwrap_or(Vec2::NEG_X);
        // z × n, written out: n is horizontal, so u is too.
        let right = Vec2::new(-normal.y, normal.x);
        let top_edge_z = top_z + self.top_margin_m;
        let columns_per_m = width as f32 / self.width_m;
        let rows_per_m = height as f32 / self.height_m;
        let half_width_m = 0.5 * self.width_m;

        // The pixels hold the sums of d while counting; the counts live on the stack unless the image is
        // larger than the paper's by far.
        let mut stack_counts = [0u32; STACK_PIXELS];
        let mut heap_counts = Vec::new();
        let counts: &mut [u32] = if pixels.len() <= STACK_PIXELS {
            &mut stack_counts[..pixels.len()]
        } else {
            heap_counts.resize(pixels.len(), 0);
            &mut heap_counts
        };
        for p in points.iter().filter(|p| p.is_finite()) {
            let offset = (*p - centre).truncate();
            let column = (offset.dot(right) + half_width_m) * columns_per_m;
            let row = (top_edge_z - p.z) * rows_per_m;
            // Written so that a NaN (a spec at the edge of f32) fails the test and drops the point.
            if !(column >= 0.0 && column < width as f32 && row >= 0.0 && row < height as f32) {
                continue;
            }
            let i = row as usize * width + column as usize;
            pixels[i] += offset.dot(normal);
            counts[i] += 1;
        }
        let per_m = 0.5 / self.max_depth_m;
        for (value, &count) in pixels.iter_mut().zip(counts.iter()) {
            if count > 0 {
                *value = (0.5 + *value / count as f32 * per_m).clamp(0.0, 1.0);
            }
        }
        DepthImage {
            width,
            height,
            pixels,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Quat;

    /// Pixel (row, column).
    fn at(image: &DepthImage, row: usize, column: usize) -> f32 {
        image.pixels[row * image.width + column]
    }

    /// The (row, column) of every non-empty pixel, in order.
    fn lit(image: &DepthImage) -> Vec<(usize, usize)> {
        (0..image.height)
            .flat_map(|r| (0..image.width).map(move |c| (r, c)))
            .filter(|&(r, c)| at(image, r, c) != 0.0)
            .collect()
    }

    /// With the default spec: the horizontal offset along u of column `column`'s centre, metres.
    fn column_centre_m(column: usize) -> f32 {
        (column as f32 + 0.5) / 30.0 - 0.5
    }

    /// With the default spec: how far below the highest point the centre of row `row` (≥ 1) lies, metres.
    fn row_centre_below_top_m(row: usize) -> f32 {
        (row as f32 + 0.5) * 0.04 - 0.05
    }

    /// A plate in the plane x = 3 facing the sensor, one point at the centre of every pixel of rows 1..=8
    /// and columns 10..=19, the highest at z = 1.6. Its mean is (3, 0, ·), so the plate is the image plane.
    fn plate() -> Vec<Vec3> {
        let mut points = Vec::new();
        for row in 1..=8 {
            for column in 10..=19 {
                // u = −y for a person straight ahead.
                let y = -column_centre_m(column);
                points.push(Vec3::new(3.0, y, 1.6 - row_centre_below_top_m(row)));
            }
        }
        // The highest points, z = 1.6: 0.05 m below the top edge, so also in row 1 (columns 14 and 15).
        points.push(Vec3::new(3.0, -column_centre_m(14), 1.6));
        points.push(Vec3::new(3.0, -column_centre_m(15), 1.6));
        points
    }

    #[test]
    fn a_plate_on_the_plane_reads_one_half_where_it_lies_and_zero_elsewhere() {
        let image = DepthImageSpec::default().render(&plate());
        assert_eq!(
            (image.width, image.height, image.pixels.len()),
            (30, 15, 450)
        );
        for row in 0..15 {
            for column in 0..30 {
                let covered = (1..=8).contains(&row) && (10..=19).contains(&column);
                let want = if covered { 0.5 } else { 0.0 };
                let got = at(&image, row, column);
                assert!((got - want).abs() < 1e-6, "({row}, {column}): {got}");
            }
        }
    }

    #[test]
    fn distance_from_the_plane_maps_linearly_and_clamps_at_the_depth_range() {
        // Pairs closer and farther by the same amount, at mirrored columns, keep the mean on the plate.
        let mut points = plate();
        let z = 1.6 - row_centre_below_top_m(4);
        let pair = |d: f32, column: usize| {
            [
                Vec3::new(3.0 - d, -column_centre_m(column), z),
                Vec3::new(3.0 + d, column_centre_m(column), z),
            ]
        };
        points.extend(pair(0.25, 2)); // columns 2 (closer) and 27 (farther)
        points.extend(pair(0.5, 4)); // columns 4 and 25: exactly the range
        points.extend(pair(0.8, 6)); // columns 6 and 23: beyond it
        let image = DepthImageSpec::default().render(&points);
        let near = [(2, 0.75), (4, 1.0), (6, 1.0)];
        let far = [(27, 0.25), (25, 0.0), (23, 0.0)];
        for (column, want) in near.into_iter().chain(far) {
            let got = at(&image, 4, column);
            assert!(
                (got - want).abs() < 1e-5,
                "column {column}: {got}, want {want}"
            );
        }
        // Two points in one pixel read their mean distance: +0.3 and −0.1 m → +0.1 m → 0.6 in column 1,
        // and the mirrored pair −0.1 m → 0.4 in column 28.
        let mut points = plate();
        let y = -column_centre_m(1);
        for (x_offset, y) in [(-0.3, y), (0.1, y), (0.3, -y), (-0.1, -y)] {
            points.push(Vec3::new(3.0 + x_offset, y, z));
        }
        let image = DepthImageSpec::default().render(&points);
        assert!(
            (at(&image, 4, 1) - 0.6).abs() < 1e-5,
            "{}",
            at(&image, 4, 1)
        );
        assert!(
            (at(&image, 4, 28) - 0.4).abs() < 1e-5,
            "{}",
            at(&image, 4, 28)
        );
    }

    #[test]
    fn the_top_edge_lies_the_margin_above_the_highest_point() {
        // A row is 0.6 / 15 = 0.04 m. The highest point is 0.05 m below the top edge, so in row
        // ⌊0.05 / 0.04⌋ = 1 and row 0 stays empty; a point 0.10 m below the edge is in row 2, 0.58 m below
        // it in row 14, and 0.62 m below it is under the window and dropped.
        let top = 1.72;
        let points = [
            Vec3::new(3.0, 0.0, top),
            Vec3::new(3.0, 0.0, top - 0.05),
            Vec3::new(3.0, 0.0, top - 0.53),
            Vec3::new(3.0, 0.0, top - 0.57),
        ];
        let image = DepthImageSpec::default().render(&points);
        // On the centre line u = 0 exactly, the border between columns 14 and 15: it goes right, to 15.
        assert_eq!(lit(&image), vec![(1, 15), (2, 15), (14, 15)]);
        // With a margin under one row the highest point is in the top row: 0.01, 0.06, 0.54 and 0.58 m
        // below the edge are rows 0, 1, 13 and 14.
        let spec = DepthImageSpec {
            top_margin_m: 0.01,
            ..DepthImageSpec::default()
        };
        assert_eq!(
            lit(&spec.render(&points)),
            vec![(0, 15), (1, 15), (13, 15), (14, 15)]
        );
    }

    #[test]
    fn columns_grow_to_the_right_as_the_sensor_sees_the_person() {
        // Straight ahead (+x) the sensor's right is −y; to the sensor's left (+y) it is +x; behind (−x) +y.
        let cases = [
            (Vec3::new(3.0, 0.0, 0.0), Vec3::new(0.0, -1.0, 0.0)),
            (Vec3::new(0.0, 3.0, 0.0), Vec3::new(1.0, 0.0, 0.0)),
            (Vec3::new(-3.0, 0.0, 0.0), Vec3::new(0.0, 1.0, 0.0)),
        ];
        for (person, right) in cases {
            // A raised hand on the person's left (the sensor's right) and a lower one on the other side.
            let points = [
                person + right * 0.31 + Vec3::Z * 1.5,
                person - right * 0.31 + Vec3::Z * 1.3,
            ];
            let image = DepthImageSpec::default().render(&points);
            // Columns ⌊(±0.31 + 0.5) · 30⌋ = 24 and 5; rows ⌊0.05 · 25⌋ = 1 and ⌊0.25 · 25⌋ = 6.
            assert_eq!(lit(&image), vec![(1, 24), (6, 5)], "person at {person}");
        }
    }

    #[test]
    fn turning_the_cloud_about_the_sensor_leaves_the_image_unchanged() {
        // A cloud whose points sit at pixel centres, so that rounding in the turn cannot move one across a
        // border: mirrored pairs (u, d) and (−u, −d) keep the centre where it was built.
        let centre = Vec3::new(4.0, 1.0, 1.2);
        let normal = -centre.truncate().normalize();
        let right = Vec2::new(-normal.y, normal.x);
        let at_pixel = |row: usize, column: usize, d: f32| {
            let h = right * column_centre_m(column) + normal * d;
            Vec3::new(
                centre.x + h.x,
                centre.y + h.y,
                1.6 - row_centre_below_top_m(row),
            )
        };
        let mut points = vec![at_pixel(1, 3, 0.1), at_pixel(1, 26, -0.1)];
        points[0].z = 1.6;
        points[1].z = 1.6;
        for k in 0..300 {
            let (row, column) = (1 + k % 14, (k * 11) % 15);
            let d = 0.7 * (k as f32 * 1.7).sin();
            points.push(at_pixel(row, column, d));
            points.push(at_pixel(row, 29 - column, -d));
        }
        let spec = DepthImageSpec::default();
        let image = spec.render(&points);
        assert!(lit(&image).len() > 100, "{}", lit(&image).len());
        for degrees in [37.0f32, 90.0, 180.0, -100.0, 311.0] {
            let turn = Quat::from_rotation_z(degrees.to_radians());
            let turned: Vec<Vec3> = points.iter().map(|&p| turn * p).collect();
            let other = spec.render(&turned);
            assert_eq!(lit(&other), lit(&image), "{degrees}°");
            for (a, b) in image.pixels.iter().zip(&other.pixels) {
                assert!((a - b).abs() < 1e-4, "{degrees}°: {a} vs {b}");
            }
        }
    }

    #[test]
    fn points_outside_the_window_count_in_the_centre_but_not_in_the_image() {
        // Shoulders, feet 1.4 m below them and hands 0.7 m to either side, all in the plane x = 3. The feet
        // stand at y = 0.3, which moves the centre to y = 0.1; they are below the window and the hands are
        // beyond its sides, so only the shoulders are drawn.
        let points = [
            Vec3::new(3.0, 0.12, 1.5),
            Vec3::new(3.0, -0.12, 1.5),
            Vec3::new(3.0, 0.3, 0.1),
            Vec3::new(3.0, 0.3, 0.1),
            Vec3::new(3.0, 0.7, 1.4),
            Vec3::new(3.0, -0.7, 1.4),
        ];
        let image = DepthImageSpec::default().render(&points);
        // u = −(y − 0.1): columns ⌊(−0.02 + 0.5) · 30⌋ = 14 and ⌊(0.22 + 0.5) · 30⌋ = 21, row 1. Had the
        // feet not counted, the centre would be y = 0 and the columns 11 and 18.
        assert_eq!(lit(&image), vec![(1, 14), (1, 21)]);
    }

    #[test]
    fn non_finite_points_are_ignored_and_no_points_give_an_empty_image() {
        let spec = DepthImageSpec::default();
        let clean = plate();
        let mut dirty = clean.clone();
        dirty.insert(3, Vec3::new(f32::NAN, 0.0, 1.0));
        dirty.push(Vec3::new(3.0, 0.0, f32::INFINITY));
        assert_eq!(spec.render(&dirty), spec.render(&clean));
        let empty = spec.render(&[]);
        assert_eq!((empty.width, empty.height), (30, 15));
        assert!(empty.pixels.iter().all(|&v| v == 0.0));
        assert_eq!(spec.render(&[Vec3::NAN]), empty);
        // A spec that cannot hold a point gives an all-zero image rather than NaNs.
        let flat = DepthImageSpec {
            max_depth_m: 0.0,
            ..spec
        };
        assert!(flat.render(&clean).pixels.iter().all(|&v| v == 0.0));
    }

    #[test]
    fn a_person_straight_above_the_sensor_is_seen_as_if_straight_ahead() {
        // Horizontal centre at the sensor: n = −x, u = −y.
        let points = [Vec3::new(0.0, -0.31, 1.5), Vec3::new(0.0, 0.31, 1.3)];
        let image = DepthImageSpec::default().render(&points);
        assert_eq!(lit(&image), vec![(1, 24), (6, 5)]);
    }

    #[test]
    fn images_larger_than_the_stack_counts_render_the_same_way() {
        // 40 × 40 pixels over the same window: the counts go to the heap.
        let spec = DepthImageSpec {
            width_px: 40,
            height_px: 40,
            ..DepthImageSpec::default()
        };
        let image = spec.render(&[Vec3::new(3.0, 0.0, 1.7), Vec3::new(3.2, 0.0, 1.5)]);
        assert_eq!(image.pixels.len(), 1600);
        // Mean x = 3.1: the points are 0.1 m in front of and behind the plane, rows ⌊0.05 · 40 / 0.6⌋ = 3
        // and ⌊0.25 · 40 / 0.6⌋ = 16, column 20.
        assert_eq!(lit(&image), vec![(3, 20), (16, 20)]);
        assert!((at(&image, 3, 20) - 0.6).abs() < 1e-5);
        assert!((at(&image, 16, 20) - 0.4).abs() < 1e-5);
    }
}
