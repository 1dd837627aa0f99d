//! A saved accelerator loads back answering every ray as the one saved, with its statistics, and a
//! cut or damaged file is refused with a message, never trusted.

use glam::Vec3;
use kdsample::{Accel, BuildParams, Preset, Ray, SampleSpec, Scene};

fn rays(scene: &Scene, n: usize) -> Vec<Ray> {
    let c = scene.bounds.center();
    let r = scene.bounds.extent().max_element();
    (0..n)
        .map(|i| {
            let f = i as f32;
            let o = c + Vec3::new((f * 0.37).sin(), (f * 0.11).cos(), (f * 0.7).sin()) * r;
            Ray::new(o, c + Vec3::new((f * 1.3).cos(), (f * 0.9).sin(), (f * 0.5).cos()) * 0.3 * r - o)
        })
        .collect()
}

#[test]
fn a_saved_tree_loads_back_with_the_same_answers_and_statistics() {
    let scene = Scene::load("builtin:sphereflake:1").unwrap();
    let rays = rays(&scene, 2000);
    let dir = std::env::temp_dir().join(format!("kdsample-persist-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for spec in [None, Some(SampleSpec::new(10.0, 2).refined())] {
        let accel = Accel::build_with(&scene, &BuildParams::preset(Preset::Fast), spec.as_ref()).unwrap();
        let path = dir.join("tree.kdt");
        accel.save(&path, serde_json::json!({"note": "mine"})).unwrap();
        let (back, extra) = Accel::load(&path).unwrap();
        assert_eq!(extra["note"], "mine");
        assert_eq!(back.stats(), accel.stats());
        assert_eq!(back.sample_info(), accel.sample_info());
        assert_eq!(back.tree().nodes(), accel.tree().nodes());
        assert_eq!(back.closest_hits(&rays), accel.closest_hits(&rays));
        assert_eq!(back.occluded(&rays), accel.occluded(&rays));
        assert_eq!(back.list_intersections(&rays), accel.list_intersections(&rays));
        let pts: Vec<Vec3> = rays.iter().map(|r| r.origin * 0.5).collect();
        assert_eq!(back.closest_points(&pts), accel.closest_points(&pts));
        assert_eq!(Accel::from_bytes(&accel.to_bytes()).unwrap().0.to_bytes(), accel.to_bytes());
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn cut_or_damaged_bytes_are_refused_with_a_reason() {
    let scene = Scene::load("builtin:tetra:2").unwrap();
    let bytes = Accel::build(&scene, &BuildParams::pbrt()).unwrap().to_bytes();
    for cut in (0..bytes.len()).step_by(7) {
        let err = Accel::from_bytes(&bytes[..cut]).expect_err("a cut file is refused");
        assert!(err.to_string().starts_with("not a saved kdsample tree"), "{err}");
    }
    let mut longer = bytes.clone();
    longer.push(0);
    assert!(Accel::from_bytes(&longer).unwrap_err().to_string().contains("after the end"));
    let mut other = bytes.clone();
    other[0] = b'X';
    assert!(Accel::from_bytes(&other).unwrap_err().to_string().contains("no kdsample header"));
    let mut version = bytes.clone();
    version[15] = 99;
    assert!(Accel::from_bytes(&version).unwrap_err().to_string().contains("format version 99"));
    // Every single-byte change of the arrays is either refused or loads a tree that answers rays
    // without panicking (a changed coordinate or split is a different but valid tree).
    let hlen = u64::from_le_bytes(bytes[16..24].try_into().unwrap()) as usize;
    let r = rays(&scene, 50);
    for k in (24 + hlen..bytes.len()).step_by(3) {
        let mut b = bytes.clone();
        b[k] ^= 0x5a;
        if let Ok((a, _)) = Accel::from_bytes(&b) {
            let _ = a.closest_hits(&r);
        }
    }
    let missing = Accel::load(std::path::Path::new("/nonexistent/tree.kdt")).unwrap_err().to_string();
    assert!(missing.contains("/nonexistent/tree.kdt"), "{missing}");
}
