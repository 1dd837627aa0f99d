//! The full builds the verdict weighs beside sampling (`--full-builders`): another k-d builder's, or
//! Embree's BVH at MEDIUM or HIGH quality (with `--features embree`), built and traced on the very rays
//! of the scene's k-d trees, so that the verdict can say "use Embree" when that is the truth.

use anyhow::{Result, bail};
use kdsample::kdtree::BuilderKind;

/// Embree's BVH build quality, as the experiment names it (`embree-medium`, `embree-high`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EmbreeQuality {
    Medium,
    High,
}

/// A full build that is an alternative to sampling in the verdict.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FullBuild {
    /// The k-d tree of all primitives by another split search than the preset's.
    Kd(BuilderKind),
    /// Embree 3's BVH over the scene's triangles (`rtcCommitScene`), traced by `rtcIntersect1` /
    /// `rtcOccluded1`.
    Embree(EmbreeQuality),
}

/// Whether this kdsample was built with Embree (`--features embree`).
pub const EMBREE: bool = cfg!(feature = "embree");

/// The name prefix of Embree's full builds in results.csv's `builder` column.
const EMBREE_PREFIX: &str = "embree-";

impl FullBuild {
    /// `pruned`, `binned:64:2048`, ... (k-d builders, [`BuilderKind::parse`]), `embree-medium` or
    /// `embree-high`; Embree only where this kdsample was built with it.
    pub fn parse(s: &str) -> Result<FullBuild> {
        let q = match s {
            "embree-medium" => EmbreeQuality::Medium,
            "embree-high" => EmbreeQuality::High,
            _ => return BuilderKind::parse(s).map(FullBuild::Kd).map_err(|e| anyhow::anyhow!("{e}")),
        };
        if !EMBREE {
            bail!("{s}: this kdsample was built without Embree; rebuild with `--features embree`");
        }
        Ok(FullBuild::Embree(q))
    }

    /// The name in results.csv's `builder` column (and `--full-builders`).
    pub fn name(&self) -> String {
        match self {
            FullBuild::Kd(b) => b.name(),
            FullBuild::Embree(EmbreeQuality::Medium) => "embree-medium".into(),
            FullBuild::Embree(EmbreeQuality::High) => "embree-high".into(),
        }
    }

    pub fn is_embree(&self) -> bool {
        matches!(self, FullBuild::Embree(_))
    }

    /// The default alternatives: the pruned builder, and Embree MEDIUM and HIGH when built with Embree.
    pub fn defaults() -> Vec<FullBuild> {
        let mut v = vec![FullBuild::Kd(BuilderKind::parse("pruned").expect("a known builder"))];
        if EMBREE {
            v.extend([FullBuild::Embree(EmbreeQuality::Medium), FullBuild::Embree(EmbreeQuality::High)]);
        }
        v
    }
}

/// As its name (`pruned:64`, `embree-medium`).
impl serde::Serialize for FullBuild {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.name())
    }
}

/// Whether a `builder` column names an Embree build (no k-d tree: no SAH cost, no node counts).
pub fn is_embree(builder: &str) -> bool {
    builder.starts_with(EMBREE_PREFIX)
}

/// The build quality an Embree `builder` column names, as Embree spells it (`MEDIUM`, `HIGH`).
pub fn embree_quality(builder: &str) -> Option<String> {
    builder.strip_prefix(EMBREE_PREFIX).map(str::to_uppercase)
}

/// A builder column as words: `Embree MEDIUM`, or `pruned:64 builder`.
pub fn builder_label(builder: &str) -> String {
    match embree_quality(builder) {
        Some(q) => format!("Embree {q}"),
        None => format!("{builder} builder"),
    }
}

/// Embree's build of `scene`'s triangles at quality `q` and its trace of `rays`: the row of results.csv,
/// with T the `rtcCommitScene` time on a device with kdsample's thread count (after one untimed commit
/// that starts Embree's threads, as `bench` and `../shared/peers/embree_peer.c` time it) and t_ray by
/// [`super::trace::measure`] on the same rays as the k-d trees, in turn with their reference tree
/// (Embree's rays start at the root; it counts no nodes or tests, so those columns stay empty).
#[cfg(feature = "embree")]
pub fn embree_row(
    scene: &kdsample::scene::Scene,
    plan: &super::Plan,
    job: &super::Job,
    q: EmbreeQuality,
    traced: Option<&super::Traced>,
) -> Result<super::Row> {
    use crate::peers::embree::{Device, Mesh, Quality, Scene as EScene};
    use std::time::Instant;
    let quality = match q {
        EmbreeQuality::Medium => Quality::Medium,
        EmbreeQuality::High => Quality::High,
    };
    let dev = Device::new(&format!("threads={}", rayon::current_num_threads()))?;
    let mesh = Mesh::new(&scene.positions, &scene.triangles)?;
    EScene::new(&dev, &mesh, quality)?.commit()?;
    crate::memory::reset_peak_rss();
    let before = dev.bytes();
    let mut s = EScene::new(&dev, &mesh, quality)?;
    let t0 = Instant::now();
    s.commit()?;
    let seconds = t0.elapsed().as_secs_f64();
    let preset = plan.preset(job.kind);
    let n = scene.triangles.len();
    let mut row = super::Row {
        scene: scene.name.clone(),
        kind: job.kind.to_string(),
        preset: preset.name().into(),
        percent: 100.0,
        seed: job.seed,
        depth_from: plan.depth_from.name().into(),
        primitives: n,
        sample_size: n,
        memory_bytes: usize::try_from(dev.bytes() - before).unwrap_or(0),
        build_seconds: seconds,
        total_seconds: seconds,
        mode: super::FULL_MODE.into(),
        builder: job.builder.map(|b| b.name()).unwrap_or_default(),
        peak_rss_bytes: crate::memory::peak_rss_bytes(),
        ..super::Row::default()
    };
    if let Some((rays, reference)) = traced {
        let p = kdsample::kdtree::BuildParams::preset(preset);
        let m = super::trace::measure(&s, rays, &plan.timing, Some(reference));
        row.set_trace(&m, p.trav_cost as f64, p.isect_cost as f64);
        row.clear_counts();
    }
    Ok(row)
}

/// Without Embree there is no Embree row to make ([`FullBuild::parse`] refuses the names).
#[cfg(not(feature = "embree"))]
pub fn embree_row(
    _: &kdsample::scene::Scene,
    _: &super::Plan,
    _: &super::Job,
    _: EmbreeQuality,
    _: Option<&super::Traced>,
) -> Result<super::Row> {
    bail!("this kdsample was built without Embree; rebuild with `--features embree`")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_and_label_as_words() {
        for s in ["exact", "pruned:64", "binned:64:2048"] {
            let b = FullBuild::parse(s).unwrap();
            assert_eq!(FullBuild::parse(&b.name()).unwrap(), b);
            assert!(!b.is_embree() && !is_embree(&b.name()));
        }
        assert_eq!(builder_label("pruned:64"), "pruned:64 builder");
        assert_eq!(builder_label("embree-medium"), "Embree MEDIUM");
        let e = FullBuild::parse("embree-high");
        if EMBREE {
            let e = e.unwrap();
            assert!(e.is_embree() && is_embree(&e.name()) && e.name() == "embree-high");
            assert_eq!(FullBuild::defaults().len(), 3);
        } else {
            assert!(e.unwrap_err().to_string().contains("--features embree"));
            assert_eq!(FullBuild::defaults().len(), 1);
        }
        assert!(FullBuild::parse("embree-low").is_err());
    }
}
