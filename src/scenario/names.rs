//! Every frame id and topic a run writes, registered once with the key that introduced it. A name used
//! twice — directly, or through a derived frame such as `<pan>_scanner` or `<camera>_optical` — is one
//! problem at the later key that names the earlier one.

use std::collections::BTreeMap;

use bodyscan_export::{camera_topic, PEOPLE_TOPIC, SCENE_TOPIC, TF_TOPIC, WORLD_FRAME};

use super::{KeyPath, Problems};

/// The platform's frame id.
pub const PLATFORM_FRAME: &str = "platform";

/// Who owns a frame id or topic.
#[derive(Clone, Debug)]
struct Owner {
    /// The key that introduced it (empty for the built-in ones).
    key: KeyPath,
    /// What it is, e.g. "the optical frame of camera `front`".
    what: String,
}

/// What one sensor, pan scanner, camera or IMU adds to the file.
pub struct Entry<'a> {
    /// `sensor`, `pan scanner`, `camera` or `IMU`.
    pub kind: &'a str,
    /// Its name: its own frame id and the topic component `/sensors/<name>/…`.
    pub name: &'a str,
    /// Frames derived from the name: (suffix, what it is), e.g. `("_optical", "optical frame")`.
    pub derived: &'a [(&'a str, &'a str)],
    /// Its topics' last components, e.g. `points`, `scan`.
    pub streams: &'a [&'a str],
}

/// The registry of frame ids and topics of one run.
#[derive(Debug)]
pub struct Names {
    frames: BTreeMap<String, Owner>,
    topics: BTreeMap<String, Owner>,
    /// Names must also be ROS 2 name tokens (`output.profile = "ros2"`).
    ros2: bool,
}

impl Names {
    /// The built-in frames (`world`, `platform`) and topics (`/tf`, `/labels/people`, `/scene`).
    pub fn new() -> Names {
        let owner = |key: &str, what: &str| Owner {
            key: KeyPath::parse(key).unwrap_or_default(),
            what: what.to_string(),
        };
        Names {
            frames: [
                (WORLD_FRAME, owner("", "the world frame")),
                (PLATFORM_FRAME, owner("platform", "the platform frame")),
            ]
            .into_iter()
            .map(|(n, o)| (n.to_string(), o))
            .collect(),
            topics: [TF_TOPIC, PEOPLE_TOPIC, SCENE_TOPIC]
                .into_iter()
                .map(|t| (t.to_string(), owner("", "a topic of every run")))
                .collect(),
            ros2: false,
        }
    }

    /// [`Names::new`] for a recording in the ros2 profile, where every name is also a ROS 2 name token.
    pub fn for_ros2() -> Names {
        Names {
            ros2: true,
            ..Names::new()
        }
    }

    /// Whether `name` may be a frame id and topic component (letters, digits, `_`, `-`); else a problem.
    pub fn valid(problems: &mut Problems, key: &KeyPath, name: &str) -> bool {
        let ok = !name.is_empty()
            && name
                .chars()
                .all(|ch| ch.is_ascii_alphanumeric() || ch == '_' || ch == '-');
        if !ok {
            problems.push(
                key.clone(),
                format!("{name:?} cannot be a frame id and topic"),
                "use letters, digits, _ and - only",
            );
        }
        ok
    }

