//! Built-in procedural scenes after Eric Haines' Standard Procedural Databases (SPD).
//!
//! Each scene is sized by one integer and is deterministic: the same mesh, bit for bit, on every run.
//! [`triangle_count`] gives the exact count at every size without building the mesh.

use std::f64::consts::{PI, TAU};

use glam::{DMat3, DVec3, Vec3};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

use super::{Mesh, SceneError};

/// A built-in scene: its name, what it looks like, and its valid sizes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BuiltinInfo {
    pub name: &'static str,
    pub description: &'static str,
    pub default_size: u32,
    pub min_size: u32,
    pub max_size: u32,
}

/// Every built-in scene. Maximum sizes keep each scene under about 50M triangles.
const BUILTINS: &[BuiltinInfo] = &[
    BuiltinInfo {
        name: "mountain",
        description: "fractal terrain (diamond-square) on a 2^SIZE x 2^SIZE grid; uniform triangles",
        default_size: 9,
        min_size: 1,
        max_size: 12,
    },
    BuiltinInfo {
        name: "tetra",
        description: "Sierpinski tetrahedron of level SIZE (4^SIZE tetrahedra); uniform, many coplanar faces",
        default_size: 9,
        min_size: 0,
        max_size: 11,
    },
    BuiltinInfo {
        name: "city",
        description: "SIZE x SIZE city blocks of boxes with window grids and towers on a ground plane; mixed sizes, \
                      many axis-aligned coplanar faces",
        default_size: 80,
        min_size: 1,
        max_size: 384,
    },
    BuiltinInfo {
        name: "sphereflake",
        description: "sphereflake of recursion level SIZE (9 children per sphere); very uneven triangle sizes",
        default_size: 4,
        min_size: 0,
        max_size: 5,
    },
    BuiltinInfo {
        name: "gears",
        description: "flat field of SIZE x SIZE meshing gears with axle holes; thin triangles, coplanar faces",
        default_size: 32,
        min_size: 1,
        max_size: 200,
    },
];

/// The built-in scenes, for `kdsample scenes`.
pub fn list() -> &'static [BuiltinInfo] {
    BUILTINS
}

/// The built-in scene called `name`, if any.
pub fn info(name: &str) -> Option<&'static BuiltinInfo> {
    BUILTINS.iter().find(|b| b.name == name)
}

/// Exact triangle count of scene `name` at `size`; `None` for an unknown name or a size out of range.
pub fn triangle_count(name: &str, size: u32) -> Option<u64> {
    let info = info(name)?;
    if !(info.min_size..=info.max_size).contains(&size) {
        return None;
    }
    Some(match info.name {
        "mountain" => 2 * 4u64.pow(size),
        "tetra" => 4u64.pow(size + 1),
        "city" => city_counts(&city_layout(size)).1,
        "sphereflake" => sphereflake_spheres(size) * SPHERE_TRIS as u64,
        "gears" => (size as u64).pow(2) * GEAR_TRIS as u64,
        _ => unreachable!("every listed scene has a count"),
    })
}

/// Generates scene `name` at `size` (a decimal integer; `None` means the default size).
pub fn generate(name: &str, size: Option<&str>) -> Result<Mesh, SceneError> {
    let info = info(name).ok_or_else(|| SceneError::UnknownBuiltin { name: name.into() })?;
    generate_size(name, parse_size(info, size)?)
}

/// The size a `SIZE` string asks for: the default when absent; range checks are left to the caller.
fn parse_size(info: &BuiltinInfo, size: Option<&str>) -> Result<u32, SceneError> {
    match size {
        None => Ok(info.default_size),
        Some(text) => text.parse::<u32>().map_err(|_| bad_size(info, text, "not a whole number")),
    }
}

/// Generates scene `name` at numeric `size`, which must lie within the scene's range.
pub fn generate_size(name: &str, size: u32) -> Result<Mesh, SceneError> {
    let info = info(name).ok_or_else(|| SceneError::UnknownBuiltin { name: name.into() })?;
    if !(info.min_size..=info.max_size).contains(&size) {
        return Err(bad_size(info, &size.to_string(), "out of range"));
    }
    Ok(match info.name {
        "mountain" => mountain(size),
        "tetra" => tetra(size),
        "city" => city(size),
        "sphereflake" => sphereflake(size),
        "gears" => gears(size),
        _ => unreachable!("every listed scene has a generator"),
    })
}

