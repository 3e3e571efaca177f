//! `/scene` frames: `foxglove.SceneUpdate` messages in JSON for Foxglove's 3D panel.
//!
//! One entity per frame (id `particles`, replacing the previous frame) holds a sphere per shown
//! particle, coloured from blue (at rest relative to the gas) to red (|C| at or above twice the
//! frame's rms |C|), and the box outline as a line list. Every field Foxglove's schema requires is
//! written, other primitive lists empty.

use std::fmt::Write;

use crate::Vec3;
use crate::md::Setup;

/// Schema name Foxglove recognises for 3D scenes.
pub const SCENE_SCHEMA: &str = "foxglove.SceneUpdate";

/// Foxglove's JSON Schema of `foxglove.SceneUpdate`, as published in the @foxglove/schemas npm
/// package (version 2.1.0, MIT licence, by Foxglove); `tests/interop.rs` checks the copy against
/// the package and validates written frames with it.
pub const SCENE_SCHEMA_TEXT: &str = include_str!("scene_update.schema.json");

const IDENTITY: &str =
    r#"{"position":{"x":0,"y":0,"z":0},"orientation":{"x":0,"y":0,"z":0,"w":1}}"#;
/// Colour levels between blue and red.
const LEVELS: usize = 100;

/// Writes frames; holds the JSON pieces that are the same in every frame.
#[derive(Debug, Clone)]
pub struct Painter {
    /// The end of a sphere's JSON after its position: orientation, size and colour, by level.
    tails: Vec<String>,
    diameter: f64,
}

impl Painter {
    /// A painter for spheres of diameter `diameter`.
    pub fn new(diameter: f64) -> Self {
        let d = diameter as f32;
        let tails = (0..=LEVELS)
            .map(|k| {
                let u = k as f32 / LEVELS as f32;
                format!(
                    r#"}},"orientation":{{"x":0,"y":0,"z":0,"w":1}}}},"size":{{"x":{d},"y":{d},"z":{d}}},"color":{{"r":{u},"g":{},"b":{},"a":1}}}}"#,
                    0.2 * (1.0 - u),
                    1.0 - u
                )
            })
            .collect();
        Painter { tails, diameter }
    }

