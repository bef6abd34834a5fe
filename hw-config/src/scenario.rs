//! Evaluation scenarios (`scenario.toml`, beside a scene photo and its robot and camera files):
//! the command, the robot's true start, the goal, and every object's true footprint, all in the
//! plan frame (the ground under the camera; m, rad).
//!
//! ```toml
//! prompt = "Drive to the blue box, going around the red box."
//! [robot_start]            # the robot's true pose when the photo was taken
//! x_m = 1.76
//! y_m = -0.90
//! yaw_rad = 0.087
//! [goal]
//! target = "blue box"      # the name of one [[object]]
//! clearance_m = 0.30       # intended gap between the robot's body box and the target's footprint
//! tolerance_m = 0.10       # success: the final gap is within clearance ± tolerance
//! [[object]]
//! name = "blue box"
//! shape = "box"            # "box": size_m = [length, width, height], yaw_rad
//! color = "blue"
//! x_m = 3.92
//! y_m = 2.02
//! yaw_rad = 1.22
//! size_m = [0.45, 0.45, 0.45]
//! [[object]]
//! name = "green cylinder"
//! shape = "cylinder"       # "cylinder": radius_m, height_m
//! color = "green"
//! x_m = 4.77
//! y_m = -0.80
//! radius_m = 0.18
//! height_m = 0.60
//! ```
//!
//! Parsing is strict (unknown fields are errors) and every error names the file and the field,
//! as for robot and camera files.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::error::ConfigError;
use crate::validate::Validator;

/// A planar pose, plan frame.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartPose {
    /// m.
    pub x_m: f64,
    /// m.
    pub y_m: f64,
    /// rad.
    pub yaw_rad: f64,
}

/// What counts as arriving.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Goal {
    /// The `name` of one object.
    pub target: String,
    /// Intended gap between the robot's body box and the target's footprint, m.
    pub clearance_m: f64,
    /// Success: the final gap within `clearance_m ± tolerance_m`, m.
    pub tolerance_m: f64,
}

/// An object's shape and size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ObjectShape {
    /// A box: length (along its yaw), width, height, m; yaw, rad.
    Box {
        /// `[length, width, height]`, m.
        size_m: [f64; 3],
        /// rad.
        yaw_rad: f64,
    },
    /// An upright cylinder.
    Cylinder {
        /// m.
        radius_m: f64,
        /// m.
        height_m: f64,
    },
}

/// An object on the ground.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioObject {
    /// Its name ("blue box").
    pub name: String,
    /// Its colour word, if given.
    pub color: Option<String>,
    /// Centre, m.
    pub x_m: f64,
    /// Centre, m.
    pub y_m: f64,
    /// Shape and size.
    pub shape: ObjectShape,
}

impl ScenarioObject {
    /// The footprint as a polygon (a box's four corners; a cylinder's circle as 32 points), m.
    pub fn footprint(&self) -> Vec<(f64, f64)> {
        match self.shape {
            ObjectShape::Box { size_m, yaw_rad } => {
                let (c, s) = (yaw_rad.cos(), yaw_rad.sin());
                let (hl, hw) = (0.5 * size_m[0], 0.5 * size_m[1]);
                [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)].iter().map(|(a, b)| (self.x_m + c * a - s * b, self.y_m + s * a + c * b)).collect()
            }
            ObjectShape::Cylinder { radius_m, .. } => (0..32)
                .map(|k| {
                    let t = f64::from(k) * std::f64::consts::TAU / 32.0;
                    (self.x_m + radius_m * t.cos(), self.y_m + radius_m * t.sin())
                })
                .collect(),
        }
    }
}

/// A validated scenario file.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// The file.
    pub source: PathBuf,
    /// The command.
    pub prompt: String,
    /// The robot's true start.
    pub robot_start: StartPose,
    /// The goal.
    pub goal: Goal,
    /// Every object on the ground.
    pub objects: Vec<ScenarioObject>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    prompt: String,
    robot_start: StartPose,
    goal: Goal,
    #[serde(rename = "object", default)]
    objects: Vec<RawObject>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObject {
    name: String,
    shape: String,
    color: Option<String>,
    x_m: f64,
    y_m: f64,
    yaw_rad: Option<f64>,
    size_m: Option<[f64; 3]>,
    radius_m: Option<f64>,
    height_m: Option<f64>,
}