fn bad_size(info: &BuiltinInfo, text: &str, what: &str) -> SceneError {
    SceneError::BadBuiltinSize {
        name: info.name.into(),
        size: text.into(),
        msg: format!(
            "{what}; SIZE must be an integer from {} to {} (default {})",
            info.min_size, info.max_size, info.default_size
        ),
    }
}

/// Appends the vertices `pts` and returns the index of the first.
fn push_vertices(mesh: &mut Mesh, pts: impl IntoIterator<Item = Vec3>) -> u32 {
    let base = mesh.positions.len() as u32;
    mesh.positions.extend(pts);
    base
}

/// Appends the quad `a b c d` (counter-clockwise seen from the front) as two triangles.
#[inline]
fn push_quad(mesh: &mut Mesh, a: u32, b: u32, c: u32, d: u32) {
    mesh.triangles.push([a, b, c]);
    mesh.triangles.push([a, c, d]);
}

// ---------------------------------------------------------------------------------------------
// mountain

const MOUNTAIN_SEED: u64 = 0x5350_445f_6d6f_756e; // "SPD_moun"
const MOUNTAIN_EXTENT: f32 = 100.0;
/// Amplitude of the first displacement and its decay per halving (roughness H = 1).
const MOUNTAIN_AMPLITUDE: f32 = 20.0;
const MOUNTAIN_DECAY: f32 = 0.5;

/// Diamond-square fractal terrain over a `2^level` square grid in the xz-plane, y up.
fn mountain(level: u32) -> Mesh {
    let n = 1usize << level;
    let w = n + 1;
    let mut h = vec![0.0f32; w * w];
    let mut rng = Pcg64::seed_from_u64(MOUNTAIN_SEED);
    let mut amp = MOUNTAIN_AMPLITUDE;
    for idx in [0, n, n * w, n * w + n] {
        h[idx] = rng.random_range(-0.5f32..0.5) * amp;
    }
    let mut step = n;
    while step > 1 {
        let half = step / 2;
        // Diamond step: square centres from their four corners.
        for y in (half..n).step_by(step) {
            for x in (half..n).step_by(step) {
                let avg = 0.25
                    * (h[(y - half) * w + x - half]
                        + h[(y - half) * w + x + half]
                        + h[(y + half) * w + x - half]
                        + h[(y + half) * w + x + half]);
                h[y * w + x] = avg + rng.random_range(-1.0f32..1.0) * amp;
            }
        }
        // Square step: edge midpoints from their (up to four) diamond neighbours.
        for y in (0..=n).step_by(half) {
            for x in ((y + half) % step..=n).step_by(step) {
                let (mut sum, mut cnt) = (0.0f32, 0.0f32);
                if x >= half {
                    sum += h[y * w + x - half];
                    cnt += 1.0;
                }
                if x + half <= n {
                    sum += h[y * w + x + half];
                    cnt += 1.0;
                }
                if y >= half {
                    sum += h[(y - half) * w + x];
                    cnt += 1.0;
                }
                if y + half <= n {
                    sum += h[(y + half) * w + x];
                    cnt += 1.0;
                }
                h[y * w + x] = sum / cnt + rng.random_range(-1.0f32..1.0) * amp;
            }
        }
        amp *= MOUNTAIN_DECAY;
        step = half;
    }
    let mut mesh = Mesh { positions: Vec::with_capacity(w * w), triangles: Vec::with_capacity(2 * n * n) };
    let cell = MOUNTAIN_EXTENT / n as f32;
    let origin = -0.5 * MOUNTAIN_EXTENT;
    for z in 0..w {
        for x in 0..w {
            mesh.positions.push(Vec3::new(origin + x as f32 * cell, h[z * w + x], origin + z as f32 * cell));
        }
    }
    for z in 0..n as u32 {
        for x in 0..n as u32 {
            let v00 = z * w as u32 + x;
            let v01 = v00 + w as u32;
            // Counter-clockwise seen from above (+y): (x, z) -> (x, z+1) -> (x+1, z+1) -> (x+1, z).
            push_quad(&mut mesh, v00, v01, v01 + 1, v00 + 1);
        }
    }
    mesh
}