    /// Write the frame at time `t` of the particles with stored states `stored` (position,
    /// peculiar velocity, time; none after `t`) in a system with `setup` into `out`.
    ///
    /// Positions are rounded to 0.01 radii and colours to 1 of 100 levels: a frame is for the
    /// eye (the exact state is on `/state`), and fixed-point text is several times cheaper to
    /// write than shortest round-trip floats.
    pub fn frame(&self, setup: &Setup, stored: &[(Vec3, Vec3, f64)], t: f64, out: &mut String) {
        let n = stored.len();
        let states = stored
            .iter()
            .map(|(r, c, at)| setup.state_after(r, c, t - at));
        let mean_sq = states.clone().map(|(_, c)| c.norm_squared()).sum::<f64>() / n.max(1) as f64;
        let scale = 2.0 * mean_sq.sqrt();
        let (sec, nsec) = split_time(t);
        out.clear();
        // Writing to a String cannot fail.
        let _ = write!(
            out,
            r#"{{"deletions":[],"entities":[{{"timestamp":{{"sec":{sec},"nsec":{nsec}}},"frame_id":"shearbox","id":"particles","lifetime":{{"sec":0,"nsec":0}},"frame_locked":false,"metadata":[{{"key":"t","value":"{t}"}}],"arrows":[],"cubes":[],"spheres":["#
        );
        for (k, (r, c)) in states.enumerate() {
            let level = if scale > 0.0 {
                ((c.norm() / scale).min(1.0) * LEVELS as f64).round() as usize
            } else {
                0
            };
            if k > 0 {
                out.push(',');
            }
            out.push_str(r#"{"pose":{"position":{"x":"#);
            push_centi(out, r.x);
            out.push_str(r#","y":"#);
            push_centi(out, r.y);
            out.push_str(r#","z":"#);
            push_centi(out, r.z);
            out.push_str(&self.tails[level]);
        }
        let _ = write!(
            out,
            r#"],"cylinders":[],"lines":[{{"type":2,"pose":{IDENTITY},"thickness":{},"scale_invariant":false,"points":["#,
            0.25 * self.diameter
        );
        let h = 0.5 * setup.bx.l.x;
        let corner = |k: usize| [1, 2, 4].map(|bit| if k & bit == 0 { -h } else { h });
        let mut first = true;
        // The 12 edges join corners that differ in exactly one coordinate bit.
        for a in 0..8usize {
            for bit in [1, 2, 4] {
                if a & bit == 0 {
                    for [x, y, z] in [corner(a), corner(a | bit)] {
                        if !first {
                            out.push(',');
                        }
                        first = false;
                        let _ = write!(out, r#"{{"x":{x},"y":{y},"z":{z}}}"#);
                    }
                }
            }
        }
        out.push_str(
            r#"],"color":{"r":1,"g":1,"b":1,"a":1},"colors":[],"indices":[]}],"triangles":[],"texts":[],"models":[]}]}"#,
        );
    }
}

/// Append `v` rounded to two decimals, as JSON.
fn push_centi(out: &mut String, v: f64) {
    let q = (v * 100.0).round() as i64;
    if q < 0 {
        out.push('-');
    }
    let q = q.unsigned_abs();
    let mut digits = [0u8; 20];
    let mut i = digits.len();
    let mut whole = q / 100;
    loop {
        i -= 1;
        digits[i] = b'0' + (whole % 10) as u8;
        whole /= 10;
        if whole == 0 {
            break;
        }
    }
    out.push_str(std::str::from_utf8(&digits[i..]).expect("ASCII digits"));
    let frac = (q % 100) as u8;
    out.push('.');
    out.push(char::from(b'0' + frac / 10));
    out.push(char::from(b'0' + frac % 10));
}

/// Seconds and nanoseconds of simulated time `t >= 0` (one time unit shown as one second).
fn split_time(t: f64) -> (u64, u32) {
    let ns = super::encode::log_time(t);
    (ns / 1_000_000_000, (ns % 1_000_000_000) as u32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::app::run;
    use crate::scenario::Scenario;

    #[test]
    fn a_frame_is_a_scene_update_with_every_required_field() {
        let sc = Scenario::from_ron_str(
            "(method: MD, particles: 40, volume_fraction: 0.05, shear_rate: 1.0, drag_time: Some(5.0),
              initial_temperature: 10.0, seed: 2, warmup: 0.0, measure: 1.0)",
            "test",
        )
        .unwrap();
        let sim = run::build(&sc).unwrap();
        let stored: Vec<_> = (0..25).map(|p| sim.stored(p)).collect();
        let mut text = String::new();
        Painter::new(2.0).frame(sim.setup(), &stored, 1.5, &mut text);
        let v: serde_json::Value = serde_json::from_str(&text).expect("valid JSON");
        let schema: serde_json::Value = serde_json::from_str(SCENE_SCHEMA_TEXT).expect("schema");
        let entity = &v["entities"][0];
        for key in schema["properties"]["entities"]["items"]["required"]
            .as_array()
            .unwrap()
        {
            assert!(!entity[key.as_str().unwrap()].is_null(), "{key} missing");
        }
        assert_eq!(entity["timestamp"]["sec"], 1);
        assert_eq!(entity["timestamp"]["nsec"], 500_000_000);
        assert_eq!(entity["spheres"].as_array().unwrap().len(), 25);
        let side = sim.setup().bx.l.x;
        let points = entity["lines"][0]["points"].as_array().unwrap();
        assert_eq!(points.len(), 24);
        for p in points {
            assert_eq!(p["x"].as_f64().unwrap().abs(), side / 2.0);
        }
        let (r, _) = sim.state_at(4, 1.5);
        let x = entity["spheres"][4]["pose"]["position"]["x"]
            .as_f64()
            .unwrap();
        assert!((x - r.x).abs() <= 0.005 + 1e-12, "{x} vs {}", r.x);
    }

    #[test]
    fn fixed_point_text_rounds_to_two_decimals() {
        for (v, text) in [
            (0.0, "0.00"),
            (-0.004, "0.00"),
            (-1.5, "-1.50"),
            (80.456, "80.46"),
            (3.999, "4.00"),
        ] {
            let mut s = String::new();
            push_centi(&mut s, v);
            assert_eq!(s, text);
        }
    }
}
