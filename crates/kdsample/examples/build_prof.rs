//! Profiling harness for the builders (core crate only, so it compiles fast): builds a scene's tree
//! `repeat` times with each builder named and prints wall time, the two phases and the SAH cost. E.g.
//! `cargo run --release -p kdsample --example build_prof -- ../shared/scenes/dragon_vrip.ply.gz exact,binned 3`
//! (run under `perf record` to see where a builder's time goes).
use kdsample::kdtree::sampled::guided;
use kdsample::kdtree::{BuildParams, BuilderKind, KdTree, Triangles};
use kdsample::scene::Scene;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let scene = Scene::load(args.first().map_or("builtin:mountain", |s| s.as_str()))?;
    let builders: Vec<BuilderKind> = args
        .get(1)
        .map_or("exact,binned", |s| s.as_str())
        .split(',')
        .map(BuilderKind::parse)
        .collect::<Result<_, _>>()?;
    let repeat: usize = args.get(2).map_or(Ok(3), |s| s.parse())?;
    let tris = scene.triangle_soup();
    for _ in 0..repeat {
        for &b in &builders {
            let p = BuildParams { builder: b, ..BuildParams::fast() };
            let t = KdTree::build(&Triangles(&tris), &p);
            let st = t.build_stages();
            // The guided build's own account: passes, moved and cut splits, bottoms.
            let info = match b {
                BuilderKind::Guided { .. } => {
                    let g = guided::build(&Triangles(&tris), &p, p.max_depth_for(tris.len())).2;
                    format!(
                        ", scatter {:.3}, check {:.3}; sample {}, top nodes {}, passes {}, moved {}, collapsed {}, cut {}, bottoms {}",
                        st.scatter_seconds,
                        st.check_seconds,
                        g.sample_size,
                        g.top_nodes,
                        g.passes,
                        g.moved,
                        g.collapsed,
                        g.cut,
                        g.bottoms
                    )
                }
                _ => String::new(),
            };
            println!(
                "{:<20} {:.3} s (top {:.3}, bottom {:.3}{info}), {} nodes, SAH {:.2}",
                b.name(),
                t.build_seconds(),
                st.top_seconds,
                st.bottom_seconds,
                t.nodes().len(),
                t.stats(tris.len(), 0).sah_cost
            );
        }
    }
    Ok(())
}
