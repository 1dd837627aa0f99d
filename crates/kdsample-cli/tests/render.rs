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
