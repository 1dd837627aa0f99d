//! `kdsample verify SCENE --preset PRESET --builder B [--sample P [--refine]] --rays N` for several
//! presets, builders (`preset` = the preset's own), percents, modes (`full`, `refill`, `refine`),
//! leaf kernels (`all` = every one this CPU runs), node orders and traversals (`binary`, `wide`) at once: the same scene loading,
//! the same rays (`verify::make_rays`, seed 1, the CLI's default), the same sampled pipeline (sample
//! seed = ray seed, as the CLI's default) and the same checks (`verify::verify_against`: closest and
//! any hit, in packets, and started in a leaf), but brute force runs once per scene and its answers
//! are shared by every tree (they depend on the triangles and rays only). For the largest scenes,
//! where the brute force dominates. E.g.
//! `cargo run --release --example verify_matrix -- builtin:sphereflake pbrt,fast 50,10,1 20000 preset,exact full,refine all tree,treelets binary,wide`
use kdsample::geometry::Aabb;
use kdsample::kdtree::layout::NodeOrder;
use kdsample::kdtree::query::Kernel;
use kdsample::kdtree::{BuildParams, BuilderKind, Preset, Traversal, TriangleAccel};
use kdsample::sample::{PrimSet, SampleSpec};
use kdsample::scene::{PrimKind, Scene};
use kdsample::verify::{brute_answers, make_rays, verify_against};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().map_or("builtin:mountain", |s| s.as_str());
    let presets: Vec<&str> = args.get(1).map_or("pbrt,fast", |s| s.as_str()).split(',').collect();
    let percents: Vec<f64> =
        args.get(2).map_or("50,10,1", |s| s.as_str()).split(',').map(|p| p.parse()).collect::<Result<_, _>>()?;
    let n: usize = args.get(3).map_or(Ok(20000), |s| s.parse())?;
    let builders: Vec<&str> = args.get(4).map_or("preset", |s| s.as_str()).split(',').collect();
    let modes: Vec<&str> = args.get(5).map_or("refine", |s| s.as_str()).split(',').collect();
    let kernels: Vec<Kernel> = match args.get(6).map_or("all", |s| s.as_str()) {
        "all" => Kernel::available(),
        list => by_names("kernel", list, &Kernel::ALL, Kernel::name)?,
    };
    if let Some(k) = kernels.iter().find(|k| !k.is_available()) {
        anyhow::bail!("kernel {} is not available on this CPU", k.name());
    }
    let orders = by_names("node order", args.get(7).map_or("tree", |s| s.as_str()), &NodeOrder::ALL, NodeOrder::name)?;
    let traversals =
        by_names("traversal", args.get(8).map_or("binary", |s| s.as_str()), &Traversal::ALL, Traversal::name)?;
    let seed = 1u64;
    let scene = Scene::load_as(name, PrimKind::Triangles)?;
    let set = PrimSet::from_scene(&scene, PrimKind::Triangles);
    let PrimSet::Triangles(tris) = &set else { unreachable!() };
    let rays = make_rays(tris, &scene.bounds, n, seed);
    let t0 = std::time::Instant::now();
    let answers = brute_answers(tris, &rays);
    let bounds = Aabb::from_points(tris.iter().flatten());
    eprintln!("{name}: {} triangles, brute force of {n} rays {:.1} s", tris.len(), t0.elapsed().as_secs_f64());
    let mut bad_total = 0;
    for preset in &presets {
        let Some(preset) = Preset::from_name(preset) else { anyhow::bail!("unknown preset {preset}") };
        let mut rows = Vec::new();
        for b in &builders {
            let mut params = BuildParams::preset(preset);
            if *b != "preset" {
                params.builder = BuilderKind::parse(b).map_err(anyhow::Error::msg)?;
            }
            for mode in &modes {
                match *mode {
                    "full" => rows.push((params, None)),
                    "refill" | "refine" => {
                        for &p in &percents {
                            let spec = SampleSpec::new(p, seed);
                            rows.push((params, Some(if *mode == "refine" { spec.refined() } else { spec })));
                        }
                    }
                    m => anyhow::bail!("unknown mode {m}: full, refill or refine"),
                }
            }
        }
        for (params, spec) in rows {
            let (tree, _, _) = set.tree(&params, spec.as_ref(), 0)?;
            let (mode, p) = match &spec {
                None => ("full", 100.0),
                Some(s) => (s.mode.name(), s.percent),
            };
            let b = params.builder.name();
            for &order in &orders {
                let mut accel = TriangleAccel::with_order(tree.clone(), tris, order);
                for (&kernel, &walk) in kernels.iter().flat_map(|k| traversals.iter().map(move |t| (k, t))) {
                    accel.set_kernel(kernel);
                    accel.set_traversal(walk);
                    let bad = verify_against(&accel, &bounds, &rays, &answers).len();
                    bad_total += bad;
                    let (k, o, w) = (kernel.name(), order.name(), walk.name());
                    println!(
                        "{name}\t{}\t{b}\t{mode}\t{p}\t{k}\t{o}\t{w}\tverified {n} rays, {bad} mismatches",
                        preset.name()
                    );
                }
            }
        }
    }
    std::process::exit(if bad_total == 0 { 0 } else { 1 })
}

/// The items of `all` the comma-separated `list` names, or an error naming the first unknown one.
fn by_names<T: Copy>(what: &str, list: &str, all: &[T], name: fn(T) -> &'static str) -> anyhow::Result<Vec<T>> {
    list.split(',')
        .map(|x| {
            all.iter().copied().find(|&t| name(t) == x).ok_or_else(|| {
                let names: Vec<&str> = all.iter().map(|&t| name(t)).collect();
                anyhow::anyhow!("unknown {what} {x}: one of {}", names.join(", "))
            })
        })
        .collect()
}