// ---------------------------------------------------------------------------------------------
// tetra

const TETRA_EDGE: f64 = 100.0;

/// Sierpinski tetrahedron: a regular tetrahedron (apex up) replaced `level` times by its four
/// half-size corner copies. Computed in f64 so shared corners are bitwise equal.
fn tetra(level: u32) -> Mesh {
    let count = 4usize.pow(level);
    let mut mesh = Mesh { positions: Vec::with_capacity(4 * count), triangles: Vec::with_capacity(4 * count) };
    let r = TETRA_EDGE / 3f64.sqrt();
    let h = TETRA_EDGE * (2.0f64 / 3.0).sqrt();
    let base = |k: f64| {
        let a = TAU * k / 3.0 + 0.5 * PI;
        DVec3::new(r * a.cos(), -0.25 * h, r * a.sin())
    };
    let mut v = [base(0.0), base(1.0), base(2.0), DVec3::new(0.0, 0.75 * h, 0.0)];
    if (v[1] - v[0]).cross(v[2] - v[0]).dot(v[3] - v[0]) < 0.0 {
        v.swap(1, 2);
    }
    tetra_rec(&mut mesh, v, level);
    mesh
}

/// Emits tetrahedron `v` (positively oriented) subdivided `level` times, faces wound outward.
fn tetra_rec(mesh: &mut Mesh, v: [DVec3; 4], level: u32) {
    if level == 0 {
        let b = push_vertices(mesh, v.map(|p| p.as_vec3()));
        mesh.triangles.extend([[b, b + 2, b + 1], [b, b + 1, b + 3], [b, b + 3, b + 2], [b + 1, b + 2, b + 3]]);
        return;
    }
    for k in 0..4 {
        let sub = std::array::from_fn(|i| if i == k { v[k] } else { (v[k] + v[i]) * 0.5 });
        tetra_rec(mesh, sub, level - 1);
    }
}

// ---------------------------------------------------------------------------------------------
// sphereflake

/// UV-sphere tessellation, the same for every sphere: 28 slices, 14 stacks, triangle fans at the poles.
const SPHERE_SLICES: u32 = 28;
const SPHERE_STACKS: u32 = 14;
const SPHERE_TRIS: u32 = 2 * SPHERE_SLICES * (SPHERE_STACKS - 1);
const SPHERE_VERTS: u32 = 2 + SPHERE_SLICES * (SPHERE_STACKS - 1);
const SPHEREFLAKE_RADIUS: f64 = 10.0;

/// Spheres in a sphereflake of `level`: 1 + 9 + ... + 9^level.
fn sphereflake_spheres(level: u32) -> u64 {
    (9u64.pow(level + 1) - 1) / 8
}

/// Unit UV sphere around local +z: vertices (pole, rings, pole) and outward-wound triangles.
fn unit_sphere() -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let (s, t) = (SPHERE_SLICES, SPHERE_STACKS);
    let mut verts = Vec::with_capacity(SPHERE_VERTS as usize);
    verts.push(DVec3::Z);
    for j in 1..t {
        let theta = PI * j as f64 / t as f64;
        for i in 0..s {
            let phi = TAU * i as f64 / s as f64;
            verts.push(DVec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos()));
        }
    }
    verts.push(-DVec3::Z);
    let ring = |j: u32, i: u32| 1 + (j - 1) * s + i % s;
    let bottom = SPHERE_VERTS - 1;
    let mut tris = Vec::with_capacity(SPHERE_TRIS as usize);
    for i in 0..s {
        tris.push([0, ring(1, i), ring(1, i + 1)]);
    }
    for j in 1..t - 1 {
        for i in 0..s {
            let (u0, u1, l0, l1) = (ring(j, i), ring(j, i + 1), ring(j + 1, i), ring(j + 1, i + 1));
            tris.push([u0, l0, l1]);
            tris.push([u0, l1, u1]);
        }
    }
    for i in 0..s {
        tris.push([bottom, ring(t - 1, i + 1), ring(t - 1, i)]);
    }
    (verts, tris)
}

