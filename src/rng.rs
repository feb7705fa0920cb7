//! The random number generator of every random decision: PCG32 (O'Neill 2014), seeded per
//! pixel and pass so that a render is the same for any number of threads.

use glam::Vec3;
use std::sync::OnceLock;

#[derive(Clone, Debug)]
pub struct Rng {
    state: u64,
    inc: u64,
}

const MULT: u64 = 6364136223846793005;

/// SplitMix64's finaliser: spreads nearby seeds (pixel indices) over the whole state space.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
    z ^ (z >> 31)
}

impl Rng {
    /// A generator for one stream (e.g. a pixel) of one seed (e.g. render seed and pass).
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut r = Rng {
            state: 0,
            inc: (mix(stream) << 1) | 1,
        };
        r.next_u32();
        r.state = r.state.wrapping_add(mix(seed));
        r.next_u32();
        r
    }

    pub fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old.wrapping_mul(MULT).wrapping_add(self.inc);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        xorshifted.rotate_right((old >> 59) as u32)
    }

    /// Uniform in [0, 1).
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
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
