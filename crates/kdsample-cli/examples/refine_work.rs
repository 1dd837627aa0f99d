//! The work (CPU seconds of the whole process, so a shared machine's other jobs do not count) of the
//! refined pipeline against the full build, interleaved pairs, medians; with the stages' wall times.
//! Run on one thread for pure work (`RAYON_NUM_THREADS=1`), e.g.
//! `RAYON_NUM_THREADS=1 cargo run --release --example refine_work -- ../shared/scenes/dragon_vrip.ply.gz 10,1 5 [TOP_RULE]`
use kdsample::kdtree::{BuildParams, KdTree, Triangles};
use kdsample::sample::{SampleSpec, TopRule, sampled_triangles};
use kdsample::scene::Scene;
use kdsample_cli::bench::median;
use kdsample_cli::calibrate::process_seconds;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let scene = Scene::load(args.first().map_or("builtin:mountain", |s| s.as_str()))?;
    let percents: Vec<f64> =
        args.get(1).map_or("10,1", |s| s.as_str()).split(',').map(|p| p.parse()).collect::<Result<_, _>>()?;
    let repeat: usize = args.get(2).map_or(Ok(5), |s| s.parse())?;
    let top = args.get(3).map_or(Ok(TopRule::DEFAULT), |s| TopRule::parse(s))?;
    let tris = scene.triangle_soup();
    let params = BuildParams::pbrt();
    println!(
        "{}: {} triangles, {} threads, medians of {repeat}, top {}",
        scene.name,
        tris.len(),
        rayon::current_num_threads(),
        top.name()
    );
    println!(
        "{:>5} {:>8} {:>8} {:>7} {:>8} {:>8} {:>8} {:>8}",
        "p", "full cpu", "ref cpu", "x work", "top s", "refill s", "refine s", "total s"
    );
    for &p in &percents {
        let spec = SampleSpec { top, ..SampleSpec::new(p, 1).refined() };
        let (mut full, mut ours, mut ratio) = (Vec::new(), Vec::new(), Vec::new());
        let (mut top, mut refill, mut refine, mut total) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for _ in 0..repeat {
            let t0 = process_seconds();
            std::hint::black_box(KdTree::build(&Triangles(&tris), &params));
            let f = process_seconds() - t0;
            let t0 = process_seconds();
            let b = sampled_triangles(&tris, &params, &spec)?;
            let r = process_seconds() - t0;
            drop(b.tree);
            full.push(f);
            ours.push(r);
            ratio.push(r / f);
            top.push(b.info.sample_build_seconds);
            refill.push(b.info.refill_seconds);
            refine.push(b.info.refine_seconds);
            total.push(b.info.total_seconds);
        }
        println!(
            "{:>5} {:>8.3} {:>8.3} {:>7.3} {:>8.3} {:>8.3} {:>8.3} {:>8.3}",
            p,
            median(&full),
            median(&ours),
            median(&ratio),
            median(&top),
            median(&refill),
            median(&refine),
            median(&total)
        );
    }
    Ok(())
}
