//! Gradient noise: Perlin's improved noise (2002) with a seeded permutation, one octave at a
//! time ([`Perlin::noise`], the reference) or up to eight octaves of one fractal at once
//! ([`Perlin::octaves`]).
//!
//! The octave kernel puts one octave in each lane of an AVX2 register and reads the
//! permutation with gathers; it computes every lane with the same operations in the same
//! order as the reference (no fused multiply-add), so its values are the reference's, bit for
//! bit (a test checks that on random points for every octave count). Two changes make it
//! cheap: each gather fetches a pair of neighbouring permutation entries (`perm[i]` and
//! `perm[i + 1]`, packed in one word), so the 14 table reads an octave needs take 7 gathers,
//! and the gradient is chosen from the hash by bit operations (Perlin's reference `grad`)
//! instead of a table. Measured by `nulltrack bench graph` (one thread; docs/measurements.md).
//! Machines without AVX2, and fractals of one or two octaves (where a half-empty register
//! costs more than it saves), use the reference.

use crate::rng::Rng;
use glam::Vec3;

/// The most octaves [`Perlin::octaves`] evaluates in one call.
pub const LANES: usize = 8;

/// Improved Perlin noise with a permutation shuffled from a seed.
#[derive(Clone, Debug)]
pub struct Perlin {
    perm: [u8; 512],
    /// `perm[i] | perm[i + 1] << 8`: the kernel's gather table.
    pairs: [i32; 512],
    /// Whether this machine runs the AVX2 kernel.
    simd: bool,
}

/// The lattice positions of up to [`LANES`] octaves: octave `o` of a point `p` is evaluated
/// at `p * freq[o] + shift[o]`.
#[derive(Clone, Debug)]
pub struct Octaves {
    pub len: usize,
    pub freq: [f32; LANES],
    pub shift: [[f32; LANES]; 3],
}

impl Octaves {
    fn at(&self, p: Vec3, o: usize) -> Vec3 {
        p * self.freq[o] + Vec3::new(self.shift[0][o], self.shift[1][o], self.shift[2][o])
    }
}

fn fade(t: f32) -> f32 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

/// Perlin's 12 cube-edge gradients, padded to 16 (as in his reference `grad`), as a table so
/// that the hash selects a gradient without branches.
const GRADIENTS: [[f32; 3]; 16] = [
    [1.0, 1.0, 0.0],
    [-1.0, 1.0, 0.0],
    [1.0, -1.0, 0.0],
    [-1.0, -1.0, 0.0],
    [1.0, 0.0, 1.0],
    [-1.0, 0.0, 1.0],
    [1.0, 0.0, -1.0],
    [-1.0, 0.0, -1.0],
    [0.0, 1.0, 1.0],
    [0.0, -1.0, 1.0],
    [0.0, 1.0, -1.0],
    [0.0, -1.0, -1.0],
    [1.0, 1.0, 0.0],
    [0.0, -1.0, 1.0],
    [-1.0, 1.0, 0.0],
    [0.0, -1.0, -1.0],
];

fn grad(hash: u8, x: f32, y: f32, z: f32) -> f32 {
    let g = GRADIENTS[(hash & 15) as usize];
    g[0] * x + g[1] * y + g[2] * z
}

/// floor as an integer, by truncation: baseline x86-64 has no floor instruction, and
/// `f32::floor` is a library call.
fn floor(x: f32) -> i64 {
    let t = x as i64;
    t - (x < t as f32) as i64
}

/// Lattice coordinates are clamped to this magnitude (inside 32-bit integers, where the
/// kernel converts them; f32 spacing is already 64 there, so nothing resolvable is lost).
const REACH: f32 = (1u32 << 30) as f32;

fn lerp(t: f32, a: f32, b: f32) -> f32 {
    a + t * (b - a)
}

impl Perlin {
    pub fn new(seed: u64) -> Self {
        let mut p: [u8; 256] = std::array::from_fn(|i| i as u8);
        let mut rng = Rng::new(seed, 0x6e6f697365);
        for i in (1..256).rev() {
            let j = (rng.next_u32() as usize) % (i + 1);
            p.swap(i, j);
        }
        Perlin {
            perm: std::array::from_fn(|i| p[i & 255]),
            pairs: std::array::from_fn(|i| p[i & 255] as i32 | (p[(i + 1) & 255] as i32) << 8),
            simd: kernel::available(),
        }
    }

