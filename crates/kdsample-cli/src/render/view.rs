//! The view a renderer of a scene uses ([`scene_view`]): the scene's own camera when it has one, else
//! the standard view (the core's [`kdsample::scene::view`], re-exported here) turned to the scene's up
//! axis; and `--view` / `--up` as the command line gives them.

use anyhow::{Result, bail};
use glam::Vec3;
use serde::{Deserialize, Serialize};

use kdsample::geometry::Aabb;
use kdsample::scene::Camera;
pub use kdsample::scene::view::{StandardView, Up};

/// Which view to render (`--view`).
#[derive(Clone, Debug, Default, PartialEq)]
pub enum ViewChoice {
    /// The scene's own camera if it has one, else the standard view with its up axis guessed from the
    /// scene's box ([`Up::guess`]) or given by `--up`.
    #[default]
    Auto,
    /// The standard view, +Y up (or `--up`), whatever the scene defines: what `bench` traces.
    Standard,
    /// The scene's own camera; an error for a scene without one.
    SceneCamera,
    /// A pinhole camera: eye, target, up (three numbers each) and the vertical field of view in degrees.
    LookAt([f32; 10]),
}

impl std::str::FromStr for ViewChoice {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, String> {
        match text.trim() {
            "auto" => return Ok(ViewChoice::Auto),
            "standard" => return Ok(ViewChoice::Standard),
            "camera" => return Ok(ViewChoice::SceneCamera),
            _ => {}
        }
        let bad =
            || format!("{text}: expected auto, standard, camera or ten comma-separated numbers eye,target,up,fov");
        let v: Vec<f32> = text
            .split(',')
            .map(|t| t.trim().parse::<f32>().ok().filter(|x| x.is_finite()))
            .collect::<Option<Vec<f32>>>()
            .ok_or_else(bad)?;
        Ok(ViewChoice::LookAt(v.try_into().map_err(|_| bad())?))
    }
}

impl std::fmt::Display for ViewChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ViewChoice::Auto => f.write_str("auto"),
            ViewChoice::Standard => f.write_str("standard"),
            ViewChoice::SceneCamera => f.write_str("camera"),
            ViewChoice::LookAt(v) => f.write_str(&v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(",")),
        }
    }
}

impl Serialize for ViewChoice {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.to_string())
    }
}

impl<'de> Deserialize<'de> for ViewChoice {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        String::deserialize(d)?.parse().map_err(serde::de::Error::custom)
    }
}

/// `--view` and `--up` together: what [`scene_view`] resolves for each scene.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ViewSpec {
    pub choice: ViewChoice,
    /// The standard view's up axis (`--up`); `None`: Y for `standard`, guessed for `auto`.
    pub up: Option<Up>,
}

impl std::fmt::Display for ViewSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.choice)?;
        match self.up {
            Some(up) => write!(f, ", up {}", up.name()),
            None => Ok(()),
        }
    }
}

/// The view every renderer of a scene uses (render, the experiment's rays and heatmaps), with a short
/// text saying which it is. `camera` and `bounds` are the whole scene's (not a sampled tree's), so
/// every tree of one scene is traced with the same rays.
///
/// `--up` picks the standard view's frame and so asks for the standard view: with `auto` it is used
/// instead of the scene's camera; with `camera` or ten numbers it is an error. A custom view's light
/// is the standard view's of the same up axis. The error of `camera` on a scene without one names no
/// file: the caller adds it.
pub fn scene_view(camera: Option<&Camera>, bounds: &Aabb, spec: &ViewSpec) -> Result<(StandardView, String)> {
    let standard = |up: Up, why: &str| {
        let label = match up {
            Up::Y => format!("standard view{why}"),
            _ => format!("standard view, up +{}{why}", up.name().to_uppercase()),
        };
        (StandardView::with_up(bounds, up), label)
    };
    if spec.up.is_some() && matches!(spec.choice, ViewChoice::SceneCamera | ViewChoice::LookAt(_)) {
        bail!("--up {} applies to the standard view, not to --view {}", spec.up.map_or("", Up::name), spec.choice);
    }
    Ok(match &spec.choice {
        ViewChoice::Standard => standard(spec.up.unwrap_or(Up::Y), ""),
        ViewChoice::Auto => match (spec.up, camera) {
            (Some(up), _) => standard(up, ""),
            (None, Some(cam)) => match StandardView::from_camera(cam, bounds) {
                Some(v) => (v, cam.source.clone()),
                None => standard(Up::guess(bounds), &format!(" ({} is degenerate)", cam.source)),
            },
            (None, None) => {
                let up = Up::guess(bounds);
                standard(up, if up == Up::Y { "" } else { " (the scene's box is flat along it)" })
            }
        },
        ViewChoice::SceneCamera => {
            let Some(cam) = camera else {
                bail!(
                    "has no camera of its own (pbrt's Camera \"perspective\" or a glTF camera node) for --view camera"
                )
            };
            let v = StandardView::from_camera(cam, bounds);
            (v.ok_or_else(|| anyhow::anyhow!("{}: degenerate camera", cam.source))?, cam.source.clone())
        }
        ViewChoice::LookAt(c) => {
            let v3 = |i: usize| Vec3::new(c[i], c[i + 1], c[i + 2]);
            let base = StandardView::with_up(bounds, Up::guess(bounds));
            let v = StandardView::look_at(v3(0), v3(3), v3(6), c[9], base.light, base.diag).ok_or_else(|| {
                anyhow::anyhow!(
                    "--view {}: eye and target must differ, up must not be parallel to the view, 0 < fov < 180",
                    spec.choice
                )
            })?;
            (v, format!("--view {}", spec.choice))
        }
    })
}
