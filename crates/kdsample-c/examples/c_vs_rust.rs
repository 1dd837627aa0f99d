//! The C API against the Rust library in one process, A/B interleaved: the built `libkdsample.so` is
//! opened with dlopen and its calls timed beside the same queries on the same tree (built and saved by
//! the C API, then loaded by both) and rays (the standard view's primary rays, and shadow rays from the
//! hits' leaves): single rays one by one on this thread, and batches on all threads.
//!
//! `cargo build --release -p kdsample-c --lib --examples`, then
//! `target/release/examples/c_vs_rust SCENE [SIZE [ROUNDS]]` (the library beside `examples/`, or
//! `$KDSAMPLE_C_LIB/libkdsample.so`). Prints each pair's medians and the median of the per-pair ratios.

use std::ffi::{CString, c_char, c_void};
use std::path::PathBuf;
use std::time::Instant;

use kd::{Accel, Ray, StartLeaf};

/// The C API's `KdsRay` and `KdsHit` (include/kdsample.h).
#[repr(C)]
#[derive(Clone, Copy, Default)]
struct KdsRay {
    org: [f32; 3],
    dir: [f32; 3],
    tnear: f32,
    tfar: f32,
}

#[repr(C)]
#[derive(Clone, Copy, Default, PartialEq, Debug)]
struct KdsHit {
    t: f32,
    u: f32,
    v: f32,
    ng: [f32; 3],
    geom_id: u32,
    prim_id: u32,
    start_leaf: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Default)]
struct KdsView {
    eye: [f32; 3],
    forward: [f32; 3],
    right: [f32; 3],
    up: [f32; 3],
    tan_half: f32,
    width: u32,
    height: u32,
    light: [f32; 3],
    diag: f32,
}

type Tree = *mut c_void;

/// The C API's calls this program uses, looked up in the opened library.
struct Api {
    scene_new: unsafe extern "C" fn(*mut *mut c_void) -> i32,
    add_file: unsafe extern "C" fn(*mut c_void, *const c_char, *mut u32) -> i32,
    build: unsafe extern "C" fn(*const c_void, *const c_void, *mut Tree) -> i32,
    save: unsafe extern "C" fn(Tree, *const c_char) -> i32,
    load: unsafe extern "C" fn(*const c_char, *mut Tree) -> i32,
    release: unsafe extern "C" fn(Tree),
    view: unsafe extern "C" fn(Tree, u32, u32, u32, *mut KdsView) -> i32,
    primary: unsafe extern "C" fn(*const KdsView, u32, u32, *mut KdsRay) -> i32,
    shadow: unsafe extern "C" fn(*const KdsView, *const KdsRay, *const KdsHit, *mut KdsRay) -> i32,
    intersect1: unsafe extern "C" fn(Tree, *const KdsRay, *mut KdsHit) -> i32,
    occluded1_from: unsafe extern "C" fn(Tree, *const KdsRay, u32, *mut u8) -> i32,
    intersect: unsafe extern "C" fn(Tree, *const KdsRay, usize, *mut KdsHit, u32, u32) -> i32,
    occluded_from: unsafe extern "C" fn(Tree, *const KdsRay, *const u32, usize, *mut u8, u32) -> i32,
    last_error: unsafe extern "C" fn() -> *const c_char,
}

/// A looked-up symbol as the function pointer type `T` the caller names (by the field it fills).
///
/// # Safety
/// `p` must be a function whose signature is `T`.
unsafe fn cast<T: Copy>(p: *mut c_void) -> T {
    assert_eq!(size_of::<T>(), size_of::<*mut c_void>(), "not a function pointer");
    // SAFETY: same size (checked); a function of signature `T` by the contract.
    unsafe { std::mem::transmute_copy(&p) }
}