impl Scenario {
    /// Reads and validates a scenario file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io { file: path.to_path_buf(), source })?;
        Self::from_toml_str(&text, path)
    }

    /// Parses and validates scenario TOML; `source` names it in errors.
    pub fn from_toml_str(text: &str, source: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let source = source.as_ref().to_path_buf();
        let raw: RawScenario = toml::from_str(text).map_err(|e| ConfigError::from_toml(source.clone(), text, &e))?;
        let mut v = Validator::new();
        if raw.prompt.trim().is_empty() {
            v.fail("prompt", "a command", "\"\"");
        }
        v.within("robot_start.x_m", raw.robot_start.x_m, -1000.0, 1000.0);
        v.within("robot_start.y_m", raw.robot_start.y_m, -1000.0, 1000.0);
        v.within("robot_start.yaw_rad", raw.robot_start.yaw_rad, -std::f64::consts::TAU, std::f64::consts::TAU);
        v.within("goal.clearance_m", raw.goal.clearance_m, 0.0, 10.0);
        v.above_at_most("goal.tolerance_m", raw.goal.tolerance_m, 0.0, 5.0);
        let mut objects = Vec::new();
        for (i, o) in raw.objects.iter().enumerate() {
            let f = |k: &str| format!("object[{i}].{k}");
            if o.name.trim().is_empty() {
                v.fail(f("name"), "a name", "\"\"");
            }
            if raw.objects[..i].iter().any(|p| p.name == o.name) {
                v.fail(f("name"), "a name no other object has", format!("{:?} again", o.name));
            }
            v.within(&f("x_m"), o.x_m, -1000.0, 1000.0);
            v.within(&f("y_m"), o.y_m, -1000.0, 1000.0);
            let shape = match o.shape.as_str() {
                "box" => match (o.size_m, o.radius_m) {
                    (Some(s), None) => {
                        for (k, d) in ["size_m[0]", "size_m[1]", "size_m[2]"].iter().zip(s) {
                            v.above_at_most(&f(k), d, 0.0, 20.0);
                        }
                        let yaw = o.yaw_rad.unwrap_or(0.0);
                        v.within(&f("yaw_rad"), yaw, -std::f64::consts::TAU, std::f64::consts::TAU);
                        Some(ObjectShape::Box { size_m: s, yaw_rad: yaw })
                    }
                    _ => {
                        v.fail(f("size_m"), "size_m = [length, width, height] (and no radius_m) for a box", format!("size_m {:?}, radius_m {:?}", o.size_m, o.radius_m));
                        None
                    }
                },
                "cylinder" => match (o.radius_m, o.height_m, o.size_m) {
                    (Some(r), Some(h), None) => {
                        v.above_at_most(&f("radius_m"), r, 0.0, 10.0);
                        v.above_at_most(&f("height_m"), h, 0.0, 20.0);
                        Some(ObjectShape::Cylinder { radius_m: r, height_m: h })
                    }
                    _ => {
                        v.fail(f("radius_m"), "radius_m and height_m (and no size_m) for a cylinder", format!("radius_m {:?}, height_m {:?}", o.radius_m, o.height_m));
                        None
                    }
                },
                other => {
                    v.fail(f("shape"), "\"box\" or \"cylinder\"", format!("{other:?}"));
                    None
                }
            };
            if let Some(shape) = shape {
                objects.push(ScenarioObject { name: o.name.clone(), color: o.color.clone(), x_m: o.x_m, y_m: o.y_m, shape });
            }
        }
        if !raw.objects.iter().any(|o| o.name == raw.goal.target) {
            let names: Vec<&str> = raw.objects.iter().map(|o| o.name.as_str()).collect();
            v.fail("goal.target", format!("the name of an object ({})", names.join(", ")), format!("{:?}", raw.goal.target));
        }
        v.finish(&source)?;
        Ok(Self { source, prompt: raw.prompt, robot_start: raw.robot_start, goal: raw.goal, objects })
    }

    /// The target object.
    pub fn target(&self) -> Option<&ScenarioObject> {
        self.objects.iter().find(|o| o.name == self.goal.target)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    const GOOD: &str = r#"
prompt = "Drive to the blue box."
[robot_start]
x_m = 1.76
y_m = -0.90
yaw_rad = 0.087
[goal]
target = "blue box"
clearance_m = 0.30
tolerance_m = 0.10
[[object]]
name = "blue box"
shape = "box"
color = "blue"
x_m = 3.92
y_m = 2.02
yaw_rad = 1.22
size_m = [0.45, 0.45, 0.45]
[[object]]
name = "green cylinder"
shape = "cylinder"
x_m = 4.77
y_m = -0.80
radius_m = 0.18
height_m = 0.60
"#;

    #[test]
    fn a_scenario_parses_and_bad_fields_are_named() {
        let s = Scenario::from_toml_str(GOOD, "s/scenario.toml").unwrap();
        assert_eq!((s.objects.len(), s.target().unwrap().name.as_str()), (2, "blue box"));
        assert_eq!(s.objects[0].footprint().len(), 4);
        let bad = GOOD.replace("target = \"blue box\"", "target = \"red box\"").replace("radius_m = 0.18", "radius_m = -0.18");
        let e = Scenario::from_toml_str(&bad, "s/scenario.toml").unwrap_err().to_string();
        assert!(e.contains("s/scenario.toml: goal.target must be the name of an object (blue box, green cylinder), got \"red box\""), "{e}");
        assert!(e.contains("object[1].radius_m must be > 0"), "{e}");
        let typo = GOOD.replace("clearance_m", "clearence_m");
        assert!(matches!(Scenario::from_toml_str(&typo, "x"), Err(ConfigError::Parse { .. })));
    }
}
