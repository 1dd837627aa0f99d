//! The C and C++ examples built with the system compiler against the built library (installed with
//! `install.sh`, flags from `pkg-config` where it is installed) and run: their answers equal the Rust
//! library's on the same rays (hit count, shadowed count, the sum of t), several threads agree, the
//! static library links too.
//!
//! The library: `$KDSAMPLE_C_LIB` (a folder holding `libkdsample.so` and `.a`, as CI sets after
//! `cargo build --release -p kdsample-c`), else this test builds it (`cargo build -p kdsample-c` into
//! a target folder of its own, since the running `cargo test` holds the workspace's).

use std::path::{Path, PathBuf};
use std::process::Command;

use kd::scene::view::{StandardView, Up};
use kd::{Accel, BuildParams, SampleSpec, Scene};

fn manifest_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The folder of the built library.
fn library() -> PathBuf {
    if let Some(dir) = std::env::var_os("KDSAMPLE_C_LIB") {
        return PathBuf::from(dir);
    }
    let exe = std::env::current_exe().unwrap();
    // target/<profile>/deps/<test>: a target folder of its own beside the profiles.
    let target = exe.ancestors().nth(3).unwrap().join("kdsample-c-test");
    let st = Command::new(env!("CARGO"))
        .args(["build", "--locked", "-p", "kdsample-c", "--target-dir"])
        .arg(&target)
        .current_dir(manifest_dir())
        .status()
        .expect("cargo runs");
    assert!(st.success(), "cargo build -p kdsample-c failed");
    target.join("debug")
}

/// The folder holding the compiled examples.
struct Built {
    dir: PathBuf,
}

/// Runs `cmd`, panicking with its output unless it succeeds; returns its standard output.
fn run(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    assert!(out.status.success(), "{cmd:?} failed:\n{}{}", text(&out.stdout), text(&out.stderr));
    text(&out.stdout)
}

