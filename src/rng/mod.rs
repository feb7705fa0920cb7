//! The random numbers of every random decision. A render's sample draws its first
//! [`SOBOL_DIMS`] numbers, in the order its path asks for them, from its point of a Sobol
//! sequence (`render.sampler = "sobol"`, the default) and the rest from PCG32 (O'Neill 2014).
//! Both are seeded by (seed, pixel, sample index), so a render is the same for any number of
//! threads, and a sample the same in whichever pass or farm part draws it (a learning
//! majorant still changes between passes: see `render`).
//!
//! The sequence is the pixel's samples' points of the first 32 dimensions of Sobol's sequence
//! (Joe and Kuo's direction numbers, from the `sobol_burley` crate), randomised per pixel by a
//! digital shift: each dimension XORed with a random word of its own. A shifted point is
//! uniform in the unit cube, so each sample's estimate is unbiased as with independent
//! numbers, while a pixel's samples stay as stratified as the sequence's nets are (each
//! dimension alone, and the first two together, perfectly). Indices past 1024 start a fresh
//! shift every 1024 samples (an independent replicate of the same net).
//!
//! Measured on the shipped assets (`scripts/peers.sh`, docs/bench/levers.md): Owen
//! scrambling instead of the shift gave the same error (`sobol_burley::sample_4d`, at 1.2x the render's time), and
//! Burley's padding (independent shuffled 2D sets of the sequence's first two dimensions,
//! whose pairs measured no worse than independent numbers) less of the gain on the cloud.
//! The price of the whole sequence: not every pair of its dimensions is a good 2D net
//! (tests/sampler.rs).
//!
//! One more dimension of the sequence is kept for a sample's time in the shutter
//! ([`Rng::shutter`]), outside the call order.
//!
//! Numbers are drawn in call order, as pbrt-v4's samplers hand out dimensions: a path's
//! pixel position, then its flights' exponentials and collisions' choices, its phase
//! samples, its roulette and its last escape's ratio tracking, as long as the sequence lasts.
//! A light's sample and its shadow ray, and a learning majorant's probes, draw from PCG
//! ([`Rng::independent`]), so that the path's own decisions, where the error is, keep more of
//! the sequence's dimensions, the same ones whatever the learner does.

#[cfg(test)]
mod tests;

use glam::Vec3;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::sync::OnceLock;

/// How a render's samples draw their numbers (`render.sampler`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Sampler {
    /// A sample's first 32 numbers ([`SOBOL_DIMS`]) from its point of a shifted Sobol
    /// sequence, the rest from PCG32.
    #[default]
    Sobol,
    /// Every number from PCG32 (the baseline).
    Independent,
}

/// The dimensions a sample draws from the Sobol sequence; beyond 32 the error no longer fell
/// on the shipped assets.
pub const SOBOL_DIMS: usize = 32;
/// The sample indices of the sequence's table; later indices start over with a new shift.
const TABLE: u32 = 1024;
/// One more dimension, outside the call order: a sample's time in the shutter
/// ([`Rng::shutter`]), so that drawing it leaves every other number as a still render's.
const SHUTTER_DIM: usize = SOBOL_DIMS;
static NO_POINT: [u32; SOBOL_DIMS + 1] = [0; SOBOL_DIMS + 1];

/// Sobol points 0..TABLE of the first SOBOL_DIMS + 1 dimensions, as 32-bit fractions.
fn sobol_table() -> &'static [[u32; SOBOL_DIMS + 1]] {
    static T: OnceLock<Vec<[u32; SOBOL_DIMS + 1]>> = OnceLock::new();
    T.get_or_init(|| {
        (0..TABLE)
            .map(|i| {
                std::array::from_fn(|d| {
                    sobol_burley::parts::sobol_rev(i.reverse_bits(), d as u32).reverse_bits()
                })
            })
            .collect()
    })
}

#[derive(Clone, Debug)]
pub struct Rng {
    state: u64,
    inc: u64,
    /// This sample's Sobol point (unshifted), its shift's seed, the next dimension to draw
    /// and how many it may (0: none, an independent generator).
    point: &'static [u32; SOBOL_DIMS + 1],
    shift: u64,
    next: u32,
    dims: u32,
}

const MULT: u64 = 6364136223846793005;