    /// Registers `entry`'s frames and topics under `key`: one problem per earlier owner it clashes with.
    /// Returns whether it was free (and valid).
    pub fn register(&mut self, problems: &mut Problems, key: &KeyPath, entry: &Entry) -> bool {
        if !Names::valid(problems, key, entry.name) {
            return false;
        }
        if self.ros2 && !bodyscan_export::ros2::is_ros_name_token(entry.name) {
            problems.push(
                key.clone(),
                format!(
                    "{:?} is not a ROS 2 name, which its topics need with output.profile = \"ros2\"",
                    entry.name
                ),
                "start it with a letter or _ and use letters, digits and _ only (no -)",
            );
            return false;
        }
        let Entry {
            kind,
            name,
            derived,
            streams,
        } = entry;
        let frames = std::iter::once((name.to_string(), format!("the frame of {kind} `{name}`")))
            .chain(derived.iter().map(|(suffix, what)| {
                (
                    format!("{name}{suffix}"),
                    format!("the {what} of {kind} `{name}`"),
                )
            }));
        let topics = streams.iter().map(|stream| {
            (
                camera_topic(name, stream),
                format!("a topic of {kind} `{name}`"),
            )
        });
        let mut reported: Vec<String> = Vec::new();
        let mut free = true;
        for (table, items, noun) in [
            (&mut self.frames, frames.collect::<Vec<_>>(), "frame"),
            (&mut self.topics, topics.collect::<Vec<_>>(), "topic"),
        ] {
            for (id, what) in items {
                if let Some(earlier) = table.get(&id) {
                    free = false;
                    let earlier_key = earlier.key.to_string();
                    if reported.contains(&earlier_key) {
                        continue;
                    }
                    let place = if earlier.key.0.is_empty() {
                        String::new()
                    } else {
                        format!(" (`{earlier_key}`)")
                    };
                    problems.push(
                        key.clone(),
                        format!("{noun} `{id}`, {what}, is already {}{place}", earlier.what),
                        "rename one of them",
                    );
                    reported.push(earlier_key);
                    continue;
                }
                table.insert(
                    id,
                    Owner {
                        key: key.clone(),
                        what,
                    },
                );
            }
        }
        free
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(text: &str) -> KeyPath {
        KeyPath::parse(text).unwrap()
    }

    const CAMERA: (&str, &str) = ("_optical", "optical frame");
    const SCANNER: (&str, &str) = ("_scanner", "scanner frame");

    fn camera(name: &str) -> Entry<'_> {
        Entry {
            kind: "camera",
            name,
            derived: &[CAMERA],
            streams: &["image", "calibration"],
        }
    }

    fn sensor(name: &str) -> Entry<'_> {
        Entry {
            kind: "sensor",
            name,
            derived: &[],
            streams: &["points"],
        }
    }

    #[test]
    fn a_camera_named_like_another_cameras_optical_frame_is_one_problem_naming_both_keys() {
        for (first, second) in [("x", "x_optical"), ("x_optical", "x")] {
            let mut names = Names::new();
            let mut problems = Problems::default();
            assert!(names.register(&mut problems, &key("cameras[0].name"), &camera(first)));
            assert!(!names.register(&mut problems, &key("cameras[1].name"), &camera(second)));
            assert_eq!(problems.0.len(), 1, "{:?}", problems.0);
            let p = &problems.0[0];
            assert_eq!(p.path, key("cameras[1].name"));
            assert!(p.message.contains("`x_optical`"), "{}", p.message);
            assert!(p.message.contains("`cameras[0].name`"), "{}", p.message);
        }
    }

    #[test]
    fn a_sensor_named_like_a_pan_scanners_scanner_frame_clashes() {
        let mut names = Names::new();
        let mut problems = Problems::default();
        let pan = Entry {
            kind: "pan scanner",
            name: "a",
            derived: &[SCANNER],
            streams: &["points", "swing", "scan", "scan_labels"],
        };
        assert!(names.register(&mut problems, &key("pan_scanners[0].name"), &pan));
        assert!(!names.register(&mut problems, &key("sensors[0].name"), &sensor("a_scanner")));
        assert_eq!(problems.0.len(), 1);
        let text = problems.0[0].to_string();
        assert!(
            text.contains("scanner frame of pan scanner `a`")
                && text.contains("`pan_scanners[0].name`")
                && text.contains("rename"),
            "{text}"
        );
    }

    #[test]
    fn the_same_name_twice_is_one_problem_though_frame_and_topics_all_clash() {
        let mut names = Names::new();
        let mut problems = Problems::default();
        assert!(names.register(&mut problems, &key("sensors[0].name"), &sensor("a")));
        assert!(!names.register(&mut problems, &key("cameras[0].name"), &camera("a")));
        assert_eq!(problems.0.len(), 1, "{:?}", problems.0);
    }

    #[test]
    fn built_in_frames_and_bad_characters_are_refused() {
        let mut names = Names::new();
        let mut problems = Problems::default();
        assert!(!names.register(&mut problems, &key("sensors[0].name"), &sensor("platform")));
        assert!(!names.register(&mut problems, &key("sensors[1].name"), &sensor("world")));
        assert!(!names.register(&mut problems, &key("sensors[2].name"), &sensor("a/b")));
        assert!(!names.register(&mut problems, &key("sensors[3].name"), &sensor("")));
        assert_eq!(problems.0.len(), 4, "{:?}", problems.0);
        assert!(problems.0[0]
            .message
            .contains("the platform frame (`platform`)"));
        assert!(problems.0[1].message.contains("is already the world frame"));
    }
}