/// Child directions and frames in the parent's frame (columns: tangent, bitangent, up): six around
/// the equator and three on top between them, as in SPD's balls.
fn sphereflake_children() -> [(DVec3, DMat3); 9] {
    std::array::from_fn(|k| {
        let (phi, elev) =
            if k < 6 { (TAU * k as f64 / 6.0, 0.0) } else { (TAU * (k - 6) as f64 / 3.0 + PI / 6.0, PI / 3.0) };
        let d = DVec3::new(elev.cos() * phi.cos(), elev.cos() * phi.sin(), elev.sin());
        let a = DVec3::new(-elev.sin() * phi.cos(), -elev.sin() * phi.sin(), elev.cos());
        (d, DMat3::from_cols(a, d.cross(a), d))
    })
}

/// What every sphere of a sphereflake shares: the unit-sphere mesh and the children's placement.
struct Flake {
    verts: Vec<DVec3>,
    tris: Vec<[u32; 3]>,
    children: [(DVec3, DMat3); 9],
}

/// Recursive sphereflake: every sphere carries nine touching children of a third of its radius.
fn sphereflake(level: u32) -> Mesh {
    let spheres = sphereflake_spheres(level) as usize;
    let mut mesh = Mesh {
        positions: Vec::with_capacity(spheres * SPHERE_VERTS as usize),
        triangles: Vec::with_capacity(spheres * SPHERE_TRIS as usize),
    };
    let (verts, tris) = unit_sphere();
    let flake = Flake { verts, tris, children: sphereflake_children() };
    // Base sphere stands on +y: frame (z, x, y) is right-handed.
    let frame = DMat3::from_cols(DVec3::Z, DVec3::X, DVec3::Y);
    sphereflake_rec(&mut mesh, &flake, DVec3::ZERO, SPHEREFLAKE_RADIUS, frame, level);
    mesh
}

/// Emits the sphere at `center` (local axes `frame`) and, `level` more times, its children.
fn sphereflake_rec(mesh: &mut Mesh, f: &Flake, center: DVec3, radius: f64, frame: DMat3, level: u32) {
    let b = push_vertices(mesh, f.verts.iter().map(|&t| (center + frame * (t * radius)).as_vec3()));
    mesh.triangles.extend(f.tris.iter().map(|t| t.map(|i| b + i)));
    if level == 0 {
        return;
    }
    let child_radius = radius / 3.0;
    for &(dir, child_frame) in &f.children {
        let c = center + frame * dir * (radius + child_radius);
        sphereflake_rec(mesh, f, c, child_radius, frame * child_frame, level - 1);
    }
}

// ---------------------------------------------------------------------------------------------
// city

const CITY_SEED: u64 = 0x5350_445f_6369_7479; // "SPD_city"
/// Block pitch, lot side and heights in metres; the city is then scaled to `CITY_EXTENT` units.
const BLOCK: f64 = 40.0;
const LOT: f64 = 30.0;
const CURB: f64 = 0.25;
const FLOOR: f64 = 3.5;
const WINDOW: f64 = 3.5;
const CITY_EXTENT: f64 = 100.0;
/// Radius, in blocks, over which buildings get taller and towers commoner towards the centre.
const DOWNTOWN: f64 = 16.0;

/// An axis-aligned box without a bottom face; its walls are `floors` x columns window grids.
#[derive(Clone, Copy, Debug)]
struct CityBox {
    lo: DVec3,
    hi: DVec3,
    floors: u32,
    cols_x: u32,
    cols_z: u32,
}

impl CityBox {
    /// A building box on footprint `[x0, x1] x [z0, z1]` from `y0`, `floors` storeys high.
    fn building(x0: f64, z0: f64, x1: f64, z1: f64, y0: f64, floors: u32) -> Self {
        let cols = |w: f64| ((w / WINDOW).round() as u32).max(1);
        CityBox {
            lo: DVec3::new(x0, y0, z0),
            hi: DVec3::new(x1, y0 + floors as f64 * FLOOR, z1),
            floors,
            cols_x: cols(x1 - x0),
            cols_z: cols(z1 - z0),
        }
    }

    fn triangles(&self) -> u64 {
        2 + 4 * self.floors as u64 * (self.cols_x + self.cols_z) as u64
    }

    fn vertices(&self) -> u64 {
        4 + 2 * (self.floors as u64 + 1) * (self.cols_x + self.cols_z + 2) as u64
    }
}