/// The top 24 bits of `bits` as a number in [0, 1).
fn unit(bits: u32) -> f32 {
    (bits >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

/// Three numbers in [0, 1) from one word, 21 bits each (a one-tap lookup's pick: finer than
/// a voxel's trilinear weight in f32 resolves, bar its last bits).
pub fn unit3(bits: u64) -> Vec3 {
    let u = |k: u32| ((bits >> (21 * k)) & 0x1f_ffff) as f32 * (1.0 / (1u32 << 21) as f32);
    Vec3::new(u(0), u(1), u(2))
}

/// SplitMix64's finaliser: spreads nearby seeds (pixel indices) over the whole state space.
pub(crate) fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
    z ^ (z >> 31)
}

impl Rng {
    /// A generator for one stream of one seed, PCG32 only (for what is not a render's sample).
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut r = Rng {
            state: 0,
            inc: (mix(stream) << 1) | 1,
            point: &NO_POINT,
            shift: 0,
            next: 0,
            dims: 0,
        };
        r.next_u32();
        r.state = r.state.wrapping_add(mix(seed));
        r.next_u32();
        r
    }

    /// PCG32's next word: never from the sequence (only `next_f32` and `exponential` are).
    pub fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old.wrapping_mul(MULT).wrapping_add(self.inc);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        xorshifted.rotate_right((old >> 59) as u32)
    }

    /// The numbers of sample `index` of pixel `pixel` of a render seeded by `seed`.
    pub fn for_sample(seed: u64, pixel: u64, index: u32, sampler: Sampler) -> Self {
        let mut r = Rng::new(mix(seed) ^ index as u64, pixel);
        if sampler == Sampler::Sobol {
            r.point = &sobol_table()[(index % TABLE) as usize];
            r.shift = mix(mix(seed ^ 0x736f626f6c) ^ pixel ^ (((index / TABLE) as u64) << 40));
            r.dims = SOBOL_DIMS as u32;
        }
        r
    }

    /// Runs `f` with every number from PCG32, leaving the sequence's remaining dimensions to
    /// what comes after it.
    pub fn independent<T>(&mut self, f: impl FnOnce(&mut Rng) -> T) -> T {
        let next = std::mem::replace(&mut self.next, self.dims);
        let v = f(self);
        self.next = next;
        v
    }

    /// Uniform in [0, 1).
    #[inline]
    pub fn next_f32(&mut self) -> f32 {
        let bits = if self.next < self.dims {
            self.next += 1;
            self.dimension(self.next - 1)
        } else {
            self.next_u32()
        };
        unit(bits)
    }

    /// Dimension `d` of this sample's shifted Sobol point.
    #[inline]
    fn dimension(&self, d: u32) -> u32 {
        // A word per dimension from the pixel's 64-bit key (a 32-bit key would give some
        // pairs of a 4K image's pixels the same numbers).
        let word = mix(self.shift ^ (d as u64 + 1).wrapping_mul(0x9e3779b97f4a7c15)) >> 32;
        self.point[d as usize] ^ word as u32
    }

    /// The sample's time in the shutter, in [0, 1), from a dimension of the sequence kept for
    /// it (`None` with independent numbers: see `shutter::Shutter::fraction`).
    pub fn shutter(&self) -> Option<f32> {
        (self.dims > 0).then(|| unit(self.dimension(SHUTTER_DIM as u32)))
    }

    /// Uniform in [0, 1), double precision (for quadrature and tests).
    pub fn next_f64(&mut self) -> f64 {
        let hi = (self.next_u32() as u64) << 21;
        let lo = (self.next_u32() >> 11) as u64;
        (hi | lo) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Exponential with rate 1, by Marsaglia and Tsang's ziggurat (2000): exact like
    /// `-ln(1 - u)`, but 99% of draws take one integer, a compare and a multiply instead of a
    /// logarithm (which was 8% of a render). The layer index and the value come from
    /// different bits of the draw.
    #[inline]
    pub fn exponential(&mut self) -> f32 {
        if self.next < self.dims {
            // From the sequence: by inversion, which keeps its stratification (`0.0 -`, not
            // a negation: a draw of 0 gives 0, not -0).
            return 0.0 - (1.0 - self.next_f32()).ln();
        }
        let z = ziggurat();
        loop {
            let j = self.next_u32();
            let (i, u) = ((j & 255) as usize, j >> 8);
            if u < z.k[i] {
                return u as f32 * z.w32[i];
            }
            if i == 0 {
                // The tail beyond the base layer: memoryless, so R plus a fresh draw.
                return (ZIGGURAT_R - (1.0 - self.next_f64()).ln()) as f32;
            }
            let x = u as f64 * z.w[i];
            if z.f[i] + self.next_f64() * (z.f[i - 1] - z.f[i]) < (-x).exp() {
                return x as f32;
            }
        }
    }

    /// Uniform in the box [lo, hi).
    pub fn in_box(&mut self, lo: Vec3, hi: Vec3) -> Vec3 {
        let t = Vec3::new(self.next_f32(), self.next_f32(), self.next_f32());
        lo + (hi - lo) * t
    }
}

/// The ziggurat of exp(-x): 256 layers of equal area, the base layer reaching `R`.
struct Ziggurat {
    /// Per layer, the 24-bit threshold below which a draw lies inside the next layer's width.
    k: [u32; 256],
    /// Per layer, the width per unit of a 24-bit draw (f32 for the fast path).
    w: [f64; 256],
    w32: [f32; 256],
    /// exp(-x) at each layer's right edge.
    f: [f64; 256],
}

const ZIGGURAT_R: f64 = 7.697117470131487;

fn ziggurat() -> &'static Ziggurat {
    static Z: OnceLock<Ziggurat> = OnceLock::new();
    Z.get_or_init(|| {
        // Marsaglia and Tsang's construction, with 24-bit draws.
        let m = (1u32 << 24) as f64;
        let area = 3.949659822581572e-3;
        let (mut de, mut te) = (ZIGGURAT_R, ZIGGURAT_R);
        let q = area / (-de).exp();
        let mut z = Ziggurat {
            k: [0; 256],
            w: [0.0; 256],
            w32: [0.0; 256],
            f: [0.0; 256],
        };
        z.k[0] = (de / q * m) as u32;
        z.w[0] = q / m;
        z.w[255] = de / m;
        z.f[0] = 1.0;
        z.f[255] = (-de).exp();
        for i in (1..255).rev() {
            de = -(area / de + (-de).exp()).ln();
            z.k[i + 1] = (de / te * m) as u32;
            te = de;
            z.f[i] = (-de).exp();
            z.w[i] = de / m;
        }
        for i in 0..256 {
            z.w32[i] = z.w[i] as f32;
        }
        z
    })
}
