//! Wide watertight tests over a leaf's triangles in strided SoA form: 4 lanes (SSE through glam, the
//! portable path), 8 lanes (AVX2) and 16 lanes (AVX-512), each lane bit-identical to the scalar
//! [`WatertightRay::intersect_axis`].
//!
//! A *lane block* holds `stride` triangles (a multiple of 4, padded with NaN, which never hits), with
//! coordinate `axis` of corner `corner` of lane `i` at `block[(3 * corner + axis) * stride + i]`. So a
//! leaf's triangles are one run of memory, and any width reads them with nine plain loads.
//!
//! Bit-identity: every kernel performs the scalar test's IEEE single-precision operations in the same
//! order (multiplies and subtractions stay separate; Rust never contracts them into FMAs, and these
//! kernels use no FMA intrinsics), the same IEEE division for `1 / det`, and the scalar test's own
//! `geometry::edge_uvw` for the double-precision fallback.

use glam::{Vec3, Vec4};

use super::{WatertightRay, edge_uvw};

/// Appends the lane block of `tris` to `out`: `tris.len()` rounded up to a multiple of 4 lanes, NaN
/// in the padding. Returns the block's stride (lane count).
pub fn push_lane_block(tris: &[[Vec3; 3]], out: &mut Vec<f32>) -> usize {
    let stride = tris.len().div_ceil(4) * 4;
    let base = out.len();
    out.resize(base + 9 * stride, f32::NAN);
    for (lane, t) in tris.iter().enumerate() {
        for (corner, p) in t.iter().enumerate() {
            for axis in 0..3 {
                out[base + (3 * corner + axis) * stride + lane] = p[axis];
            }
        }
    }
    stride
}

/// Hits of a `W`-lane test: bit `i` of `mask` set when lane `i` hits, with its `t` and barycentrics.
#[derive(Clone, Copy, Debug)]
pub struct WideHits<const W: usize> {
    pub mask: u32,
    pub t: [f32; W],
    pub u: [f32; W],
    pub v: [f32; W],
}