/// Vertex and triangle counts of a city: its boxes plus the two-triangle ground plane.
fn city_counts(boxes: &[CityBox]) -> (u64, u64) {
    boxes.iter().fold((4, 2), |(v, t), b| (v + b.vertices(), t + b.triangles()))
}

/// The boxes of an `n` x `n` city, in metres: a curb slab per block, then zero to four buildings,
/// taller downtown, or a stepped tower. A block depends only on its position relative to the centre,
/// so each city contains the next smaller one and counts grow strictly with `n`.
fn city_layout(n: u32) -> Vec<CityBox> {
    let mut boxes = Vec::with_capacity(n as usize * n as usize * 4);
    let margin = 0.5 * (BLOCK - LOT);
    let first = -((n / 2) as i32);
    for bz in 0..n {
        for bx in 0..n {
            let (i, j) = (first + bx as i32, first + bz as i32);
            let mut rng = Pcg64::seed_from_u64(CITY_SEED ^ ((i as u32 as u64) << 32 | j as u32 as u64));
            let (x0, z0) = (bx as f64 * BLOCK + margin, bz as f64 * BLOCK + margin);
            boxes.push(CityBox {
                lo: DVec3::new(x0, 0.0, z0),
                hi: DVec3::new(x0 + LOT, CURB, z0 + LOT),
                floors: 1,
                cols_x: 1,
                cols_z: 1,
            });
            let d2 = ((i as f64 + 0.5).powi(2) + (j as f64 + 0.5).powi(2)) / (DOWNTOWN * DOWNTOWN);
            let downtown = (-d2).exp();
            let roll = rng.random_range(0.0f64..1.0);
            if roll < 0.07 {
                continue; // a park: just the curb slab
            }
            if roll < 0.09 + 0.16 * downtown {
                let floors = rng.random_range(20..=40u32) + (40.0 * downtown) as u32;
                let set = rng.random_range(1..=2u32) as f64;
                let (f0, f1) = ((0.45 * floors as f64) as u32, (0.35 * floors as f64) as u32);
                let (mut lo, mut y) = (set, CURB);
                for f in [f0, f1, floors - f0 - f1] {
                    let b = CityBox::building(x0 + lo, z0 + lo, x0 + LOT - lo, z0 + LOT - lo, y, f);
                    y = b.hi.y;
                    boxes.push(b);
                    lo += 3.0;
                }
                continue;
            }
            let max_floors = 3 + (12.0 * downtown) as u32 + (roll * 6.0) as u32;
            let lots: &[[f64; 4]] = match rng.random_range(0..3u32) {
                0 => &[[0.0, 0.0, 1.0, 1.0]],
                1 if rng.random_bool(0.5) => &[[0.0, 0.0, 0.5, 1.0], [0.5, 0.0, 1.0, 1.0]],
                1 => &[[0.0, 0.0, 1.0, 0.5], [0.0, 0.5, 1.0, 1.0]],
                _ => &[[0.0, 0.0, 0.5, 0.5], [0.5, 0.0, 1.0, 0.5], [0.0, 0.5, 0.5, 1.0], [0.5, 0.5, 1.0, 1.0]],
            };
            for l in lots {
                let sx = rng.random_range(1..=3u32) as f64;
                let sz = rng.random_range(1..=3u32) as f64;
                let floors = rng.random_range(1..=max_floors);
                boxes.push(CityBox::building(
                    x0 + l[0] * LOT + sx,
                    z0 + l[1] * LOT + sz,
                    x0 + l[2] * LOT - sx,
                    z0 + l[3] * LOT - sz,
                    CURB,
                    floors,
                ));
            }
        }
    }
    boxes
}

/// Evenly spaced coordinates from `a` to `b` in `n` steps, with both ends exact.
fn ticks(a: f64, b: f64, n: u32) -> Vec<f64> {
    (0..=n).map(|k| if k == n { b } else { a + (b - a) * k as f64 / n as f64 }).collect()
}