    /// Noise in [-1, 1], zero at integer lattice points.
    pub fn noise(&self, p: Vec3) -> f32 {
        let p = p.clamp(Vec3::splat(-REACH), Vec3::splat(REACH));
        let (fx, fy, fz) = (floor(p.x), floor(p.y), floor(p.z));
        let (x, y, z) = (p.x - fx as f32, p.y - fy as f32, p.z - fz as f32);
        // Lattice coordinates wrap with period 256, like the permutation.
        let (xi, yi, zi) = (
            (fx & 255) as usize,
            (fy & 255) as usize,
            (fz & 255) as usize,
        );
        let (u, v, w) = (fade(x), fade(y), fade(z));
        let pm = &self.perm;
        let a = pm[xi] as usize + yi;
        let (aa, ab) = (pm[a] as usize + zi, pm[a + 1] as usize + zi);
        let b = pm[xi + 1] as usize + yi;
        let (ba, bb) = (pm[b] as usize + zi, pm[b + 1] as usize + zi);
        let n = lerp(
            w,
            lerp(
                v,
                lerp(u, grad(pm[aa], x, y, z), grad(pm[ba], x - 1.0, y, z)),
                lerp(
                    u,
                    grad(pm[ab], x, y - 1.0, z),
                    grad(pm[bb], x - 1.0, y - 1.0, z),
                ),
            ),
            lerp(
                v,
                lerp(
                    u,
                    grad(pm[aa + 1], x, y, z - 1.0),
                    grad(pm[ba + 1], x - 1.0, y, z - 1.0),
                ),
                lerp(
                    u,
                    grad(pm[ab + 1], x, y - 1.0, z - 1.0),
                    grad(pm[bb + 1], x - 1.0, y - 1.0, z - 1.0),
                ),
            ),
        );
        n.clamp(-1.0, 1.0)
    }

    /// The noise of each octave in `oct` at `p` (lanes past `oct.len` are unspecified): the
    /// AVX2 kernel where it runs and pays, else [`Perlin::octaves_reference`]. Equal to it.
    #[inline]
    pub fn octaves(&self, p: Vec3, oct: &Octaves) -> [f32; LANES] {
        if self.simd && oct.len >= 3 {
            kernel::octaves(&self.pairs, p, oct)
        } else {
            self.octaves_reference(p, oct)
        }
    }

    /// [`Perlin::noise`] for each octave in turn: the reference (tests and `bench graph`).
    pub fn octaves_reference(&self, p: Vec3, oct: &Octaves) -> [f32; LANES] {
        let mut n = [0.0; LANES];
        for (o, v) in n.iter_mut().enumerate().take(oct.len) {
            *v = self.noise(oct.at(p, o));
        }
        n
    }
}

#[cfg(target_arch = "x86_64")]
mod kernel {
    //! The AVX2 octave kernel. All of nulltrack's SIMD `unsafe` is here, for two reasons:
    //! a `#[target_feature]` function may only be called where the feature is known to be
    //! present (`available()` checks it once per noise, and `octaves` is only called when it
    //! said yes), and gathers read through a raw pointer (every index is masked to 0..=255
    //! and offset by at most 255, so it stays inside the 512-entry table).
    use super::{LANES, Octaves, REACH};
    use glam::Vec3;
    use std::arch::x86_64::*;

    pub fn available() -> bool {
        std::arch::is_x86_feature_detected!("avx2")
    }

    pub fn octaves(pairs: &[i32; 512], p: Vec3, oct: &Octaves) -> [f32; LANES] {
        // SAFETY: only called when `available()` found AVX2 (see `Perlin::octaves`).
        unsafe { octaves_avx2(pairs, p, oct) }
    }

    #[target_feature(enable = "avx2")]
    fn fade(t: __m256) -> __m256 {
        let t3 = _mm256_mul_ps(_mm256_mul_ps(t, t), t);
        let six = _mm256_mul_ps(t, _mm256_set1_ps(6.0));
        let inner = _mm256_mul_ps(t, _mm256_sub_ps(six, _mm256_set1_ps(15.0)));
        _mm256_mul_ps(t3, _mm256_add_ps(inner, _mm256_set1_ps(10.0)))
    }

    #[target_feature(enable = "avx2")]
    fn lerp(t: __m256, a: __m256, b: __m256) -> __m256 {
        _mm256_add_ps(a, _mm256_mul_ps(t, _mm256_sub_ps(b, a)))
    }

    /// The integer floor and the fraction, as the reference's `floor` (by truncation).
    #[target_feature(enable = "avx2")]
    fn floor(x: __m256) -> (__m256i, __m256) {
        let t = _mm256_cvttps_epi32(x);
        let below = _mm256_castps_si256(_mm256_cmp_ps(x, _mm256_cvtepi32_ps(t), _CMP_LT_OQ));
        let f = _mm256_add_epi32(t, below);
        (f, _mm256_sub_ps(x, _mm256_cvtepi32_ps(f)))
    }