impl WatertightRay {
    /// The 4-wide test (SSE through glam) on lanes `j..j + 4` of a lane block of `stride` lanes.
    #[inline(always)]
    pub fn intersect_block4<const KZ: usize>(
        &self,
        block: &[f32],
        stride: usize,
        j: usize,
        t_min: f32,
        t_max: f32,
    ) -> WideHits<4> {
        let mut v = [[Vec4::ZERO; 3]; 3];
        for (corner, row) in v.iter_mut().enumerate() {
            for (axis, x) in row.iter_mut().enumerate() {
                let o = (3 * corner + axis) * stride + j;
                *x = Vec4::from_slice(&block[o..o + 4]);
            }
        }
        let h = self.intersect4_lanes::<KZ>(&v, t_min, t_max);
        WideHits { mask: h.mask, t: h.t.to_array(), u: h.u.to_array(), v: h.v.to_array() }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    use super::{WatertightRay, WideHits, edge_uvw};

    impl WatertightRay {
        /// The 8-wide AVX2 test on lanes `j..j + 8` of a lane block of `stride` lanes. Lane for lane
        /// the operations of [`WatertightRay::intersect_axis`], in the same order.
        ///
        /// Panics unless `j + 8 <= stride` and the block holds `9 * stride` values.
        ///
        /// # Safety
        /// The CPU must support AVX2. Call it only from a `#[target_feature(enable = "avx2")]`
        /// function (it is `#[inline(always)]` without features of its own so that it inlines there;
        /// LLVM will not inline a `#[target_feature]` function this large on its own).
        #[inline(always)]
        pub unsafe fn intersect_block8<const KZ: usize>(
            &self,
            block: &[f32],
            stride: usize,
            j: usize,
            t_min: f32,
            t_max: f32,
        ) -> WideHits<8> {
            // SAFETY: the caller guarantees the CPU feature (see # Safety); each memory access
            // below states why it stays in bounds.
            unsafe {
                debug_assert_eq!(KZ, self.kz);
                assert!(j + 8 <= stride && block.len() >= 9 * stride);
                let (kx, ky, kz) = ((KZ + 1) % 3, (KZ + 2) % 3, KZ);
                let ld = |corner: usize, axis: usize| {
                    let o = (3 * corner + axis) * stride + j;
                    // SAFETY: o + 8 <= (3 * corner + axis) * stride + stride <= 9 * stride <= block.len()
                    // by the assertion above (corner, axis < 3), so the 8 floats read are inside `block`;
                    // the load is unaligned, so any address is fine.
                    _mm256_loadu_ps(block.as_ptr().add(o))
                };
                let (ox, oy, oz) =
                    (_mm256_set1_ps(self.origin[kx]), _mm256_set1_ps(self.origin[ky]), _mm256_set1_ps(self.origin[kz]));
                let (sx, sy, sz) = (_mm256_set1_ps(self.sx), _mm256_set1_ps(self.sy), _mm256_set1_ps(self.sz));
                let (sub, mul) = (_mm256_sub_ps, _mm256_mul_ps);
                let (a_x, a_y, a_z) = (sub(ld(0, kx), ox), sub(ld(0, ky), oy), sub(ld(0, kz), oz));
                let (b_x, b_y, b_z) = (sub(ld(1, kx), ox), sub(ld(1, ky), oy), sub(ld(1, kz), oz));
                let (c_x, c_y, c_z) = (sub(ld(2, kx), ox), sub(ld(2, ky), oy), sub(ld(2, kz), oz));
                let ax = sub(a_x, mul(sx, a_z));
                let ay = sub(a_y, mul(sy, a_z));
                let bx = sub(b_x, mul(sx, b_z));
                let by = sub(b_y, mul(sy, b_z));
                let cx = sub(c_x, mul(sx, c_z));
                let cy = sub(c_y, mul(sy, c_z));
                let mut u = sub(mul(cx, by), mul(cy, bx));
                let mut v = sub(mul(ax, cy), mul(ay, cx));
                let mut w = sub(mul(bx, ay), mul(by, ax));
                let zero = _mm256_setzero_ps();
                let eq0 = |x| _mm256_cmp_ps::<_CMP_EQ_OQ>(x, zero);
                let on_edge = _mm256_movemask_ps(_mm256_or_ps(_mm256_or_ps(eq0(u), eq0(v)), eq0(w))) as u32;
                if on_edge != 0 {
                    let arr = |x: __m256| {
                        let mut a = [0f32; 8];
                        // SAFETY: `a` holds exactly the 8 floats stored.
                        _mm256_storeu_ps(a.as_mut_ptr(), x);
                        a
                    };
                    let (axa, aya, bxa, bya, cxa, cya) = (arr(ax), arr(ay), arr(bx), arr(by), arr(cx), arr(cy));
                    let (mut ua, mut va, mut wa) = (arr(u), arr(v), arr(w));
                    let mut m = on_edge;
                    while m != 0 {
                        let l = m.trailing_zeros() as usize;
                        m &= m - 1;
                        (ua[l], va[l], wa[l]) = edge_uvw(axa[l], aya[l], bxa[l], bya[l], cxa[l], cya[l]);
                    }
                    // SAFETY: each array holds the 8 floats loaded.
                    (u, v, w) =
                        (_mm256_loadu_ps(ua.as_ptr()), _mm256_loadu_ps(va.as_ptr()), _mm256_loadu_ps(wa.as_ptr()));
                }
                let lt0 = |x| _mm256_cmp_ps::<_CMP_LT_OQ>(x, zero);
                let gt0 = |x| _mm256_cmp_ps::<_CMP_GT_OQ>(x, zero);
                let neg = _mm256_or_ps(_mm256_or_ps(lt0(u), lt0(v)), lt0(w));
                let pos = _mm256_or_ps(_mm256_or_ps(gt0(u), gt0(v)), gt0(w));
                let add = _mm256_add_ps;
                let det = add(add(u, v), w);
                let t_scaled = add(add(mul(u, mul(sz, a_z)), mul(v, mul(sz, b_z))), mul(w, mul(sz, c_z)));
                let inv_det = _mm256_div_ps(_mm256_set1_ps(1.0), det);
                let t = mul(t_scaled, inv_det);
                let ok = _mm256_andnot_ps(
                    _mm256_and_ps(neg, pos),
                    _mm256_and_ps(
                        _mm256_cmp_ps::<_CMP_NEQ_UQ>(det, zero),
                        _mm256_and_ps(
                            _mm256_cmp_ps::<_CMP_GE_OQ>(t, _mm256_set1_ps(t_min)),
                            _mm256_cmp_ps::<_CMP_LE_OQ>(t, _mm256_set1_ps(t_max)),
                        ),
                    ),
                );
                let mask = _mm256_movemask_ps(ok) as u32;
                let mut out = WideHits { mask, t: [0.0; 8], u: [0.0; 8], v: [0.0; 8] };
                // SAFETY: each destination array holds exactly the 8 floats stored.
                {
                    _mm256_storeu_ps(out.t.as_mut_ptr(), t);
                    _mm256_storeu_ps(out.u.as_mut_ptr(), mul(v, inv_det));
                    _mm256_storeu_ps(out.v.as_mut_ptr(), mul(w, inv_det));
                }
                out
            }
        }

        /// The 16-wide AVX-512 test on lanes `j..min(j + 16, stride)` of a lane block of `stride`
        /// lanes; lanes past `stride` are neither read nor reported. Lane for lane the operations of
        /// [`WatertightRay::intersect_axis`], in the same order.
        ///
        /// Panics unless `j < stride` and the block holds `9 * stride` values.
        ///
        /// # Safety
        /// The CPU must support AVX-512F; call it only from a `#[target_feature(enable = "avx512f")]`
        /// function, as for [`WatertightRay::intersect_block8`].
        #[inline(always)]
        pub unsafe fn intersect_block16<const KZ: usize>(
            &self,
            block: &[f32],
            stride: usize,
            j: usize,
            t_min: f32,
            t_max: f32,
        ) -> WideHits<16> {
            // SAFETY: the caller guarantees the CPU feature (see # Safety); each memory access
            // below states why it stays in bounds.
            unsafe {
                debug_assert_eq!(KZ, self.kz);
                assert!(j < stride && block.len() >= 9 * stride);
                let n = (stride - j).min(16);
                let live: __mmask16 = ((1u32 << n) - 1) as __mmask16;
                let (kx, ky, kz) = ((KZ + 1) % 3, (KZ + 2) % 3, KZ);
                let ld = |corner: usize, axis: usize| {
                    let o = (3 * corner + axis) * stride + j;
                    // SAFETY: only the `n` lanes in `live` are read (masked-off lanes are not accessed and
                    // raise no faults), at o..o + n with o + n <= (3 * corner + axis) * stride + stride
                    // <= 9 * stride <= block.len() by the assertion above; the load is unaligned.
                    _mm512_maskz_loadu_ps(live, block.as_ptr().add(o))
                };
                let (ox, oy, oz) =
                    (_mm512_set1_ps(self.origin[kx]), _mm512_set1_ps(self.origin[ky]), _mm512_set1_ps(self.origin[kz]));
                let (sx, sy, sz) = (_mm512_set1_ps(self.sx), _mm512_set1_ps(self.sy), _mm512_set1_ps(self.sz));
                let (sub, mul) = (_mm512_sub_ps, _mm512_mul_ps);
                let (a_x, a_y, a_z) = (sub(ld(0, kx), ox), sub(ld(0, ky), oy), sub(ld(0, kz), oz));
                let (b_x, b_y, b_z) = (sub(ld(1, kx), ox), sub(ld(1, ky), oy), sub(ld(1, kz), oz));
                let (c_x, c_y, c_z) = (sub(ld(2, kx), ox), sub(ld(2, ky), oy), sub(ld(2, kz), oz));
                let ax = sub(a_x, mul(sx, a_z));
                let ay = sub(a_y, mul(sy, a_z));
                let bx = sub(b_x, mul(sx, b_z));
                let by = sub(b_y, mul(sy, b_z));
                let cx = sub(c_x, mul(sx, c_z));
                let cy = sub(c_y, mul(sy, c_z));
                let mut u = sub(mul(cx, by), mul(cy, bx));
                let mut v = sub(mul(ax, cy), mul(ay, cx));
                let mut w = sub(mul(bx, ay), mul(by, ax));
                let zero = _mm512_setzero_ps();
                let eq0 = |x| _mm512_mask_cmp_ps_mask::<_CMP_EQ_OQ>(live, x, zero);
                let on_edge = (eq0(u) | eq0(v) | eq0(w)) as u32;
                if on_edge != 0 {
                    let arr = |x: __m512| {
                        let mut a = [0f32; 16];
                        // SAFETY: `a` holds exactly the 16 floats stored.
                        _mm512_storeu_ps(a.as_mut_ptr(), x);
                        a
                    };
                    let (axa, aya, bxa, bya, cxa, cya) = (arr(ax), arr(ay), arr(bx), arr(by), arr(cx), arr(cy));
                    let (mut ua, mut va, mut wa) = (arr(u), arr(v), arr(w));
                    let mut m = on_edge;
                    while m != 0 {
                        let l = m.trailing_zeros() as usize;
                        m &= m - 1;
                        (ua[l], va[l], wa[l]) = edge_uvw(axa[l], aya[l], bxa[l], bya[l], cxa[l], cya[l]);
                    }
                    // SAFETY: each array holds the 16 floats loaded.
                    (u, v, w) =
                        (_mm512_loadu_ps(ua.as_ptr()), _mm512_loadu_ps(va.as_ptr()), _mm512_loadu_ps(wa.as_ptr()));
                }
                let lt0 = |x| _mm512_cmp_ps_mask::<_CMP_LT_OQ>(x, zero);
                let gt0 = |x| _mm512_cmp_ps_mask::<_CMP_GT_OQ>(x, zero);
                let neg = lt0(u) | lt0(v) | lt0(w);
                let pos = gt0(u) | gt0(v) | gt0(w);
                let add = _mm512_add_ps;
                let det = add(add(u, v), w);
                let t_scaled = add(add(mul(u, mul(sz, a_z)), mul(v, mul(sz, b_z))), mul(w, mul(sz, c_z)));
                let inv_det = _mm512_div_ps(_mm512_set1_ps(1.0), det);
                let t = mul(t_scaled, inv_det);
                let ok = live
                    & !(neg & pos)
                    & _mm512_cmp_ps_mask::<_CMP_NEQ_UQ>(det, zero)
                    & _mm512_cmp_ps_mask::<_CMP_GE_OQ>(t, _mm512_set1_ps(t_min))
                    & _mm512_cmp_ps_mask::<_CMP_LE_OQ>(t, _mm512_set1_ps(t_max));
                let mut out = WideHits { mask: ok as u32, t: [0.0; 16], u: [0.0; 16], v: [0.0; 16] };
                // SAFETY: each destination array holds exactly the 16 floats stored.
                {
                    _mm512_storeu_ps(out.t.as_mut_ptr(), t);
                    _mm512_storeu_ps(out.u.as_mut_ptr(), mul(v, inv_det));
                    _mm512_storeu_ps(out.v.as_mut_ptr(), mul(w, inv_det));
                }
                out
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Ray;

    type Lane = Option<(u32, u32, u32)>;

    /// Every lane's answer, by the scalar test.
    fn scalar(wt: &WatertightRay, tris: &[[Vec3; 3]], t_min: f32, t_max: f32) -> Vec<Lane> {
        tris.iter()
            .map(|t| {
                wt.intersect(t[0], t[1], t[2], t_min, t_max).map(|(t, u, v)| (t.to_bits(), u.to_bits(), v.to_bits()))
            })
            .collect()
    }

    /// Unpacks the first `n` lanes of a wide result.
    fn lanes<const W: usize>(h: &WideHits<W>, n: usize) -> Vec<Lane> {
        (0..n)
            .map(|l| (h.mask & (1 << l) != 0).then(|| (h.t[l].to_bits(), h.u[l].to_bits(), h.v[l].to_bits())))
            .collect()
    }

    /// Each width's answers for the whole block, lane by lane.
    fn widths<const KZ: usize>(
        wt: &WatertightRay,
        block: &[f32],
        stride: usize,
        t_min: f32,
        t_max: f32,
    ) -> Vec<Vec<Lane>> {
        let mut out = Vec::new();
        let w4: Vec<Lane> = (0..stride)
            .step_by(4)
            .flat_map(|j| lanes(&wt.intersect_block4::<KZ>(block, stride, j, t_min, t_max), 4))
            .collect();
        out.push(w4);
        #[cfg(target_arch = "x86_64")]
        {
            if is_x86_feature_detected!("avx2") && stride.is_multiple_of(8) {
                // SAFETY: AVX2 was detected just above.
                let w8 =
                    (0..stride).step_by(8).flat_map(|j| lanes(&unsafe { avx2(wt, block, stride, j, t_min, t_max) }, 8));
                out.push(w8.collect());
            }
            if is_x86_feature_detected!("avx512f") {
                // SAFETY: AVX-512F was detected just above.
                let w16 = (0..stride)
                    .step_by(16)
                    .flat_map(|j| lanes(&unsafe { avx512(wt, block, stride, j, t_min, t_max) }, (stride - j).min(16)));
                out.push(w16.collect());
            }
        }
        out
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn avx2(wt: &WatertightRay, block: &[f32], stride: usize, j: usize, t_min: f32, t_max: f32) -> WideHits<8> {
        // SAFETY: this function is compiled with AVX2 and only called after detecting it.
        unsafe {
            match wt.kz {
                0 => wt.intersect_block8::<0>(block, stride, j, t_min, t_max),
                1 => wt.intersect_block8::<1>(block, stride, j, t_min, t_max),
                _ => wt.intersect_block8::<2>(block, stride, j, t_min, t_max),
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    fn avx512(wt: &WatertightRay, block: &[f32], stride: usize, j: usize, t_min: f32, t_max: f32) -> WideHits<16> {
        // SAFETY: this function is compiled with AVX-512F and only called after detecting it.
        unsafe {
            match wt.kz {
                0 => wt.intersect_block16::<0>(block, stride, j, t_min, t_max),
                1 => wt.intersect_block16::<1>(block, stride, j, t_min, t_max),
                _ => wt.intersect_block16::<2>(block, stride, j, t_min, t_max),
            }
        }
    }

    #[test]
    fn every_width_is_bit_identical_to_the_scalar_test_lane_by_lane() {
        // Grid coordinates make shared edges, vertices hit exactly and the double-precision fallback;
        // block sizes 1..40 give partial 8- and 16-lane chunks and padding lanes.
        let mut seed = 987654321u64;
        let mut next = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 33) % 9) as f32 * 0.5 - 2.0
        };
        let mut edge_hits = 0;
        for round in 0..3000 {
            let n = 1 + round % 40;
            let mut v = || Vec3::new(next(), next(), next());
            let tris: Vec<[Vec3; 3]> = (0..n).map(|_| [v(), v(), v()]).collect();
            let o = v() * 2.0;
            let target = if round % 3 == 0 { (tris[0][0] + tris[0][1]) * 0.5 } else { tris[0][round % 3] };
            let ray = Ray::new(o, target - o + Vec3::new(0.0, 0.125 * next() * (round % 2) as f32, 0.0));
            if ray.dir == Vec3::ZERO {
                continue;
            }
            let (t_min, t_max) = if round % 4 == 0 { (0.5, 1.0) } else { (0.0, f32::INFINITY) };
            let wt = WatertightRay::new(&ray);
            let mut block = Vec::new();
            let stride = push_lane_block(&tris, &mut block);
            // Also a stride padded to a multiple of 8, so the 8-wide test covers every block.
            let mut block8 = Vec::new();
            let mut padded = tris.clone();
            padded.resize(n.div_ceil(8) * 8, [Vec3::NAN; 3]);
            let stride8 = push_lane_block(&padded, &mut block8);
            let want = scalar(&wt, &tris, t_min, t_max);
            edge_hits += want.iter().filter(|l| l.is_some()).count();
            for (stride, block) in [(stride, &block), (stride8, &block8)] {
                let all = match wt.kz {
                    0 => widths::<0>(&wt, block, stride, t_min, t_max),
                    1 => widths::<1>(&wt, block, stride, t_min, t_max),
                    _ => widths::<2>(&wt, block, stride, t_min, t_max),
                };
                for got in all {
                    assert_eq!(&got[..n], &want[..], "round {round}");
                    assert!(got[n..].iter().all(|l| l.is_none()), "padding lanes never hit");
                }
            }
        }
        assert!(edge_hits > 1000, "the rays hit often enough to test something ({edge_hits})");
    }
}