fn open(path: &std::path::Path) -> Api {
    let c = CString::new(path.to_str().expect("UTF-8 path")).unwrap();
    // SAFETY: dlopen of a path; the library is kdsample's C API, whose initialisers have no preconditions.
    let lib = unsafe { libc::dlopen(c.as_ptr(), libc::RTLD_NOW | libc::RTLD_LOCAL) };
    assert!(!lib.is_null(), "cannot open {}: build it with `cargo build --release -p kdsample-c`", path.display());
    let sym = |name: &str| {
        let n = CString::new(name).unwrap();
        // SAFETY: a symbol lookup in a library that stays open for the program's life.
        let p = unsafe { libc::dlsym(lib, n.as_ptr()) };
        assert!(!p.is_null(), "{name} not in {}", path.display());
        p
    };
    // SAFETY: each symbol is the C API function of that name, whose signature is the one written here
    // (include/kdsample.h).
    unsafe {
        Api {
            scene_new: cast(sym("kds_scene_new")),
            add_file: cast(sym("kds_scene_add_file")),
            build: cast(sym("kds_scene_build")),
            save: cast(sym("kds_tree_save")),
            load: cast(sym("kds_tree_load")),
            release: cast(sym("kds_tree_release")),
            view: cast(sym("kds_standard_view")),
            primary: cast(sym("kds_view_primary_ray")),
            shadow: cast(sym("kds_view_shadow_ray")),
            intersect1: cast(sym("kds_intersect1")),
            occluded1_from: cast(sym("kds_occluded1_from")),
            intersect: cast(sym("kds_intersect")),
            occluded_from: cast(sym("kds_occluded_from")),
            last_error: cast(sym("kds_last_error")),
        }
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

/// Times `a` and `b` in turn over `rounds` pairs (a first on even rounds); prints both rates and the
/// median of time(rust) / time(c): the C API's speed relative to the Rust library's.
fn pair(what: &str, rays: usize, rounds: usize, mut rust: impl FnMut(), mut c: impl FnMut()) {
    let time = |f: &mut dyn FnMut()| {
        let t = Instant::now();
        f();
        t.elapsed().as_secs_f64()
    };
    let (mut tr, mut tc, mut q) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..rounds {
        let (r, cc) = if k % 2 == 0 {
            let r = time(&mut rust);
            (r, time(&mut c))
        } else {
            let cc = time(&mut c);
            (time(&mut rust), cc)
        };
        tr.push(r);
        tc.push(cc);
        q.push(r / cc);
    }
    let rate = |t: f64| rays as f64 / t * 1e-6;
    println!(
        "{what:<28} Rust {:7.2} Mrays/s   C API {:7.2} Mrays/s   C API / Rust {:.3} (median of {rounds} pairs)",
        rate(median(tr)),
        rate(median(tc)),
        median(q)
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scene = args.get(1).cloned().unwrap_or_else(|| "builtin:mountain:9".into());
    let size: u32 = args.get(2).map_or(1024, |s| s.parse().expect("SIZE"));
    let rounds: usize = args.get(3).map_or(7, |s| s.parse().expect("ROUNDS"));
    let lib = match std::env::var_os("KDSAMPLE_C_LIB") {
        Some(d) => PathBuf::from(d).join("libkdsample.so"),
        None => std::env::current_exe().unwrap().parent().unwrap().parent().unwrap().join("libkdsample.so"),
    };
    let api = open(&lib);
    let check = |st: i32, what: &str| {
        if st != 0 {
            // SAFETY: kds_last_error returns a NUL-terminated string owned by the library.
            let msg = unsafe { std::ffi::CStr::from_ptr((api.last_error)()) };
            panic!("{what}: {}", msg.to_string_lossy());
        }
    };
    // The C API builds the tree and saves it; the Rust library loads the very same tree.
    let saved = std::env::temp_dir().join(format!("kdsample-c-vs-rust-{}.kdtree", std::process::id()));
    let (mut s, mut tree) = (std::ptr::null_mut(), std::ptr::null_mut());
    let spec = CString::new(scene.clone()).unwrap();
    let path = CString::new(saved.to_str().unwrap()).unwrap();
    let mut view = KdsView::default();
    // SAFETY: the C API's contracts: live pointers to the right types, NUL-terminated strings.
    unsafe {
        check((api.scene_new)(&mut s), "scene");
        check((api.add_file)(s, spec.as_ptr(), std::ptr::null_mut()), "load");
        check((api.build)(s, std::ptr::null(), &mut tree), "build");
        check((api.save)(tree, path.as_ptr()), "save");
        // Both sides query the tree as loaded from the file: the same bytes, read the same way.
        (api.release)(tree);
        check((api.load)(path.as_ptr(), &mut tree), "load");
        check((api.view)(tree, 2, size, size, &mut view), "view");
    }
    let (accel, _) = Accel::load(&saved).expect("the saved tree");
    std::fs::remove_file(&saved).ok();
    let n = (size * size) as usize;
    let mut c_rays = vec![KdsRay::default(); n];
    for (i, r) in c_rays.iter_mut().enumerate() {
        // SAFETY: as above.
        unsafe { check((api.primary)(&view, i as u32 % size, i as u32 / size, r), "ray") };
    }
    let to_rust = |r: &KdsRay| Ray::segment(r.org.into(), r.dir.into(), r.tnear, r.tfar);
    let rays: Vec<Ray> = c_rays.iter().map(to_rust).collect();
    let mut c_hits = vec![KdsHit::default(); n];
    // SAFETY: as above; `c_hits` holds n hits.
    unsafe { check((api.intersect)(tree, c_rays.as_ptr(), n, c_hits.as_mut_ptr(), 0, 0), "batch") };
    let (mut c_shadows, mut starts) = (Vec::new(), Vec::new());
    for (r, h) in c_rays.iter().zip(&c_hits) {
        if h.geom_id != u32::MAX {
            let mut s = KdsRay::default();
            // SAFETY: as above.
            unsafe { check((api.shadow)(&view, r, h, &mut s), "shadow ray") };
            c_shadows.push(s);
            starts.push(h.start_leaf);
        }
    }
    let shadows: Vec<Ray> = c_shadows.iter().map(to_rust).collect();
    let leaves: Vec<StartLeaf> = starts.iter().map(|&s| StartLeaf(s)).collect();
    // The two agree before they are timed.
    let rust_hits = accel.closest_hits_leaf(&rays);
    for ((h, leaf), c) in rust_hits.iter().zip(&c_hits) {
        assert_eq!(h.map(|h| (h.t, h.face)), (c.geom_id != u32::MAX).then_some((c.t, c.prim_id)));
        assert_eq!(leaf.0, c.start_leaf);
    }
    let ns = shadows.len();
    println!(
        "{scene}: {n} primary rays ({size}x{size}), {ns} shadow rays; the tree built by the C API, loaded by both"
    );
    let mut out = vec![(None, StartLeaf::NONE); n];
    let mut occ_r = vec![false; ns];
    let mut occ_c = vec![0u8; ns];
    pair(
        "primary, one by one",
        n,
        rounds,
        || {
            // black_box: the answers are kept as C's are (unread, the compiler could drop their making).
            for (o, r) in out.iter_mut().zip(&rays) {
                *o = std::hint::black_box(accel.closest_hit_leaf(r));
            }
        },
        || {
            for (h, r) in c_hits.iter_mut().zip(&c_rays) {
                // SAFETY: as above.
                unsafe { (api.intersect1)(tree, r, h) };
            }
        },
    );
    pair(
        "shadow from leaf, one by one",
        ns,
        rounds,
        || {
            for ((o, r), &s) in occ_r.iter_mut().zip(&shadows).zip(&leaves) {
                *o = std::hint::black_box(accel.any_hit_from(r, s));
            }
        },
        || {
            for ((o, r), &s) in occ_c.iter_mut().zip(&c_shadows).zip(&starts) {
                // SAFETY: as above.
                unsafe { (api.occluded1_from)(tree, r, s, o) };
            }
        },
    );
    pair(
        "primary, batch, all threads",
        n,
        rounds,
        || drop(std::hint::black_box(accel.closest_hits_leaf(&rays))),
        // SAFETY: as above.
        || unsafe { check((api.intersect)(tree, c_rays.as_ptr(), n, c_hits.as_mut_ptr(), 0, 0), "batch") },
    );
    pair(
        "shadow, batch, all threads",
        ns,
        rounds,
        || drop(std::hint::black_box(accel.occluded_from(&shadows, &leaves))),
        // SAFETY: as above.
        || unsafe {
            check((api.occluded_from)(tree, c_shadows.as_ptr(), starts.as_ptr(), ns, occ_c.as_mut_ptr(), 0), "batch")
        },
    );
    assert_eq!(occ_r.iter().map(|&b| u8::from(b)).collect::<Vec<_>>(), occ_c, "shadow answers agree");
}
