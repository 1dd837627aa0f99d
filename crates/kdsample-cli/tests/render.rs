//! The renderer: sampled trees render the same image as full ones, heatmaps are honest about their
//! scale, and geometry lands on the pixels it must.

use glam::Vec3;
use kdsample::geometry::Aabb;
use kdsample::kdtree::traverse::RayCounters;
use kdsample::kdtree::{BuildParams, KdTree, TriangleAccel, Triangles};
use kdsample::sample::{SampleSpec, sampled_triangles};
use kdsample::scene::Scene;
use kdsample_cli::render::StandardView;
use kdsample_cli::render::shade::{LEGEND_ROWS, Legend, RenderOptions, Shade, render};

fn opts(shade: Shade) -> RenderOptions {
    RenderOptions { shade, bounces: 0, seed: 1, heat_scale: None, heat_log: false, legend: Legend::Below }
}

fn accel(tris: &[[Vec3; 3]], percent: f64) -> TriangleAccel {
    let spec = SampleSpec::new(percent, 3);
    TriangleAccel::new(sampled_triangles(tris, &BuildParams::pbrt(), &spec).expect("sampled build").tree, tris)
}

#[test]
fn sampled_and_full_trees_render_identical_images() {
    let scene = Scene::load("builtin:tetra:5").expect("built-in loads");
    let tris = scene.triangle_soup();
    let view = StandardView::new(&scene.bounds).with_size(96, 72);
    let full = render(&accel(&tris, 100.0), &tris, &view, &opts(Shade::Diffuse));
    for p in [30.0, 2.0] {
        let sampled = render(&accel(&tris, p), &tris, &view, &opts(Shade::Diffuse));
        assert!(full.rgb == sampled.rgb, "the {p}% tree changed the image");
    }
}

#[test]
fn heatmap_legend_maximum_is_the_largest_pixel_count_and_counts_match_a_counted_traversal() {
    let scene = Scene::load("builtin:sphereflake:1").expect("built-in loads");
    let tris = scene.triangle_soup();
    let a = accel(&tris, 100.0);
    let view = StandardView::new(&scene.bounds).with_size(40, 30);
    let img = render(&a, &tris, &view, &opts(Shade::Heatmap));
    assert_eq!(img.heat_scale, *img.counts.iter().max().unwrap());
    assert_eq!(img.height, 30 + LEGEND_ROWS);
    assert_eq!(img.rgb.len(), (40 * (30 + LEGEND_ROWS) * 3) as usize);
    // Every pixel's count is what a plain counted traversal of its primary and shadow rays gives.
    for y in 0..30 {
        for x in 0..40 {
            let mut c = RayCounters::default();
            let ray = view.primary_ray(x, y);
            if let Some(h) = a.closest_hit(&ray, &mut c) {
                let [p0, p1, p2] = tris[h.prim as usize];
                let shadow = view.shadow_ray(&ray, h.t, kdsample::geometry::triangle_normal(p0, p1, p2));
                a.any_hit(&shadow, &mut c);
            }
            assert_eq!(img.counts[(y * 40 + x) as usize], c.nodes + c.tests, "pixel ({x}, {y})");
        }
    }
    let fixed =
        render(&a, &tris, &view, &RenderOptions { heat_scale: Some(10 * img.heat_max), ..opts(Shade::Heatmap) });
    assert_eq!(fixed.heat_scale, 10 * img.heat_max);
}

