//! Ground positions for what a refiner found in the image.
//!
//! In: a [`RefinedTask`] whose objects carry `image_px` / `bbox_px` in the captured scene image,
//! the scene's size and the camera file. Out: the same task with `ground_m` filled — `(x, y)` in
//! the **plan frame** (m) where the object meets the floor — for every object whose pixel's ray
//! reaches the ground. Objects that already have `ground_m` keep it.
//!
//! The pixel used is the bottom centre of the bounding box when there is one (where a box or
//! cylinder stands on the floor, on its side nearest the camera), else `image_px` (an object's
//! centre lies above the floor, so that ground point is a little too far from the camera). Scene
//! pixels are scaled to the camera file's image size first; a scene of another aspect ratio than
//! the camera file cannot be mapped and leaves `ground_m` empty.

use nalgebra::Point2;

use super::{RefinedTask, SceneObject};
use crate::geometry::{Camera, GroundPlane};

/// The pixel of `o` that touches the floor, in scene pixels.
fn floor_pixel(o: &SceneObject) -> Option<[f64; 2]> {
    match (o.bbox_px, o.image_px) {
        (Some(b), _) => Some([(b[0] + b[2]) / 2.0, b[3]]),
        (None, Some(p)) => Some(p),
        (None, None) => None,
    }
}

/// Fill `ground_m` of the target, the objects to avoid and the grounding entries. Returns how many
/// positions were filled. `scene_width` × `scene_height` is the size the pixels refer to.
pub fn fill_ground(task: &mut RefinedTask, camera: &hw_config::CameraConfig, scene_width: u32, scene_height: u32) -> usize {
    let (cw, ch) = (f64::from(camera.image.width), f64::from(camera.image.height));
    let (sw, sh) = (f64::from(scene_width), f64::from(scene_height));
    if sw <= 0.0 || sh <= 0.0 || ((cw / sw) - (ch / sh)).abs() > 0.01 * (cw / sw) {
        return 0;
    }
    let Ok(frame) = GroundPlane::from_config(camera) else { return 0 };
    let cam = Camera::from_config(camera);
    let scale = cw / sw;
    let mut filled = 0;
    let mut fill = |o: &mut SceneObject| {
        if o.ground_m.is_some() {
            return;
        }
        let Some([u, v]) = floor_pixel(o) else { return };
        // Pixel centres: u' = (u + ½)·s − ½.
        let px = Point2::new((u + 0.5) * scale - 0.5, (v + 0.5) * scale - 0.5);
        if let Ok(p) = frame.ground_from_pixel(&cam, &px)
            && p.x.is_finite()
            && p.y.is_finite()
        {
            o.ground_m = Some([p.x, p.y]);
            filled += 1;
        }
    };
    if let Some(t) = task.target.as_mut() {
        fill(t);
    }
    task.avoid.iter_mut().for_each(&mut fill);
    task.grounding.iter_mut().for_each(|g| fill(&mut g.object));
    filled
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::refine::{Provenance, TurnDirection};

    fn camera() -> hw_config::CameraConfig {
        hw_config::CameraConfig::from_toml_str(hw_config::profiles::CAMERA_ELEVATED_1280X704, "c.toml").unwrap()
    }

    fn task_with(o: SceneObject) -> RefinedTask {
        RefinedTask {
            command: "c".into(),
            prompt: "p".into(),
            target: Some(o),
            avoid: vec![],
            clearance_m: None,
            speed_m_s: None,
            stop_distance_m: None,
            stop_side: crate::task::StopSide::Front,
            come_back: false,
            turn: TurnDirection::Straight,
            turn_deg: None,
            grounding: vec![],
            provenance: Provenance { backend: "t".into(), model: "t".into(), ..Provenance::default() },
        }
    }

    #[test]
    fn a_projected_ground_point_comes_back() {
        let cfg = camera();
        let frame = GroundPlane::from_config(&cfg).unwrap();
        let cam = Camera::from_config(&cfg);
        let px = frame.pixel_from_ground(&cam, 3.0, 0.5).unwrap();
        let mut o = SceneObject::labelled("blue box");
        o.image_px = Some([px.x, px.y]);
        let mut t = task_with(o.clone());
        assert_eq!(fill_ground(&mut t, &cfg, cfg.image.width, cfg.image.height), 1);
        let g = t.target.unwrap().ground_m.unwrap();
        assert!((g[0] - 3.0).abs() < 1e-6 && (g[1] - 0.5).abs() < 1e-6, "{g:?}");
        // The same point in a half-size scene image.
        let mut o2 = o;
        o2.image_px = Some([(px.x + 0.5) / 2.0 - 0.5, (px.y + 0.5) / 2.0 - 0.5]);
        let mut t = task_with(o2);
        fill_ground(&mut t, &cfg, cfg.image.width / 2, cfg.image.height / 2);
        let g = t.target.unwrap().ground_m.unwrap();
        assert!((g[0] - 3.0).abs() < 1e-6 && (g[1] - 0.5).abs() < 1e-6, "{g:?}");
    }

    #[test]
    fn sky_pixels_and_other_aspect_ratios_stay_empty() {
        let cfg = camera();
        let mut o = SceneObject::labelled("cloud");
        o.image_px = Some([640.0, 0.0]);
        let mut t = task_with(o.clone());
        // Row 0 of a 30°-pitched camera may or may not see the floor; a square scene cannot be mapped.
        assert_eq!(fill_ground(&mut t, &cfg, 1000, 1000), 0);
        assert_eq!(t.target.unwrap().ground_m, None);
    }
}