/// Installs the library into a temporary prefix and compiles every example against it.
fn build_examples() -> &'static Built {
    static B: std::sync::OnceLock<Built> = std::sync::OnceLock::new();
    B.get_or_init(|| {
        let lib = library();
        let dir = std::env::temp_dir().join(format!("kdsample-c-examples-{}", std::process::id()));
        let prefix = dir.join("prefix");
        run(Command::new("bash").arg(manifest_dir().join("install.sh")).arg(&prefix).arg(&lib));
        let libdir = prefix.join("lib");
        let flags: Vec<String> = match Command::new("pkg-config")
            .args(["--cflags", "--libs", "kdsample"])
            .env("PKG_CONFIG_PATH", libdir.join("pkgconfig"))
            .output()
        {
            Ok(o) if o.status.success() => {
                String::from_utf8(o.stdout).unwrap().split_whitespace().map(String::from).collect()
            }
            _ => {
                eprintln!("note: pkg-config not found; compiling with -I/-L flags of the installed prefix instead");
                vec![
                    format!("-I{}", prefix.join("include").display()),
                    format!("-L{}", libdir.display()),
                    "-lkdsample".into(),
                ]
            }
        };
        let src = manifest_dir().join("examples/c");
        let rpath = format!("-Wl,-rpath,{}", libdir.display());
        let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
        let cxx = std::env::var("CXX").unwrap_or_else(|_| "c++".into());
        for name in ["render", "threads", "bench"] {
            run(Command::new(&cc)
                .args(["-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror"])
                .arg(src.join(format!("{name}.c")))
                .args(&flags)
                .args([&rpath, "-lm", "-lpthread", "-o"])
                .arg(dir.join(name)));
        }
        run(Command::new(&cxx)
            .args(["-std=c++17", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror"])
            .arg(src.join("render.cpp"))
            .args(&flags)
            .args([&rpath, "-o"])
            .arg(dir.join("render_cpp")));
        // The static library: the same renderer with no shared library at run time.
        run(Command::new(&cc)
            .args(["-std=c99", "-O2", &format!("-I{}", prefix.join("include").display())])
            .arg(src.join("render.c"))
            .arg(libdir.join("libkdsample.a"))
            .args(["-lpthread", "-ldl", "-lm", "-o"])
            .arg(dir.join("render_static")));
        Built { dir }
    })
}

/// The examples' line, computed with the Rust library on the same rays: the standard view of the
/// tree's box, closest hits, shadow rays from the hits' leaves.
fn rust_line(spec: &str, size: u32, sample: Option<SampleSpec>) -> (usize, usize, usize, f64) {
    let scene = Scene::load(spec).unwrap();
    let accel = Accel::build_with(&scene, &BuildParams::fast(), sample.as_ref()).unwrap();
    let view = StandardView::with_up(&accel.tree().bounds(), Up::Y).with_size(size, size);
    let (mut hits, mut shadowed, mut t_sum) = (0, 0, 0.0f64);
    for r in view.primary_rays() {
        let (h, leaf) = accel.closest_hit_leaf(&r);
        if let Some(h) = h {
            hits += 1;
            t_sum += f64::from(h.t);
            shadowed += usize::from(accel.any_hit_from(&view.shadow_ray(&r, h.t, h.normal), leaf));
        }
    }
    ((size * size) as usize, hits, shadowed, t_sum)
}

/// `rays=N hits=H shadowed=S t_sum=T` read back.
fn parse_line(out: &str) -> (usize, usize, usize, f64) {
    let line = out.lines().find(|l| l.starts_with("rays=")).unwrap_or_else(|| panic!("no result line in {out:?}"));
    let v: Vec<&str> = line.split_whitespace().map(|kv| kv.split('=').nth(1).unwrap()).collect();
    (v[0].parse().unwrap(), v[1].parse().unwrap(), v[2].parse().unwrap(), v[3].parse().unwrap())
}

/// A built-in scene, and two shared scenes (an OBJ and a gzipped PLY) where they are.
fn scenes() -> Vec<String> {
    let mut s = vec!["builtin:mountain:6".to_string()];
    let dir = std::env::var("KDSAMPLE_SCENES").unwrap_or_else(|_| "../../../shared/scenes".into());
    for name in ["stanford-bunny.obj", "dragon_vrip_res4.ply.gz"] {
        let path = Path::new(&dir).join(name);
        let path = if path.is_absolute() { path } else { manifest_dir().join(path) };
        if path.is_file() {
            s.push(path.display().to_string());
        } else {
            eprintln!("skipped: the shared scene {} (not found; set KDSAMPLE_SCENES)", path.display());
        }
    }
    s
}

#[test]
fn c_and_cpp_renderers_answer_as_the_rust_library() {
    let b = build_examples();
    for spec in scenes() {
        let want = rust_line(&spec, 160, None);
        assert!(want.1 > 1000, "{spec}: the view sees the scene ({want:?})");
        let image = b.dir.join("out.ppm");
        let c = run(Command::new(b.dir.join("render")).args([&spec, "-s", "160", "-o"]).arg(&image));
        assert_eq!(parse_line(&c), want, "{spec}: render.c against the Rust library");
        let ppm = std::fs::read(&image).unwrap();
        assert!(ppm.starts_with(b"P6\n160 160\n255\n") && ppm.len() == 15 + 3 * 160 * 160, "{spec}: the image");
        let cpp = run(Command::new(b.dir.join("render_cpp")).args([&spec, "160"]));
        assert_eq!(parse_line(&cpp), want, "{spec}: render.cpp against the Rust library");
        let stat = run(Command::new(b.dir.join("render_static")).args([&spec, "-s", "160"]));
        assert_eq!(parse_line(&stat), want, "{spec}: render.c linked statically");
        // A sampled, refined build: the same answers (an exact tree), through the options struct.
        let sampled = rust_line(&spec, 160, Some(SampleSpec::new(10.0, 0).refined()));
        assert_eq!(sampled, want, "{spec}: the sampled tree's answers are the full tree's");
        let c = run(Command::new(b.dir.join("render")).args([&spec, "-s", "160", "-p", "10", "-r"]));
        assert_eq!(parse_line(&c), want, "{spec}: render.c, sampled");
    }
}

#[test]
fn pthreads_querying_one_tree_at_once_agree_with_the_batch() {
    let b = build_examples();
    for spec in scenes() {
        let out = run(Command::new(b.dir.join("threads")).args([&spec, "96"]));
        assert!(out.contains("threads=4 rays=9216 mismatches=0"), "{spec}: {out}");
    }
}

#[test]
fn bench_runs_and_prints_both_rates() {
    let b = build_examples();
    let out = run(Command::new(b.dir.join("bench")).args(["builtin:mountain:5", "-s", "64", "-n", "2"]));
    for want in ["primary  C loop", "shadow   C loop", "C / library", "batch    packets"] {
        assert!(out.contains(want), "{want:?} not in {out}");
    }
}

#[test]
fn a_bad_mesh_makes_the_renderer_say_why_and_exit_nonzero() {
    let b = build_examples();
    let bad = b.dir.join("bad.obj");
    std::fs::write(&bad, "v 0 0 0\nf 1 2 3\n").unwrap();
    let out = Command::new(b.dir.join("render")).arg(&bad).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.obj") && err.contains("KDS_ERROR_"), "{err}");
}