/// Appends a grid of quads with vertices `point(us[i], vs[j])`; faces toward `du x dv`, or away if `flip`.
fn push_grid(mesh: &mut Mesh, us: &[f64], vs: &[f64], flip: bool, point: impl Fn(f64, f64) -> Vec3) {
    let nu = us.len() as u32;
    let b = push_vertices(mesh, vs.iter().flat_map(|&v| us.iter().map(move |&u| (u, v))).map(|(u, v)| point(u, v)));
    for j in 0..vs.len() as u32 - 1 {
        for i in 0..nu - 1 {
            let (v00, v10) = (b + j * nu + i, b + j * nu + i + 1);
            let (v01, v11) = (v00 + nu, v10 + nu);
            if flip {
                push_quad(mesh, v00, v01, v11, v10);
            } else {
                push_quad(mesh, v00, v10, v11, v01);
            }
        }
    }
}

/// A city of boxes on a two-triangle ground plane, scaled so the blocks span `CITY_EXTENT` units.
fn city(n: u32) -> Mesh {
    let boxes = city_layout(n);
    let (nv, nt) = city_counts(&boxes);
    let mut mesh = Mesh { positions: Vec::with_capacity(nv as usize), triangles: Vec::with_capacity(nt as usize) };
    let half = 0.5 * n as f64 * BLOCK;
    // Small cities are not blown up: a tower must stay within scene scale.
    let scale = CITY_EXTENT / (n.max(8) as f64 * BLOCK);
    let world = |x: f64, y: f64, z: f64| DVec3::new((x - half) * scale, y * scale, (z - half) * scale).as_vec3();
    let g = [-BLOCK, 2.0 * half + BLOCK];
    push_grid(&mut mesh, &g, &g, true, |x, z| world(x, 0.0, z));
    for b in &boxes {
        let (lo, hi) = (b.lo, b.hi);
        let xs = ticks(lo.x, hi.x, b.cols_x);
        let zs = ticks(lo.z, hi.z, b.cols_z);
        let ys = ticks(lo.y, hi.y, b.floors);
        push_grid(&mut mesh, &[lo.x, hi.x], &[lo.z, hi.z], true, |x, z| world(x, hi.y, z));
        push_grid(&mut mesh, &zs, &ys, false, |z, y| world(lo.x, y, z));
        push_grid(&mut mesh, &zs, &ys, true, |z, y| world(hi.x, y, z));
        push_grid(&mut mesh, &xs, &ys, true, |x, y| world(x, y, lo.z));
        push_grid(&mut mesh, &xs, &ys, false, |x, y| world(x, y, hi.z));
    }
    mesh
}

// ---------------------------------------------------------------------------------------------
// gears

/// Teeth per gear (a multiple of 4, so that a checkerboard of half-tooth phases meshes both ways).
const GEAR_TEETH: u32 = 32;
const GEAR_OUTLINE: u32 = 4 * GEAR_TEETH;
const GEAR_TRIS: u32 = 8 * GEAR_OUTLINE;
const GEAR_VERTS: u32 = 4 * GEAR_OUTLINE;
const GEARS_EXTENT: f64 = 100.0;

/// Gear outline on the unit pitch circle as (angle, radius), one tooth per four points.
fn gear_outline(phase: f64) -> Vec<(f64, f64)> {
    let pitch = TAU / GEAR_TEETH as f64;
    let module = 2.0 / GEAR_TEETH as f64;
    let (tip, root) = (1.0 + module, 1.0 - 1.25 * module);
    (0..GEAR_TEETH)
        .flat_map(|k| {
            let c = phase + k as f64 * pitch;
            [(c - 0.30 * pitch, root), (c - 0.15 * pitch, tip), (c + 0.15 * pitch, tip), (c + 0.30 * pitch, root)]
        })
        .collect()
}

