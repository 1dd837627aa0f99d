//! `kdsample verify SCENE --preset PRESET --builder B [--sample P [--refine]] --rays N` for several
//! presets, builders (`preset` = the preset's own), percents and modes (`full`, `refill`, `refine`) at once: the same scene loading, the same rays (`verify::make_rays`, seed 1, the CLI's default), the
//! same sampled pipeline (sample seed = ray seed, as the CLI's default) and the same comparison
//! (`hits_agree` on the closest hit, equality of the any hit), but brute force runs once per scene and
//! its answers are shared by every tree (they depend on the triangles and rays only). For the largest
//! scenes, where the brute force dominates. E.g.
//! `cargo run --release --example verify_matrix -- builtin:sphereflake pbrt,fast 50,10,1 20000 preset,exact full,refine`
use kdsample::kdtree::query::BruteForce;
use kdsample::kdtree::traverse::NoCounters;
use kdsample::kdtree::{BuildParams, BuilderKind, Preset, TriangleAccel};
use kdsample::sample::{PrimSet, SampleSpec};
use kdsample::scene::{PrimKind, Scene};
use kdsample::verify::{hits_agree, make_rays};
use rayon::prelude::*;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().map_or("builtin:mountain", |s| s.as_str());
    let presets: Vec<&str> = args.get(1).map_or("pbrt,fast", |s| s.as_str()).split(',').collect();
    let percents: Vec<f64> =
        args.get(2).map_or("50,10,1", |s| s.as_str()).split(',').map(|p| p.parse()).collect::<Result<_, _>>()?;
    let n: usize = args.get(3).map_or(Ok(20000), |s| s.parse())?;
    let builders: Vec<&str> = args.get(4).map_or("preset", |s| s.as_str()).split(',').collect();
    let modes: Vec<&str> = args.get(5).map_or("refine", |s| s.as_str()).split(',').collect();
    let seed = 1u64;
    let scene = Scene::load_as(name, PrimKind::Triangles)?;
    let set = PrimSet::from_scene(&scene, PrimKind::Triangles);
    let PrimSet::Triangles(tris) = &set else { unreachable!() };
    let rays = make_rays(tris, &scene.bounds, n, seed);
    let t0 = std::time::Instant::now();
    let brute = BruteForce::new(tris);
    let plain: Vec<_> = rays.iter().map(|(_, r)| *r).collect();
    let answers: Vec<_> = plain.par_chunks(64).flat_map_iter(|c| brute.closest_hits(c)).collect();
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
            let accel = TriangleAccel::new(tree, tris);
            let bad: usize = rays
                .par_iter()
                .zip(answers.par_iter())
                .map(|((_, ray), b)| {
                    let a = accel.closest_hit(ray, &mut NoCounters);
                    let any = accel.any_hit(ray, &mut NoCounters);
                    (!hits_agree(a, *b)) as usize + (any != b.is_some()) as usize
                })
                .sum();
            bad_total += bad;
            let (mode, p) = match &spec {
                None => ("full", 100.0),
                Some(s) => (s.mode.name(), s.percent),
            };
            let b = params.builder.name();
            println!("{name}\t{}\t{b}\t{mode}\t{p}\tverified {n} rays, {bad} mismatches", preset.name());
        }
    }
    std::process::exit(if bad_total == 0 { 0 } else { 1 })
}
