use kdsample::kdtree::{BuildParams, KdTree, Triangles};
use kdsample::scene::Scene;
fn main() {
    let s = Scene::load(&std::env::args().nth(1).unwrap()).unwrap();
    let tris = s.triangle_soup();
    let tree = KdTree::build(&Triangles(&tris), &BuildParams::pbrt());
    let mut hist = vec![(0usize, 0usize); 70];
    let mut sizes = vec![0usize; 40];
    fn walk(t: &KdTree, i: usize, d: usize, h: &mut Vec<(usize, usize)>, sz: &mut Vec<usize>) {
        let n = t.nodes[i];
        if n.is_leaf() {
            h[d].0 += 1;
            h[d].1 += n.prim_count() as usize;
            sz[(n.prim_count() as usize).min(39)] += 1;
            return;
        }
        walk(t, i + 1, d + 1, h, sz);
        walk(t, n.above_child() as usize, d + 1, h, sz);
    }
    walk(&tree, 0, 0, &mut hist, &mut sizes);
    for (d, (l, p)) in hist.iter().enumerate() {
        if *l > 0 {
            println!("depth {d}: {l} leaves, {p} refs");
        }
    }
    println!("sizes {:?}", sizes);
}