/// An `n` x `n` field of flat gears in the xz-plane, each meshing with its four neighbours.
fn gears(n: u32) -> Mesh {
    let count = n as usize * n as usize;
    let mut mesh = Mesh {
        positions: Vec::with_capacity(count * GEAR_VERTS as usize),
        triangles: Vec::with_capacity(count * GEAR_TRIS as usize),
    };
    let spacing = GEARS_EXTENT / n as f64;
    let radius = 0.5 * spacing;
    let (hole, thick) = (0.3, 0.25);
    // Unit-gear (x, z) offsets for both phases: outline, then the axle hole at the same angles.
    let templates: [Vec<(DVec3, DVec3)>; 2] = [0.0, 0.5 * TAU / GEAR_TEETH as f64].map(|phase| {
        gear_outline(phase)
            .into_iter()
            .map(|(a, r)| (DVec3::new(r * a.cos(), 0.0, r * a.sin()), DVec3::new(hole * a.cos(), 0.0, hole * a.sin())))
            .collect()
    });
    let m = GEAR_OUTLINE;
    for gz in 0..n {
        for gx in 0..n {
            let c = DVec3::new(
                (gx as f64 - 0.5 * (n - 1) as f64) * spacing,
                0.0,
                (gz as f64 - 0.5 * (n - 1) as f64) * spacing,
            );
            let t = &templates[((gx + gz) % 2) as usize];
            let at = |p: DVec3, y: f64| (c + p * radius + DVec3::new(0.0, y * radius, 0.0)).as_vec3();
            // Vertex blocks: outer top, outer bottom, hole top, hole bottom.
            let b = push_vertices(&mut mesh, t.iter().map(|&(o, _)| at(o, thick)));
            push_vertices(&mut mesh, t.iter().map(|&(o, _)| at(o, 0.0)));
            push_vertices(&mut mesh, t.iter().map(|&(_, h)| at(h, thick)));
            push_vertices(&mut mesh, t.iter().map(|&(_, h)| at(h, 0.0)));
            let (ot, ob, ht, hb) = (b, b + m, b + 2 * m, b + 3 * m);
            for i in 0..m {
                let j = (i + 1) % m;
                push_quad(&mut mesh, ht + i, ht + j, ot + j, ot + i); // top face ring (+y)
                push_quad(&mut mesh, hb + i, ob + i, ob + j, hb + j); // bottom face ring (-y)
                push_quad(&mut mesh, ot + i, ot + j, ob + j, ob + i); // outer wall (outward)
                push_quad(&mut mesh, ht + i, hb + i, hb + j, ht + j); // axle hole wall (toward the axis)
            }
        }
    }
    mesh
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::is_degenerate;

    /// Small sizes of every scene, cheap enough for debug builds.
    fn small_sizes(info: &BuiltinInfo) -> std::ops::RangeInclusive<u32> {
        let hi = match info.name {
            "mountain" => 5,
            "tetra" => 4,
            "city" => 6,
            "sphereflake" => 2,
            "gears" => 4,
            _ => info.min_size,
        };
        info.min_size..=hi
    }

    fn assert_well_formed(name: &str, size: u32, mesh: &Mesh) {
        let n = mesh.positions.len();
        assert!(mesh.positions.iter().all(|p| p.is_finite()), "{name}:{size}: non-finite vertex");
        for (f, t) in mesh.triangles.iter().enumerate() {
            assert!(t.iter().all(|&i| (i as usize) < n), "{name}:{size}: triangle {f} index out of range");
            let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
            assert!(!is_degenerate(a, b, c), "{name}:{size}: triangle {f} is degenerate: {a} {b} {c}");
        }
        assert!(mesh.positions.iter().all(|p| p.abs().max_element() <= 200.0), "{name}:{size}: out of scale");
    }

    #[test]
    fn every_scene_at_small_sizes_has_exactly_the_counted_valid_triangles() {
        for info in list() {
            for size in small_sizes(info) {
                let mesh = generate(info.name, Some(&size.to_string())).unwrap();
                assert_eq!(Some(mesh.triangles.len() as u64), triangle_count(info.name, size), "{}:{size}", info.name);
                assert_well_formed(info.name, size, &mesh);
            }
        }
    }

    #[test]
    fn every_vertex_is_used_by_some_triangle() {
        for info in list() {
            let size = *small_sizes(info).end();
            let mesh = generate_size(info.name, size).unwrap();
            let mut used = vec![false; mesh.positions.len()];
            mesh.triangles.iter().flatten().for_each(|&i| used[i as usize] = true);
            assert!(used.iter().all(|&u| u), "{}:{size}", info.name);
        }
    }

    #[test]
    fn generation_is_bitwise_deterministic() {
        for info in list() {
            let size = *small_sizes(info).end();
            let (a, b) = (generate_size(info.name, size).unwrap(), generate_size(info.name, size).unwrap());
            let bits = |m: &Mesh| m.positions.iter().map(|p| p.to_array().map(f32::to_bits)).collect::<Vec<_>>();
            assert_eq!(bits(&a), bits(&b), "{}", info.name);
            assert_eq!(a.triangles, b.triangles, "{}", info.name);
        }
    }

    #[test]
    fn closed_solids_have_every_edge_shared_by_two_opposite_triangles() {
        // Watertight and consistently wound: each directed edge appears once, and so does its reverse.
        for (name, size) in [("tetra", 2), ("sphereflake", 1), ("gears", 2)] {
            let mesh = generate_size(name, size).unwrap();
            let mut edges: Vec<(u32, u32)> =
                mesh.triangles.iter().flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])]).collect();
            edges.sort_unstable();
            assert!(edges.windows(2).all(|w| w[0] != w[1]), "{name}: repeated directed edge");
            assert!(edges.iter().all(|&(a, b)| edges.binary_search(&(b, a)).is_ok()), "{name}: open edge");
        }
    }

    #[test]
    fn triangles_face_outward_from_the_solid() {
        // Divergence theorem: a closed, outward-wound surface encloses positive volume.
        for (name, size) in [("tetra", 1), ("sphereflake", 1), ("gears", 1)] {
            let mesh = generate_size(name, size).unwrap();
            let p = |i: u32| mesh.positions[i as usize].as_dvec3();
            let vol: f64 = mesh.triangles.iter().map(|t| p(t[0]).dot(p(t[1]).cross(p(t[2]))) / 6.0).sum();
            assert!(vol > 0.0, "{name}: volume {vol}");
        }
        let mesh = generate_size("mountain", 3).unwrap();
        for t in &mesh.triangles {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
            assert!((b - a).cross(c - a).y > 0.0, "mountain triangles face up");
        }
    }

    #[test]
    fn absent_size_means_default_size() {
        for b in list() {
            assert_eq!(parse_size(b, None).unwrap(), b.default_size, "{}", b.name);
            assert_eq!(parse_size(b, Some("3")).unwrap(), 3, "{}", b.name);
        }
    }

    #[test]
    fn bad_sizes_are_rejected_naming_the_valid_range() {
        for text in ["", "x", "-1", "2.5", "99999999999", "12"] {
            match generate("tetra", Some(text)) {
                Err(SceneError::BadBuiltinSize { name, size, msg }) => {
                    assert_eq!((name.as_str(), size.as_str()), ("tetra", text));
                    assert!(msg.contains("from 0 to 11"), "{msg}");
                }
                other => panic!("tetra:{text:?} gave {other:?}"),
            }
        }
        assert!(matches!(generate_size("city", 0), Err(SceneError::BadBuiltinSize { .. })));
        assert_eq!(triangle_count("tetra", 12), None);
    }

    #[test]
    fn unknown_names_are_rejected() {
        assert!(matches!(generate("teapot", None), Err(SceneError::UnknownBuiltin { name }) if name == "teapot"));
        assert_eq!(triangle_count("teapot", 1), None);
    }

    #[test]
    fn sizes_span_small_to_large_scenes_and_stay_under_the_cap() {
        let mut defaults = Vec::new();
        for b in list() {
            assert!(b.min_size <= b.default_size && b.default_size <= b.max_size, "{}", b.name);
            assert!(triangle_count(b.name, b.max_size).unwrap() <= 50_000_000, "{} max too large", b.name);
            // Cities contain the next smaller city, so checking the cheap sizes suffices.
            let top = b.max_size.min(b.min_size + 40);
            let counts: Vec<u64> = (b.min_size..=top).map(|s| triangle_count(b.name, s).unwrap()).collect();
            assert!(counts.windows(2).all(|w| w[0] < w[1]), "{}: counts grow with size: {counts:?}", b.name);
            defaults.push(triangle_count(b.name, b.default_size).unwrap());
        }
        assert!(list().iter().all(|b| triangle_count(b.name, b.min_size).unwrap() <= 50_000));
        assert!(defaults.iter().any(|&c| c >= 5_000_000), "{defaults:?}");
    }

    #[test]
    fn sphereflake_level_three_has_about_half_a_million_triangles() {
        let n = triangle_count("sphereflake", 3).unwrap();
        assert!((400_000..=600_000).contains(&n), "{n}");
        assert_eq!(triangle_count("sphereflake", 1), Some(10 * SPHERE_TRIS as u64));
    }
}