#[test]
fn a_triangle_facing_the_camera_covers_the_pixels_inside_it_and_no_others() {
    // A big triangle in the plane z = 0, seen from +z by a camera with a 90 degree field of view.
    let tri = [Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, -1.0, 0.0), Vec3::new(-1.0, 1.0, 0.0)];
    let tris = vec![tri];
    let tree = KdTree::build(&Triangles(&tris), &BuildParams::pbrt());
    let a = TriangleAccel::new(tree, &tris);
    let b = Aabb::from_points(&tri);
    let view =
        StandardView::look_at(Vec3::new(0.0, 0.0, 1.0), Vec3::ZERO, Vec3::Y, 90.0, Vec3::new(0.0, 0.0, 5.0), 1.0)
            .expect("valid camera")
            .with_size(64, 64);
    assert!(b.area() > 0.0);
    let img = render(&a, &tris, &view, &opts(Shade::Normals));
    for y in 0..64u32 {
        for x in 0..64u32 {
            // Pixel centre in the z = 0 plane: the camera at distance 1 with tan(45) = 1 spans [-1, 1].
            let (px, py) = ((2.0 * (x as f32 + 0.5) / 64.0 - 1.0), (1.0 - 2.0 * (y as f32 + 0.5) / 64.0));
            let inside = px + py < 0.0;
            let i = ((y * 64 + x) * 3) as usize;
            let lit = img.rgb[i..i + 3] != [20u8, 23, 28][..] && img.rgb[i + 2] > 200;
            if (px + py).abs() > 0.05 {
                assert_eq!(lit, inside, "pixel ({x}, {y}) at ({px}, {py})");
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The scene's camera, --view and --up

use kdsample_cli::render::view::{Up, ViewChoice, ViewSpec, scene_view};

/// A Z-up pbrt scene: a ground quad 100 x 100 in the XY plane at z = 0 (triangles 0 and 1) and a box
/// 2 x 2 x 2 standing on it at the origin (triangles 2..), seen by its own camera from close by.
fn z_up_pbrt(camera: bool) -> String {
    let cam = if camera { "LookAt 4 -4 5  0 0 0.5  0 0 1\nCamera \"perspective\" \"float fov\" 40\n" } else { "" };
    let mut box_p = String::new();
    for i in 0..8 {
        let (x, y, z) =
            (if i & 1 == 0 { -1 } else { 1 }, if i & 2 == 0 { -1 } else { 1 }, if i & 4 == 0 { 0 } else { 2 });
        box_p.push_str(&format!("{x} {y} {z} "));
    }
    format!(
        "{cam}WorldBegin\n\
         Shape \"trianglemesh\" \"point3 P\" [-50 -50 0 50 -50 0 50 50 0 -50 50 0] \"integer indices\" [0 1 2 0 2 3]\n\
         Shape \"trianglemesh\" \"point3 P\" [{box_p}] \"integer indices\" \
         [0 2 1 1 2 3 4 5 6 5 7 6 0 1 4 1 5 4 2 6 3 3 6 7 0 4 2 2 4 6 1 3 5 3 7 5]\n"
    )
}

fn scratch(name: &str, text: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("kdsample-render-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// The fractions of a 64 x 64 view's primary rays that hit anything and that hit the box.
fn hit_fractions(scene: &Scene, view: &StandardView) -> (f64, f64) {
    let tris = scene.triangle_soup();
    let a = accel(&tris, 100.0);
    let view = view.with_size(64, 64);
    let (mut any, mut boxed) = (0, 0);
    for r in view.primary_rays() {
        if let Some(h) = a.closest_hit(&r, &mut kdsample::kdtree::traverse::NoCounters) {
            any += 1;
            boxed += usize::from(h.prim >= 2);
        }
    }
    (any as f64 / 4096.0, boxed as f64 / 4096.0)
}

#[test]
fn standard_view_with_up_y_is_the_standard_view_bit_for_bit() {
    // `bench` and the Embree peer trace StandardView::new: the Y frame must not move it.
    for spec in ["builtin:tetra:3", "builtin:mountain:4", "builtin:sphereflake:1"] {
        let b = Scene::load(spec).unwrap().bounds;
        let (n, y) = (StandardView::new(&b), StandardView::with_up(&b, Up::Y));
        assert_eq!(n, y, "{spec}");
        for (p, q) in [(n.eye, y.eye), (n.forward, y.forward), (n.right, y.right), (n.up, y.up), (n.light, y.light)] {
            assert_eq!(p.to_array().map(f32::to_bits), q.to_array().map(f32::to_bits), "{spec}");
        }
        assert_eq!((n.tan_half.to_bits(), n.diag.to_bits()), (y.tan_half.to_bits(), y.diag.to_bits()));
        let (v, name) = scene_view(None, &b, &ViewSpec { choice: ViewChoice::Standard, up: None }).unwrap();
        assert_eq!((v, name.as_str()), (n, "standard view"));
    }
}

#[test]
fn up_is_guessed_from_a_flat_box_and_the_frames_look_down_their_axis() {
    let bx = |x: f32, y: f32, z: f32| Aabb::from_points(&[Vec3::ZERO, Vec3::new(x, y, z)]);
    assert_eq!(Up::guess(&bx(10.0, 10.0, 1.0)), Up::Z);
    assert_eq!(Up::guess(&bx(1.0, 10.0, 10.0)), Up::X);
    assert_eq!(Up::guess(&bx(10.0, 1.0, 10.0)), Up::Y);
    assert_eq!(Up::guess(&bx(10.0, 10.0, 3.0)), Up::Y, "not flat enough");
    assert_eq!(Up::guess(&bx(1.0, 1.0, 1.0)), Up::Y);
    for up in [Up::X, Up::Y, Up::Z] {
        let v = StandardView::with_up(&bx(4.0, 4.0, 4.0), up);
        let axis = up.frame().1;
        // Seen from above the up axis, the image's up leaning along it, right across it.
        assert!(v.forward.dot(axis) < -0.3 && v.up.dot(axis) > 0.5 && v.right.dot(axis).abs() < 1e-6, "{up:?}");
        assert!((v.light - Vec3::splat(2.0)).dot(axis) > 0.0);
    }
}

#[test]
fn a_z_up_pbrt_scene_renders_from_its_own_camera() {
    let scene = Scene::load(scratch("zup.pbrt", &z_up_pbrt(true)).to_str().unwrap()).unwrap();
    let cam = scene.camera.as_ref().expect("the file's camera");
    let auto = ViewSpec::default();
    let (v, name) = scene_view(Some(cam), &scene.bounds, &auto).unwrap();
    assert_eq!(name, "pbrt Camera \"perspective\" (zup.pbrt line 2)");
    assert_eq!((v.eye, v.forward, v.up, v.right), (cam.eye, cam.forward, cam.up, cam.right));
    // The light is above the ground (Z up, the axis nearest the camera's up).
    assert!(v.light.z > 0.5 * scene.bounds.extent().length());
    let (all, boxed) = hit_fractions(&scene, &v);
    let (std_view, std_name) =
        scene_view(Some(cam), &scene.bounds, &ViewSpec { choice: ViewChoice::Standard, up: None }).unwrap();
    assert_eq!(std_name, "standard view");
    let (std_all, std_boxed) = hit_fractions(&scene, &std_view);
    assert!(all > 0.9, "the camera sees the ground behind the box everywhere: {all}");
    assert!(boxed > 0.1 && boxed > 20.0 * std_boxed, "box: camera {boxed}, standard view {std_boxed}");
    assert!(std_all > 0.0);
    // `--up z` asks for the standard view turned to Z; without a camera auto guesses it.
    let z = ViewSpec { choice: ViewChoice::Auto, up: Some(Up::Z) };
    let (vz, zname) = scene_view(Some(cam), &scene.bounds, &z).unwrap();
    assert_eq!((vz, zname.as_str()), (StandardView::with_up(&scene.bounds, Up::Z), "standard view, up +Z"));
    let (vg, gname) = scene_view(None, &scene.bounds, &auto).unwrap();
    assert_eq!(vg, vz);
    assert!(gname.starts_with("standard view, up +Z"), "{gname}");
    let e = scene_view(None, &scene.bounds, &ViewSpec { choice: ViewChoice::SceneCamera, up: None });
    assert!(e.unwrap_err().to_string().contains("no camera"));
    let e = scene_view(Some(cam), &scene.bounds, &ViewSpec { choice: ViewChoice::SceneCamera, up: Some(Up::Z) });
    assert!(e.unwrap_err().to_string().contains("--up z"));
}

#[test]
fn view_choices_parse_and_print_back() {
    for text in ["auto", "standard", "camera", "0,1,5,0,0,0,0,1,0,40"] {
        assert_eq!(text.parse::<ViewChoice>().unwrap().to_string(), text);
    }
    assert!("0,1,5".parse::<ViewChoice>().is_err());
    assert!("front".parse::<ViewChoice>().unwrap_err().contains("auto, standard, camera"));
}

fn kdsample(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_kdsample")).args(args).output().expect("run kdsample")
}

#[test]
fn render_says_which_view_and_view_camera_needs_a_scene_camera() {
    let scene = scratch("zup-cli.pbrt", &z_up_pbrt(true));
    let out = scene.with_file_name("zup-cli.png");
    let (s, o) = (scene.to_str().unwrap(), out.to_str().unwrap());
    let run = |extra: &[&str]| {
        let r = kdsample(&[&["render", s, "-o", o, "--size", "32x24"], extra].concat());
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        String::from_utf8(r.stdout).unwrap()
    };
    assert!(run(&[]).contains("view: pbrt Camera \"perspective\" (zup-cli.pbrt line 2)"));
    assert!(run(&["--view", "camera"]).contains("view: pbrt Camera"));
    assert!(run(&["--view", "standard"]).contains("view: standard view)"));
    assert!(run(&["--up", "z"]).contains("view: standard view, up +Z)"));
    assert!(run(&["--view", "0,0,20,0,0,0,0,1,0,40"]).contains("view: --view 0,0,20,0,0,0,0,1,0,40"));
    // A mesh has no camera: --view camera names the file.
    let mesh = scratch("nocam.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    let r = kdsample(&["render", mesh.to_str().unwrap(), "-o", o, "--view", "camera", "--size", "8x8"]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && err.contains("nocam.obj") && err.contains("no camera"), "{err}");
    let r = kdsample(&["render", mesh.to_str().unwrap(), "-o", o, "--view", "sideways"]);
    assert!(!r.status.success() && String::from_utf8_lossy(&r.stderr).contains("auto, standard, camera"));
}