    /// The reference's gradient table by Perlin's bit rules: `u` is x for hashes below 8,
    /// else y; `v` is y below 4, x for 12 and 14, else z; bits 0 and 1 flip their signs.
    #[target_feature(enable = "avx2")]
    fn grad(h: __m256i, x: __m256, y: __m256, z: __m256) -> __m256 {
        let h = _mm256_and_si256(h, _mm256_set1_epi32(15));
        let below = |k| _mm256_castsi256_ps(_mm256_cmpgt_epi32(_mm256_set1_epi32(k), h));
        let is = |k| _mm256_cmpeq_epi32(h, _mm256_set1_epi32(k));
        let x_for_v = _mm256_castsi256_ps(_mm256_or_si256(is(12), is(14)));
        let u = _mm256_blendv_ps(y, x, below(8));
        let v = _mm256_blendv_ps(_mm256_blendv_ps(z, x, x_for_v), y, below(4));
        let flip_u = _mm256_castsi256_ps(_mm256_slli_epi32(h, 31));
        let flip_v = _mm256_castsi256_ps(_mm256_slli_epi32(_mm256_srli_epi32(h, 1), 31));
        _mm256_add_ps(_mm256_xor_ps(u, flip_u), _mm256_xor_ps(v, flip_v))
    }

    #[target_feature(enable = "avx2")]
    fn octaves_avx2(pairs: &[i32; 512], p: Vec3, oct: &Octaves) -> [f32; LANES] {
        let freq = f32x8(&oct.freq);
        let at = |c: f32, s: &[f32; LANES]| {
            let x = _mm256_add_ps(_mm256_mul_ps(_mm256_set1_ps(c), freq), f32x8(s));
            _mm256_min_ps(
                _mm256_max_ps(x, _mm256_set1_ps(-REACH)),
                _mm256_set1_ps(REACH),
            )
        };
        let (fx, x) = floor(at(p.x, &oct.shift[0]));
        let (fy, y) = floor(at(p.y, &oct.shift[1]));
        let (fz, z) = floor(at(p.z, &oct.shift[2]));
        let byte = _mm256_set1_epi32(255);
        let (xi, yi, zi) = (
            _mm256_and_si256(fx, byte),
            _mm256_and_si256(fy, byte),
            _mm256_and_si256(fz, byte),
        );
        let (u, v, w) = (fade(x), fade(y), fade(z));
        // SAFETY: every index is a byte (0..=255) plus at most a byte: inside the table.
        let pair = |i: __m256i| unsafe { _mm256_i32gather_epi32::<4>(pairs.as_ptr(), i) };
        let first = |w: __m256i| _mm256_and_si256(w, byte);
        let second = |w: __m256i| _mm256_srli_epi32(w, 8);
        let wx = pair(xi);
        let (wa, wb) = (
            pair(_mm256_add_epi32(first(wx), yi)),
            pair(_mm256_add_epi32(second(wx), yi)),
        );
        let (aa, ab) = (
            pair(_mm256_add_epi32(first(wa), zi)),
            pair(_mm256_add_epi32(second(wa), zi)),
        );
        let (ba, bb) = (
            pair(_mm256_add_epi32(first(wb), zi)),
            pair(_mm256_add_epi32(second(wb), zi)),
        );
        let one = _mm256_set1_ps(1.0);
        let (x1, y1, z1) = (
            _mm256_sub_ps(x, one),
            _mm256_sub_ps(y, one),
            _mm256_sub_ps(z, one),
        );
        // `grad` reads the low 4 bits: a pair's first entry, or its second once shifted.
        let n = lerp(
            w,
            lerp(
                v,
                lerp(u, grad(aa, x, y, z), grad(ba, x1, y, z)),
                lerp(u, grad(ab, x, y1, z), grad(bb, x1, y1, z)),
            ),
            lerp(
                v,
                lerp(u, grad(second(aa), x, y, z1), grad(second(ba), x1, y, z1)),
                lerp(u, grad(second(ab), x, y1, z1), grad(second(bb), x1, y1, z1)),
            ),
        );
        let n = _mm256_max_ps(_mm256_min_ps(n, one), _mm256_set1_ps(-1.0));
        let mut out = [0.0; LANES];
        // SAFETY: `out` holds 8 floats.
        unsafe { _mm256_storeu_ps(out.as_mut_ptr(), n) };
        out
    }

    #[target_feature(enable = "avx2")]
    fn f32x8(v: &[f32; LANES]) -> __m256 {
        // SAFETY: `v` holds 8 floats.
        unsafe { _mm256_loadu_ps(v.as_ptr()) }
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod kernel {
    use super::{LANES, Octaves};
    use glam::Vec3;

    pub fn available() -> bool {
        false
    }

    pub fn octaves(_: &[i32; 512], _: Vec3, _: &Octaves) -> [f32; LANES] {
        unreachable!("no octave kernel on this architecture")
    }
}
