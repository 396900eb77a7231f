//! The 15-state error-state Kalman filter (paper §2.1–2.2; the phi-angle error model of
//! Eq. 1–2 with the low-cost simplification of Eq. 3).
//!
//! State `δx = x_true − x̂` (see the crate primer): `δp, δv, δθ, δb_a, δb_g`. Continuous-time
//! error dynamics, walking speeds and metre-scale distances (transport rate, Coriolis on the
//! error and `δg` dropped, as Eq. 3 drops them for the attitude):
//!
//! ```text
//! δṗ  = δv
//! δv̇  = −[f_n×] δθ − C_b^n δb_a − C_b^n n_a        (Eq. 1: C_b^n f^b × ε and C_b^n δf^b)
//! δθ̇  = −C_b^n δb_g − C_b^n n_g                     (Eq. 3)
//! δḃ_a = w_a,   δḃ_g = w_g                          (random walks)
//! ```
//!
//! `F` is this system matrix, `Φ = I + F dt` its transition over one sample, `Q` the process
//! noise (diagonal: `C_b^n` is orthogonal and the noises isotropic), `H = [0 I 0 0 0]` the
//! zero-velocity measurement with noise `R = σ_v² I`. Because `C_b^n` turns with the platform,
//! the z-gyro bias enters `δθ̇` through the north and east attitude errors, which the ZUPTs
//! observe (Eq. 4–5): that coupling in `F` is all the rotation needs.
//!
//! Cost per sample is constant; the products below exploit the block structure of `F` and
//! `H` and the symmetry of `P` (only its upper triangle is computed, then mirrored), so a
//! prediction is about 600 multiplications (nine 15-long row combinations and the 3×3
//! products of the upper triangle) instead of two dense 15×15 products (~6,700). In a swing,
//! where nothing reads `P`, the steps' transitions are multiplied together instead and `P`
//! propagated once over many of them ([`Ekf::defer`]).
//!
//! # Two builds of the covariance loops
//!
//! The release build targets the x86-64 baseline, whose vector instructions (SSE2) hold two
//! doubles. The prediction and the updates are loops over `P`'s 15-long columns, so on x86-64
//! each is compiled a second time with AVX2 (four doubles) and chosen when the processor has
//! it: `cargo bench -p nav` and callgrind measured the prediction at 1,245 instructions a
//! sample so built, against 1,710. The two builds make the same operations in the same order
//! (the compiler does not reassociate floating-point sums, and fused multiply-adds are not
//! enabled), so they give the same bits; a test holds them to that.

use crate::attitude::skew;
use crate::error::Error;
use crate::mechanization::StepTerms;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use std::ops::AddAssign;

/// Named index ranges of the state blocks.
pub mod idx {
    pub const P: usize = 0;
    pub const V: usize = 3;
    pub const TH: usize = 6;
    pub const BA: usize = 9;
    pub const BG: usize = 12;
    pub const N: usize = 15;
}

pub type Cov = SMatrix<f64, 15, 15>;
pub type State = SVector<f64, 15>;

/// What a ZUPT did: the error estimate to feed back, and what the smoother needs of it.
///
/// An update is made as three scalar updates in turn (see [`Ekf::update_block`]); `k` and
/// `s_inv_y` hold what each of them used, for [`Ekf::update_transpose`].
#[derive(Debug, Clone, Copy)]
pub struct Update {
    /// `δx̂ = K y`.
    pub dx: State,
    /// Column `m`: the gain of the scalar update of state `block + m`.
    pub k: SMatrix<f64, 15, 3>,
    /// Entry `m`: that scalar update's innovation over its variance, `e_m / s_m` (the
    /// sequential counterpart of `S⁻¹ y`).
    pub s_inv_y: Vector3<f64>,
    /// The first of the three states measured (`H` is the identity there): `idx::V` for a
    /// ZUPT, `idx::BG` for a zero-angular-rate update.
    pub block: usize,
}

/// Process noise densities (variance per second) on the diagonal of `Q`.
#[derive(Debug, Clone, Copy)]
pub struct ProcessNoise {
    pub vel: f64,
    pub att: f64,
    pub accel_bias: f64,
    pub gyro_bias: f64,
}

/// The process noise one propagation of `P` added, as the smoother must add it back: `Q dt`
/// after one step; after steps taken together (see [`Ekf::defer`]), their noise as the steps
/// after each carried it on. The velocity and attitude noise go through the transition's p, v
/// and θ part exactly; the bias noise is added where the steps end, its coupling through `B`
/// into the velocity and attitude over the steps left out (a part in 10⁷ of `P` over
/// [`MAX_DEFERRED`] steps of a vigorous swing with noise above the defaults; a test holds
/// it). With `A = −[a×]` (`a = f_n dt`) the p, v, θ block is
/// `[[pp, pv, [w×]], [pvᵀ, vv, [u×]], [−[w×], −[u×], th I]]`: a skew attitude cross term
/// stays skew, so a vector holds it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Noise {
    pub pp: Matrix3<f64>,
    pub pv: Matrix3<f64>,
    pub vv: Matrix3<f64>,
    /// The (p, θ) block is `[w×]`, the (v, θ) block `[u×]`.
    pub w: Vector3<f64>,
    pub u: Vector3<f64>,
    /// The (θ, θ), (a, a) and (g, g) blocks, multiples of `I₃`.
    pub th: f64,
    pub a: f64,
    pub g: f64,
}

impl Default for Noise {
    fn default() -> Self {
        Self {
            pp: Matrix3::zeros(),
            pv: Matrix3::zeros(),
            vv: Matrix3::zeros(),
            w: Vector3::zeros(),
            u: Vector3::zeros(),
            th: 0.0,
            a: 0.0,
            g: 0.0,
        }
    }
}

impl Noise {
    /// `N x`, this noise's matrix times `x` (the smoother's forward step).
    pub fn times(&self, x: &State) -> State {
        use idx::*;
        let xp = x.fixed_rows::<3>(P);
        let xv = x.fixed_rows::<3>(V);
        let xth = x.fixed_rows::<3>(TH);
        let mut out = State::zeros();
        out.fixed_rows_mut::<3>(P)
            .copy_from(&(self.pp * xp + self.pv * xv + self.w.cross(&xth)));
        out.fixed_rows_mut::<3>(V)
            .copy_from(&(self.pv.tr_mul(&xp) + self.vv * xv + self.u.cross(&xth)));
        out.fixed_rows_mut::<3>(TH)
            .copy_from(&(xth * self.th - self.w.cross(&xp) - self.u.cross(&xv)));
        out.fixed_rows_mut::<3>(BA)
            .copy_from(&(x.fixed_rows::<3>(BA) * self.a));
        out.fixed_rows_mut::<3>(BG)
            .copy_from(&(x.fixed_rows::<3>(BG) * self.g));
        out
    }

    /// The noise carried over one more step `dt` with specific force `f_n` (see the type's
    /// note; `Φ N Φᵀ` on the p, v, θ block, by the identities of cross-product matrices,
    /// `[a×][b×] = b aᵀ − (a·b) I`).
    #[inline(always)]
    fn carry(&mut self, f_n: &Vector3<f64>, dt: f64) {
        let a = f_n * dt;
        let (u, n) = (self.u, self.th);
        let w1 = self.w + u * dt;
        let (au, aa, aw1) = (a.dot(&u), a.norm_squared(), a.dot(&w1));
        let dt2 = dt * dt;
        let (pv, vv) = (self.pv, self.vv);
        for j in 0..3 {
            for i in 0..3 {
                let eye = if i == j { 1.0 } else { 0.0 };
                self.pp[(i, j)] += (pv[(i, j)] + pv[(j, i)]) * dt + vv[(i, j)] * dt2;
                self.pv[(i, j)] = pv[(i, j)] + vv[(i, j)] * dt + a[i] * w1[j] - eye * aw1;
                self.vv[(i, j)] = vv[(i, j)] + u[i] * a[j] + a[i] * u[j] - n * a[i] * a[j]
                    + eye * (n * aa - 2.0 * au);
            }
        }
        self.w = w1;
        self.u = u - a * n;
    }

    /// Add one step's own noise, `Q dt`.
    #[inline(always)]
    fn add_step(&mut self, q: &ProcessNoise, dt: f64) {
        for i in 0..3 {
            self.vv[(i, i)] += q.vel * dt;
        }
        self.th += q.att * dt;
        self.a += q.accel_bias * dt;
        self.g += q.gyro_bias * dt;
    }
}

impl std::ops::AddAssign for Noise {
    fn add_assign(&mut self, o: Self) {
        self.pp += o.pp;
        self.pv += o.pv;
        self.vv += o.vv;
        self.w += o.w;
        self.u += o.u;
        self.th += o.th;
        self.a += o.a;
        self.g += o.g;
    }
}

/// The process noise added to `P` at one sample, as [`Ekf::take_noise`] reports it: none (the
/// step is deferred), one step's diagonal `Q dt` (the common case, kept small), or deferred
/// steps' [`Noise`].
#[derive(Debug, Clone, Default, PartialEq)]
pub enum Added {
    #[default]
    Nothing,
    /// `Q dt`'s velocity, attitude, accelerometer-bias and gyro-bias entries.
    Step([f64; 4]),
    Steps(Box<Noise>),
}

impl Added {
    /// `N x`, this noise's matrix times `x` (the smoother's forward step).
    pub fn times(&self, x: &State) -> State {
        use idx::*;
        match self {
            Added::Nothing => State::zeros(),
            Added::Step([vel, att, accel_bias, gyro_bias]) => {
                let mut out = State::zeros();
                for i in 0..3 {
                    out[V + i] = vel * x[V + i];
                    out[TH + i] = att * x[TH + i];
                    out[BA + i] = accel_bias * x[BA + i];
                    out[BG + i] = gyro_bias * x[BG + i];
                }
                out
            }
            Added::Steps(n) => n.times(x),
        }
    }

    /// As [`Noise`].
    pub fn to_noise(&self) -> Noise {
        match self {
            Added::Nothing => Noise::default(),
            Added::Step([vel, att, accel_bias, gyro_bias]) => Noise {
                vv: Matrix3::from_diagonal_element(*vel),
                th: *att,
                a: *accel_bias,
                g: *gyro_bias,
                ..Noise::default()
            },
            Added::Steps(n) => **n,
        }
    }

    /// This and `more` added at the same sample (one propagation a sample is the rule).
    fn and(self, more: Added) -> Added {
        match (self, more) {
            (Added::Nothing, m) | (m, Added::Nothing) => m,
            (a, b) => {
                let mut n = a.to_noise();
                n += b.to_noise();
                Added::Steps(Box::new(n))
            }
        }
    }
}

/// Steps not yet applied to `P`: their transitions multiplied together, `Φ = Φ_k ⋯ Φ_1`, and
/// their noise. Each `Φ_k = I + F_k dt` is block upper triangular with identity diagonal
/// blocks, and so is their product; its p–v block stays `(Σ dt) I`. Of the rest, these
/// blocks are nonzero (the names are `Φ`'s block rows and columns).
#[derive(Debug, Clone, Copy)]
struct Pending {
    steps: u32,
    /// The last step, to make a lone step the ordinary prediction, to the bit.
    terms: StepTerms,
    dt: f64,
    /// `Σ dt`: the p–v block.
    s: f64,
    pth: Matrix3<f64>,
    pa: Matrix3<f64>,
    pg: Matrix3<f64>,
    vth: Matrix3<f64>,
    va: Matrix3<f64>,
    vg: Matrix3<f64>,
    thg: Matrix3<f64>,
    noise: Noise,
}

impl Pending {
    fn new() -> Self {
        let z = Matrix3::zeros();
        Self {
            steps: 0,
            terms: StepTerms {
                f_n: Vector3::zeros(),
                c_nb: Matrix3::identity(),
            },
            dt: 0.0,
            s: 0.0,
            pth: z,
            pa: z,
            pg: z,
            vth: z,
            va: z,
            vg: z,
            thg: z,
            noise: Noise::default(),
        }
    }
}

/// Most steps [`Ekf::defer`] holds before it propagates `P` (320 ms at 200 Hz, most of a
/// walking swing): each propagation costs about twenty deferred steps' work.
pub const MAX_DEFERRED: u32 = 64;

#[derive(Debug, Clone)]
pub struct Ekf {
    /// The error covariance `P`, as of the last propagation: the deferred steps are not in it
    /// (see [`Ekf::settle`]).
    p: Cov,
    q: ProcessNoise,
    r: f64,
    /// The last update, written in place and lent out (half a kilobyte, which the filter
    /// alone does not read again: only the smoother copies it).
    last: Update,
    pending: Pending,
    /// The noise added to `P` since [`Ekf::take_noise`] last asked.
    added: Added,
}

impl Ekf {
    pub fn new(p0: Cov, q: ProcessNoise, zupt_sigma: f64) -> Self {
        Self {
            p: p0,
            q,
            r: zupt_sigma * zupt_sigma,
            last: Update {
                dx: State::zeros(),
                k: SMatrix::zeros(),
                s_inv_y: Vector3::zeros(),
                block: idx::V,
            },
            pending: Pending::new(),
            added: Added::Nothing,
        }
    }

    /// `P` with every step so far applied.
    pub fn p(&mut self) -> &Cov {
        self.settle();
        &self.p
    }

    /// `P` with every step so far applied, to add to (a clipped gyro's attitude noise).
    pub fn p_mut(&mut self) -> &mut Cov {
        self.settle();
        &mut self.p
    }

    /// Whether `P`'s first or last diagonal entry is not finite (as of its last propagation):
    /// the pipeline's check for a diverged covariance, two entries a sample rather than 225.
    pub fn has_non_finite(&self) -> bool {
        !(self.p[(0, 0)].is_finite() && self.p[(idx::N - 1, idx::N - 1)].is_finite())
    }

    /// The noise added to `P` since the last call: what the smoother adds back at this sample
    /// (zero for a step still deferred).
    pub fn take_noise(&mut self) -> Added {
        std::mem::take(&mut self.added)
    }

    /// One step of swing, its propagation of `P` left for later: the transition is multiplied
    /// into the pending one (about 150 multiplications with the noise's, against the
    /// prediction's 600), and `P` propagated once over them all when it is next read, or
    /// after [`MAX_DEFERRED`] steps. Inertial navigation systems commonly propagate the
    /// covariance this way, at a lower rate than the strapdown.
    /// `P_k = Φ_k ⋯ Φ_1 P_0 (Φ_k ⋯ Φ_1)ᵀ + N`, where `N` is the steps' noise as the steps
    /// after each carried it (see [`Noise`]): the per-step prediction's, but for the bias
    /// noise's coupling. The smoother adds the same `N` back (see [`Ekf::take_noise`]), so it
    /// stays exact for the filter as run.
    pub fn defer(&mut self, terms: &StepTerms, dt: f64) {
        #[cfg(target_arch = "x86_64")]
        #[allow(unsafe_code)]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2, all that `defer_avx2` needs.
            unsafe { self.defer_avx2(terms, dt) };
        } else {
            self.accumulate(terms, dt);
        }
        if self.pending.steps >= MAX_DEFERRED {
            self.settle();
        }
    }

    /// [`Ekf::defer`]'s product and noise built for AVX2 (see [the module's note](self#two-builds-of-the-covariance-loops)).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn defer_avx2(&mut self, terms: &StepTerms, dt: f64) {
        self.accumulate(terms, dt)
    }

    /// [`Ekf::defer`]'s body: `Φ_k` multiplied into the pending transition, the noise carried.
    #[inline(always)]
    fn accumulate(&mut self, terms: &StepTerms, dt: f64) {
        let a = -skew(&terms.f_n) * dt;
        let b = -terms.c_nb * dt;
        let x = &mut self.pending;
        // Φ_k Φ: the p row gains dt times the v row, the v row A times the θ row and B times
        // the a row, the θ row B times the g row (the old rows on the right).
        x.pth += x.vth * dt;
        x.pa += x.va * dt;
        x.pg += x.vg * dt;
        x.vth += a;
        x.va += b;
        x.vg += a * x.thg;
        x.thg += b;
        // The noise so far goes through Φ_k; then this step's own is added.
        x.noise.carry(&terms.f_n, dt);
        x.noise.add_step(&self.q, dt);
        x.s += dt;
        x.terms = *terms;
        x.dt = dt;
        x.steps += 1;
    }

    /// Apply the deferred steps to `P`, if there are any (see [`Ekf::defer`]). A lone step is
    /// the ordinary prediction.
    pub fn settle(&mut self) {
        match self.pending.steps {
            0 => return,
            1 => {
                let (terms, dt) = (self.pending.terms, self.pending.dt);
                self.predict_now(&terms, dt);
            }
            _ => {
                self.propagate_pending();
                let added = std::mem::take(&mut self.added);
                self.added = added.and(Added::Steps(Box::new(self.pending.noise)));
            }
        }
        self.pending = Pending::new();
    }

    /// `P ← Φ P Φᵀ + N` for the pending `Φ` and `N`.
    fn propagate_pending(&mut self) {
        #[cfg(target_arch = "x86_64")]
        #[allow(unsafe_code)]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2, all that `propagate_avx2` needs.
            return unsafe { self.propagate_avx2() };
        }
        self.propagate_rows()
    }

    /// [`Ekf::propagate_pending`] built for AVX2 (see [the module's note](self#two-builds-of-the-covariance-loops)).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn propagate_avx2(&mut self) {
        self.propagate_rows()
    }

    /// [`Ekf::propagate_pending`]'s body. `Φ` differs from `I` in its first nine rows (p, v
    /// and θ), each a few terms: a p row has 11 (itself, its v state, and the θ, a and g
    /// blocks' three each), a v row 10, a θ row 4. `M = Φ P` changes those nine rows only,
    /// each a sum of rows of the symmetric `P`, which are its contiguous columns. `P' = M Φᵀ`
    /// then changes their columns only: entry (i, c) is row `i` of `M` dotted with row `c`
    /// of `Φ` for the nine, `M_ic` for the a and g columns. The upper triangle is computed
    /// and mirrored, so `P'` is exactly symmetric.
    #[inline(always)]
    fn propagate_rows(&mut self) {
        use idx::*;
        let x = &self.pending;
        let mut rows = [([(0usize, 0.0f64); 11], 0usize); 9];
        for r in 0..3 {
            let mut pr = [(0, 0.0); 11];
            pr[0] = (P + r, 1.0);
            pr[1] = (V + r, x.s);
            let mut vr = [(0, 0.0); 11];
            vr[0] = (V + r, 1.0);
            let mut tr = [(0, 0.0); 11];
            tr[0] = (TH + r, 1.0);
            for k in 0..3 {
                pr[2 + k] = (TH + k, x.pth[(r, k)]);
                pr[5 + k] = (BA + k, x.pa[(r, k)]);
                pr[8 + k] = (BG + k, x.pg[(r, k)]);
                vr[1 + k] = (TH + k, x.vth[(r, k)]);
                vr[4 + k] = (BA + k, x.va[(r, k)]);
                vr[7 + k] = (BG + k, x.vg[(r, k)]);
                tr[1 + k] = (BG + k, x.thg[(r, k)]);
            }
            rows[P + r] = (pr, 11);
            rows[V + r] = (vr, 10);
            rows[TH + r] = (tr, 4);
        }
        let n = x.noise;
        let p: &mut [f64; N * N] = self
            .p
            .as_mut_slice()
            .try_into()
            .expect("a 15×15 matrix has 225 entries");
        // Rows 0..9 of M = Φ P (row j of P read as its column j).
        let mut m = [[0.0; N]; 9];
        for (mi, (terms, len)) in m.iter_mut().zip(&rows) {
            for &(j, c) in &terms[..*len] {
                let col: &[f64; N] = p[j * N..j * N + N]
                    .try_into()
                    .expect("a column has 15 entries");
                for (y, pj) in mi.iter_mut().zip(col) {
                    *y += c * pj;
                }
            }
        }
        // Column-major: entry (i, j) is at j·15 + i.
        let mut put = |i: usize, j: usize, v: f64| {
            p[j * N + i] = v;
            p[i * N + j] = v;
        };
        for (i, mi) in m.iter().enumerate() {
            for (c, (terms, len)) in rows.iter().enumerate().skip(i) {
                let v: f64 = terms[..*len].iter().map(|&(j, coef)| mi[j] * coef).sum();
                put(i, c, v);
            }
            for (c, &v) in mi.iter().enumerate().skip(BA) {
                put(i, c, v);
            }
        }
        // N, its blocks mirrored as P's (entry (i, j) at j·15 + i).
        let (wx, ux) = (skew(&n.w), skew(&n.u));
        for i in 0..3 {
            for j in 0..3 {
                let mut add = |r: usize, c: usize, v: f64| {
                    p[c * N + r] += v;
                    if r != c {
                        p[r * N + c] += v;
                    }
                };
                if i <= j {
                    add(P + i, P + j, n.pp[(i, j)]);
                    add(V + i, V + j, n.vv[(i, j)]);
                }
                add(P + i, V + j, n.pv[(i, j)]);
                add(P + i, TH + j, wx[(i, j)]);
                add(V + i, TH + j, ux[(i, j)]);
            }
            p[(TH + i) * (N + 1)] += n.th;
            p[(BA + i) * (N + 1)] += n.a;
            p[(BG + i) * (N + 1)] += n.g;
        }
    }

    /// Propagate `P` over one mechanization step: `P ← Φ P Φᵀ + Q dt` with `Φ = I + F dt`.
    ///
    /// Block by block, on the upper triangle only (`P` is symmetric; the lower triangle is its
    /// mirror, so no separate symmetrisation is needed). With `A = −[f_n×] dt`, `B = −C_b^n dt`,
    /// `M = Φ P` changes only the row blocks p, v and θ:
    ///
    /// ```text
    /// M_pj = P_pj + dt P_vj,   M_vj = P_vj + A P_θj + B P_aj,   M_θj = P_θj + B P_gj
    /// ```
    ///
    /// and `P' = M Φᵀ` only the column blocks p, v and θ of `M`:
    /// `P'_ip = M_ip + dt M_iv`, `P'_iv = M_iv + M_iθ Aᵀ + M_ia Bᵀ`, `P'_iθ = M_iθ + M_ig Bᵀ`.
    ///
    /// The nine rows of `M` that change are each a combination of whole rows of `P`, and a row
    /// of the symmetric `P` is its column, stored contiguously (column-major), so `M` is built
    /// from sums of contiguous 15-long vectors without copying 3×3 blocks out (about 300
    /// multiplications); `P'` then needs the 3×3 products with `Aᵀ` and `Bᵀ` for the upper
    /// triangle only (about 190). `A` has a zero diagonal, whose terms are left out (adding
    /// a zero product is exact). Each entry is summed in the order nalgebra's 3×3 products sum
    /// it (`Σ_k` from k = 0, that sum added to the other term), so the result is the block
    /// form's to the bit (a test holds it to that).
    ///
    /// With steps deferred (see [`Ekf::defer`]), this one joins them and all are propagated
    /// together: the noise they add then belongs to this step, where the smoother adds it back.
    pub fn predict(&mut self, terms: &StepTerms, dt: f64) {
        if self.pending.steps == 0 {
            self.predict_now(terms, dt);
        } else {
            self.defer(terms, dt);
            self.settle();
        }
    }

    /// [`Ekf::predict`] of `P` as it stands (no step pending).
    fn predict_now(&mut self, terms: &StepTerms, dt: f64) {
        let q = &self.q;
        let step = Added::Step([q.vel * dt, q.att * dt, q.accel_bias * dt, q.gyro_bias * dt]);
        let added = std::mem::take(&mut self.added);
        self.added = added.and(step);
        #[cfg(target_arch = "x86_64")]
        #[allow(unsafe_code)]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2, all that `predict_avx2` needs.
            return unsafe { self.predict_avx2(terms, dt) };
        }
        self.predict_columns(terms, dt)
    }

    /// [`Ekf::predict`] built for AVX2 (see [the module's note](self#two-builds-of-the-covariance-loops)).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn predict_avx2(&mut self, terms: &StepTerms, dt: f64) {
        self.predict_columns(terms, dt)
    }

    /// [`Ekf::predict`]'s body, inlined into each of its builds.
    #[inline(always)]
    fn predict_columns(&mut self, terms: &StepTerms, dt: f64) {
        use idx::*;
        let a = -skew(&terms.f_n) * dt;
        let b = -terms.c_nb * dt;
        let q = self.q;
        let p: &mut [f64; N * N] = self
            .p
            .as_mut_slice()
            .try_into()
            .expect("a 15×15 matrix has 225 entries");
        // Row x of P read as its column x (entry (x, j) of a symmetric matrix is (j, x)).
        let col = |x: usize| -> &[f64; N] {
            p[x * N..x * N + N]
                .try_into()
                .expect("a column has 15 entries")
        };
        // The θ rows as stored: the clipped-gyro noise (see the pipeline) is added to the
        // (θ, θ) block without mirroring, so that block alone may differ from its transpose in
        // the last bit, and the rows are read the way the block products read them.
        let mut rth = [*col(TH), *col(TH + 1), *col(TH + 2)];
        for (k, row) in rth.iter_mut().enumerate() {
            for c in 0..3 {
                row[TH + c] = p[(TH + c) * N + TH + k];
            }
        }
        let rv = [col(V), col(V + 1), col(V + 2)];
        let ra = [col(BA), col(BA + 1), col(BA + 2)];
        let rg = [col(BG), col(BG + 1), col(BG + 2)];
        // `Σ_k c_k x_k[j]` over rows of P, in nalgebra's order; `A`'s rows have one zero each.
        let a_row = |r: usize| -> [(usize, f64); 2] {
            let (k1, k2) = [(1, 2), (0, 2), (0, 1)][r];
            [(k1, a[(r, k1)]), (k2, a[(r, k2)])]
        };
        let mut mp = [[0.0; N]; 3];
        let mut mv = [[0.0; N]; 3];
        let mut mth = [[0.0; N]; 3];
        for r in 0..3 {
            let pr = col(P + r);
            for j in 0..N {
                mp[r][j] = pr[j] + rv[r][j] * dt;
            }
            let [(k1, a1), (k2, a2)] = a_row(r);
            let (b0, b1, b2) = (b[(r, 0)], b[(r, 1)], b[(r, 2)]);
            for j in V..N {
                let ath = a1 * rth[k1][j] + a2 * rth[k2][j];
                let ba = b0 * ra[0][j] + b1 * ra[1][j] + b2 * ra[2][j];
                mv[r][j] = rv[r][j] + ath + ba;
            }
            for j in TH..N {
                let bg = b0 * rg[0][j] + b1 * rg[1][j] + b2 * rg[2][j];
                mth[r][j] = rth[r][j] + bg;
            }
        }
        // (X Aᵀ)_ic = Σ_k X_ik A_ck and (X Bᵀ)_ic = Σ_k X_ik B_ck, X = a row's block at `off`.
        let at = |row: &[f64; N], off: usize, c: usize| -> f64 {
            let [(k1, a1), (k2, a2)] = a_row(c);
            row[off + k1] * a1 + row[off + k2] * a2
        };
        let bt = |row: &[f64; N], off: usize, c: usize| -> f64 {
            row[off] * b[(c, 0)] + row[off + 1] * b[(c, 1)] + row[off + 2] * b[(c, 2)]
        };
        // The upper triangle of P' = M Φᵀ, mirrored; (a,a), (a,g) and (g,g) are unchanged.
        let mut put = |i: usize, j: usize, x: f64| {
            p[j * N + i] = x;
            p[i * N + j] = x;
        };
        let pp: [[f64; 3]; 3] =
            std::array::from_fn(|i| std::array::from_fn(|c| mp[i][P + c] + mp[i][V + c] * dt));
        let vv: [[f64; 3]; 3] = std::array::from_fn(|i| {
            std::array::from_fn(|c| mv[i][V + c] + at(&mv[i], TH, c) + bt(&mv[i], BA, c))
        });
        let thth: [[f64; 3]; 3] =
            std::array::from_fn(|i| std::array::from_fn(|c| mth[i][TH + c] + bt(&mth[i], BG, c)));
        // Diagonal blocks are symmetric in exact arithmetic and averaged with their transpose
        // so that round-off cannot make them otherwise (entries (i, c) and (c, i) are read
        // together, hence the indices).
        #[allow(clippy::needless_range_loop)]
        for (blk, m, noise) in [(P, pp, 0.0), (V, vv, q.vel * dt), (TH, thth, q.att * dt)] {
            for i in 0..3 {
                for c in 0..3 {
                    let mut x = (m[i][c] + m[c][i]) * 0.5;
                    if i == c {
                        x += noise;
                    }
                    put(blk + i, blk + c, x);
                }
            }
        }
        for i in 0..3 {
            for c in 0..3 {
                put(
                    P + i,
                    V + c,
                    mp[i][V + c] + at(&mp[i], TH, c) + bt(&mp[i], BA, c),
                );
                put(P + i, TH + c, mp[i][TH + c] + bt(&mp[i], BG, c));
                put(P + i, BA + c, mp[i][BA + c]);
                put(P + i, BG + c, mp[i][BG + c]);
                put(V + i, TH + c, mv[i][TH + c] + bt(&mv[i], BG, c));
                put(V + i, BA + c, mv[i][BA + c]);
                put(V + i, BG + c, mv[i][BG + c]);
                put(TH + i, BA + c, mth[i][BA + c]);
                put(TH + i, BG + c, mth[i][BG + c]);
            }
        }
        for i in 0..3 {
            p[(BA + i) * (N + 1)] += q.accel_bias * dt;
            p[(BG + i) * (N + 1)] += q.gyro_bias * dt;
        }
    }

    /// Zero-velocity update with the predicted velocity `v`: returns the error estimate `δx̂`
    /// to feed back into the nominal state (see [`Ekf::update_block`] for how `P` changes).
    pub fn zupt(&mut self, v: &Vector3<f64>, t: f64) -> Result<State, Error> {
        self.zupt_weighted(v, 1.0, t).map(|u| u.dx)
    }

    /// A zero-velocity update whose noise variance is `scale` (> 0) times the configured one.
    pub fn zupt_weighted(
        &mut self,
        v: &Vector3<f64>,
        scale: f64,
        t: f64,
    ) -> Result<&Update, Error> {
        // Innovation: measured zero minus predicted velocity, y = 0 − v̂ = H δx + noise.
        self.update_block(idx::V, &-v, &Vector3::repeat(self.r * scale), t)
    }

    /// The squared Mahalanobis distance `vᵀ S⁻¹ v` of the innovation the ZUPT of
    /// [`Ekf::zupt_weighted`] with the same `v` and `scale` would make, `S = P_vv + R`:
    /// infinite if `S` is not positive definite.
    pub fn zupt_distance2(&mut self, v: &Vector3<f64>, scale: f64) -> f64 {
        self.settle();
        let s = self.p.fixed_view::<3, 3>(idx::V, idx::V).into_owned()
            + nalgebra::Matrix3::from_diagonal_element(self.r * scale);
        s.cholesky().map_or(f64::INFINITY, |c| v.dot(&c.solve(v)))
    }

    /// A zero-angular-rate update (field note 10): the foot is still, so the gyro's mean
    /// reading less the bias estimate, `y = ω̄ − b̂_g = δb_g + noise`, measures the bias error,
    /// with noise variances `r` [rad²/s²] about x, y and z (uncorrelated across axes).
    pub fn zaru(&mut self, y: &Vector3<f64>, r: &Vector3<f64>, t: f64) -> Result<&Update, Error> {
        self.update_block(idx::BG, y, r, t)
    }

    /// The update of a measurement `y = H δx + noise`, `H` the identity on the three states
    /// from `block`, noise variances `r` (a diagonal `R`).
    ///
    /// Because `R` is diagonal, the three components are independent measurements, and three
    /// scalar updates made one after the other (each against the state and `P` the one before
    /// left) give the block update's `δx̂` and `P` exactly, in exact arithmetic (Bierman 1977,
    /// §II.4; Maybeck, *Stochastic Models, Estimation and Control* vol. 1, §7.4): no 3×3
    /// inverse, and each is one rank-one change of `P`. For the one on state `c`, with
    /// `p = P e_c`, `s = p_c + r_c` and the optimal gain `k = p / s`, the Joseph form
    /// `(I − k e_cᵀ) P (I − k e_cᵀ)ᵀ + k r_c kᵀ` is `P − p pᵀ / s = P − w wᵀ`, `w = p / √s`.
    /// The column the second and third read is `P e_c` less what the ones before took off
    /// it, so the three changes are found from three columns first and then taken off `P`
    /// together, in one pass over its 225 entries. That is `P − Σ w wᵀ`, not the Joseph form's
    /// sum of rank-two terms, which keeps `P` positive only against a gain that is not
    /// optimal, and the gain here is. It costs a third of the instructions (callgrind: 777
    /// a sample against 2,156), and the development set's and the simulated walks'
    /// evaluate tables print the same. `w_i w_j` is `w_j w_i` to the bit, so `P` stays exactly
    /// symmetric; a property test holds it positive semi-definite.
    fn update_block(
        &mut self,
        block: usize,
        y: &Vector3<f64>,
        r: &Vector3<f64>,
        t: f64,
    ) -> Result<&Update, Error> {
        self.settle();
        #[cfg(target_arch = "x86_64")]
        #[allow(unsafe_code)]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2, all that `update_avx2` needs.
            return unsafe { self.update_avx2(block, y, r, t) };
        }
        self.update_columns(block, y, r, t)
    }

    /// [`Ekf::update_block`] built for AVX2 (see [the module's note](self#two-builds-of-the-covariance-loops)).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn update_avx2(
        &mut self,
        block: usize,
        y: &Vector3<f64>,
        r: &Vector3<f64>,
        t: f64,
    ) -> Result<&Update, Error> {
        self.update_columns(block, y, r, t)
    }

    /// [`Ekf::update_block`]'s body, inlined into each of its builds.
    #[inline(always)]
    fn update_columns(
        &mut self,
        block: usize,
        y: &Vector3<f64>,
        r: &Vector3<f64>,
        t: f64,
    ) -> Result<&Update, Error> {
        const N: usize = idx::N;
        let a: &mut [f64; N * N] = self
            .p
            .as_mut_slice()
            .try_into()
            .expect("a 15×15 matrix has 225 entries");
        let mut dx = [0.0; N];
        // The scalar update on state c takes `p pᵀ / s = w wᵀ` off P (`w = p / √s`), so the
        // column the m-th one reads is P's less what the earlier ones took off it,
        // `p^m = P e_c − Σ_l w_l w_l,c`, and the three are taken off P together, in one pass
        // over its columns. `w_i w_j` is `w_j w_i` to the bit, so P stays exactly symmetric.
        // The columns are found from `k_l p_l,c` (= `w_l w_l,c`), so that the next one waits
        // for a division only: the square roots `w` needs are taken beside the chain, not on
        // it (the bench's walk, `examples/tput`: 0.93-1.01 of the time before, three sittings).
        let mut ps = [[0.0; N]; 3];
        let mut ks = [[0.0; N]; 3];
        let mut inv_ss = [0.0; 3];
        let mut weighted = [0.0; 3];
        for m in 0..3 {
            let c = block + m;
            let mut p: [f64; N] = a[c * N..c * N + N]
                .try_into()
                .expect("a column has 15 entries");
            for (k, pl) in ks[..m].iter().zip(&ps[..m]) {
                let pc = pl[c];
                for (x, ki) in p.iter_mut().zip(k) {
                    *x -= ki * pc;
                }
            }
            let s = p[c] + r[m];
            // A variance must be positive; zero or not a number leaves no update to make.
            if !(s > 0.0 && s.is_finite()) {
                return Err(Error::Singular { t });
            }
            let inv_s = 1.0 / s;
            let k = p.map(|x| x * inv_s);
            // The innovation against the state the updates before this one left.
            let e = y[m] - dx[c];
            for (x, ki) in dx.iter_mut().zip(k) {
                *x += ki * e;
            }
            ps[m] = p;
            ks[m] = k;
            inv_ss[m] = inv_s;
            self.last.k.column_mut(m).copy_from_slice(&k);
            weighted[m] = e * inv_s;
        }
        let ws: [[f64; N]; 3] = std::array::from_fn(|m| {
            let inv_sqrt = inv_ss[m].sqrt();
            ps[m].map(|x| x * inv_sqrt)
        });
        // Column-major: entry (i, j) is at j·15 + i.
        let [w0, w1, w2] = &ws;
        for (j, col) in a.chunks_exact_mut(N).enumerate() {
            let col: &mut [f64; N] = col.try_into().expect("a column has 15 entries");
            let (a0, a1, a2) = (w0[j], w1[j], w2[j]);
            for i in 0..N {
                col[i] -= w0[i] * a0 + w1[i] * a1 + w2[i] * a2;
            }
        }
        self.last.dx = State::from(dx);
        self.last.s_inv_y = Vector3::from(weighted);
        self.last.block = block;
        Ok(&self.last)
    }

    /// The smoother's step back over an update made by [`Ekf::update_block`] (Bierman's
    /// `λ̃ = Hᵀ S⁻¹ y + (I − K H)ᵀ λ`), one scalar update at a time, the last one first: for
    /// the one on state `c`, `λ_c += e/s − kᵀ λ`, with the gain `k` and weighted innovation
    /// `e/s` that update stored in column `m` of `k` and entry `m` of `s_inv_y`.
    pub fn update_transpose(
        k: &SMatrix<f64, 15, 3>,
        s_inv_y: &Vector3<f64>,
        block: usize,
        lambda: &State,
    ) -> State {
        let mut out = *lambda;
        for m in (0..3).rev() {
            out[block + m] += s_inv_y[m] - k.column(m).dot(&out);
        }
        out
    }

    /// `Φᵀ λ` for the transition of one mechanization step (`Φ = I + F dt`), without forming
    /// `Φ`: the backward step of the smoother. `Fᵀ λ` has `λ_p` in the v rows, `Aᵀ λ_v` in the θ
    /// rows, `Bᵀ λ_v` in the a rows and `Bᵀ λ_θ` in the g rows (`A = −[f_n×]`, `B = −C_b^n`).
    pub fn transition_transpose(terms: &StepTerms, dt: f64, lambda: &State) -> State {
        use idx::*;
        let at = skew(&terms.f_n) * dt; // Aᵀ dt = [f_n×] dt
        let bt = -terms.c_nb.transpose() * dt;
        let lp = lambda.fixed_rows::<3>(P).into_owned();
        let lv = lambda.fixed_rows::<3>(V).into_owned();
        let lth = lambda.fixed_rows::<3>(TH).into_owned();
        let mut out = *lambda;
        out.fixed_rows_mut::<3>(V).add_assign(&(lp * dt));
        out.fixed_rows_mut::<3>(TH).add_assign(&(at * lv));
        out.fixed_rows_mut::<3>(BA).add_assign(&(bt * lv));
        out.fixed_rows_mut::<3>(BG).add_assign(&(bt * lth));
        out
    }

    /// `Φ x` for the transition of one mechanization step, without forming `Φ`: the
    /// smoother's forward pass (see [`crate::smoother`]). `F x` has `x_v` in the p rows,
    /// `A x_θ + B x_a` in the v rows and `B x_g` in the θ rows (`A = −[f_n×]`, `B = −C_b^n`).
    pub fn transition(terms: &StepTerms, dt: f64, x: &State) -> State {
        use idx::*;
        let a = -skew(&terms.f_n) * dt;
        let b = -terms.c_nb * dt;
        let xv = x.fixed_rows::<3>(V).into_owned();
        let xth = x.fixed_rows::<3>(TH).into_owned();
        let xa = x.fixed_rows::<3>(BA).into_owned();
        let xg = x.fixed_rows::<3>(BG).into_owned();
        let mut out = *x;
        out.fixed_rows_mut::<3>(P).add_assign(&(xv * dt));
        out.fixed_rows_mut::<3>(V).add_assign(&(a * xth + b * xa));
        out.fixed_rows_mut::<3>(TH).add_assign(&(b * xg));
        out
    }

    /// The process noise densities [`Ekf::predict`] adds `dt` of.
    pub fn process_noise(&self) -> ProcessNoise {
        self.q
    }

    /// 1σ of the accelerometer and the gyro bias, from the diagonal of `P`. The steps still
    /// deferred change those blocks only by their noise (`Φ` leaves the bias rows alone), so
    /// no propagation is needed for them.
    pub fn bias_sigmas(&self) -> (Vector3<f64>, Vector3<f64>) {
        let n = &self.pending.noise;
        let sigma = |block: usize, extra: f64| {
            Vector3::from_fn(|i, _| (self.p[(block + i, block + i)] + extra).max(0.0).sqrt())
        };
        (sigma(idx::BA, n.a), sigma(idx::BG, n.g))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;
    use proptest::prelude::*;

    /// The system matrix `F` written out densely, to check the structured products against.
    fn dense_f(f_n: &Vector3<f64>, c: &Matrix3<f64>) -> Cov {
        use idx::*;
        let mut f = Cov::zeros();
        f.fixed_view_mut::<3, 3>(P, V)
            .copy_from(&Matrix3::identity());
        f.fixed_view_mut::<3, 3>(V, TH).copy_from(&(-skew(f_n)));
        f.fixed_view_mut::<3, 3>(V, BA).copy_from(&(-c));
        f.fixed_view_mut::<3, 3>(TH, BG).copy_from(&(-c));
        f
    }

    fn noise() -> ProcessNoise {
        ProcessNoise {
            vel: 1e-3,
            att: 1e-6,
            accel_bias: 1e-8,
            gyro_bias: 1e-10,
        }
    }

    fn p0() -> Cov {
        let mut p = Cov::zeros();
        for i in 0..15 {
            p[(i, i)] = if i < 6 {
                1e-6
            } else if i < 9 {
                1e-4
            } else if i < 12 {
                1e-2
            } else {
                1e-5
            };
        }
        p
    }

    /// The prediction as it was written first: 3×3 blocks copied out and multiplied with
    /// nalgebra (the reference [`Ekf::predict`] must equal to the bit).
    fn predict_by_blocks(ekf: &mut Ekf, terms: &StepTerms, dt: f64) {
        use idx::*;
        let a = -skew(&terms.f_n) * dt;
        let b = -terms.c_nb * dt;
        let at = a.transpose();
        let bt = b.transpose();
        let p = &mut ekf.p;
        let blk = |p: &Cov, i: usize, j: usize| -> Matrix3<f64> {
            p.fixed_view::<3, 3>(i, j).into_owned()
        };
        // Row blocks of M = Φ P that the upper triangle of P' reads.
        let m_row_p = |p: &Cov, j: usize| blk(p, P, j) + blk(p, V, j) * dt;
        let m_row_v = |p: &Cov, j: usize| blk(p, V, j) + a * blk(p, TH, j) + b * blk(p, BA, j);
        let m_row_th = |p: &Cov, j: usize| blk(p, TH, j) + b * blk(p, BG, j);
        let (m_pp, m_pv, m_pth, m_pa, m_pg) = (
            m_row_p(p, P),
            m_row_p(p, V),
            m_row_p(p, TH),
            m_row_p(p, BA),
            m_row_p(p, BG),
        );
        let (m_vv, m_vth, m_va, m_vg) = (
            m_row_v(p, V),
            m_row_v(p, TH),
            m_row_v(p, BA),
            m_row_v(p, BG),
        );
        let (m_thth, m_tha, m_thg) = (m_row_th(p, TH), m_row_th(p, BA), m_row_th(p, BG));
        // The upper triangle of P' = M Φᵀ, mirrored; (a,a), (a,g) and (g,g) are unchanged.
        // Diagonal blocks are symmetric in exact arithmetic and averaged with their transpose
        // so that round-off cannot make them otherwise.
        let q = ekf.q;
        put_diagonal(p, P, m_pp + m_pv * dt, 0.0);
        put_diagonal(p, V, m_vv + m_vth * at + m_va * bt, q.vel * dt);
        put_diagonal(p, TH, m_thth + m_thg * bt, q.att * dt);
        put(p, P, V, m_pv + m_pth * at + m_pa * bt);
        put(p, P, TH, m_pth + m_pg * bt);
        put(p, P, BA, m_pa);
        put(p, P, BG, m_pg);
        put(p, V, TH, m_vth + m_vg * bt);
        put(p, V, BA, m_va);
        put(p, V, BG, m_vg);
        put(p, TH, BA, m_tha);
        put(p, TH, BG, m_thg);
        for i in 0..3 {
            p[(BA + i, BA + i)] += q.accel_bias * dt;
            p[(BG + i, BG + i)] += q.gyro_bias * dt;
        }
    }

    /// Write the off-diagonal block `(i, j)` of a symmetric matrix and its mirror `(j, i)`.
    #[inline]
    fn put(p: &mut Cov, i: usize, j: usize, m: Matrix3<f64>) {
        p.fixed_view_mut::<3, 3>(i, j).copy_from(&m);
        p.fixed_view_mut::<3, 3>(j, i).copy_from(&m.transpose());
    }

    /// Write the diagonal block `(i, i)`: `m` made exactly symmetric, plus `noise` on its diagonal.
    #[inline]
    fn put_diagonal(p: &mut Cov, i: usize, m: Matrix3<f64>, noise: f64) {
        let mut m = (m + m.transpose()) * 0.5;
        for k in 0..3 {
            m[(k, k)] += noise;
        }
        p.fixed_view_mut::<3, 3>(i, i).copy_from(&m);
    }

    /// The structured product must equal the dense Φ P Φᵀ + Q dt.
    #[test]
    fn structured_prediction_equals_the_dense_one() {
        use idx::*;
        let f_n = Vector3::new(0.3, -0.2, -9.8);
        let c = *nalgebra::Rotation3::from_euler_angles(0.3, -1.2, 2.0).matrix();
        let dt = 0.005;
        let mut ekf = Ekf::new(p0(), noise(), 0.01);
        // Give P some correlations first.
        ekf.zupt(&Vector3::new(0.01, 0.0, -0.02), 0.0).unwrap();
        let p_before = ekf.p;
        ekf.predict(&StepTerms { f_n, c_nb: c }, dt);
        let f = dense_f(&f_n, &c);
        let phi = Cov::identity() + f * dt;
        let mut want = phi * p_before * phi.transpose();
        let q = noise();
        for i in 0..3 {
            want[(V + i, V + i)] += q.vel * dt;
            want[(TH + i, TH + i)] += q.att * dt;
            want[(BA + i, BA + i)] += q.accel_bias * dt;
            want[(BG + i, BG + i)] += q.gyro_bias * dt;
        }
        assert!(
            (ekf.p - want).norm() < 1e-15 * want.norm().max(1.0),
            "{}",
            (ekf.p - want).norm()
        );
    }

    /// The update must equal the textbook one for an optimal gain.
    #[test]
    fn update_matches_the_textbook_form() {
        use idx::*;
        let mut ekf = Ekf::new(p0(), noise(), 0.01);
        ekf.predict(
            &StepTerms {
                f_n: Vector3::new(0.0, 0.0, -9.8),
                c_nb: Matrix3::identity(),
            },
            0.01,
        );
        let p = ekf.p;
        let mut h = SMatrix::<f64, 3, 15>::zeros();
        h.fixed_view_mut::<3, 3>(0, V)
            .copy_from(&Matrix3::identity());
        let s = h * p * h.transpose() + Matrix3::identity() * 1e-4;
        let k = p * h.transpose() * s.try_inverse().unwrap();
        let want = (Cov::identity() - k * h) * p;
        let v = Vector3::new(0.1, -0.05, 0.02);
        let dx = ekf.zupt(&v, 0.0).unwrap();
        assert!((ekf.p - want).norm() < 1e-12);
        assert!((dx - k * (-v)).norm() < 1e-15);
    }

    /// The smoother's backward step equals the dense `Φᵀ λ`.
    #[test]
    fn transition_transpose_equals_the_dense_product() {
        let f_n = Vector3::new(1.3, -0.4, -9.7);
        let c = *nalgebra::Rotation3::from_euler_angles(0.7, 0.2, -2.5).matrix();
        let dt = 0.004;
        let f = dense_f(&f_n, &c);
        let phi = Cov::identity() + f * dt;
        let lambda = State::from_fn(|i, _| (i as f64 * 0.37).sin());
        let got = Ekf::transition_transpose(&StepTerms { f_n, c_nb: c }, dt, &lambda);
        assert!((got - phi.transpose() * lambda).norm() < 1e-14);
    }

    /// The smoother's forward step equals the dense `Φ x`.
    #[test]
    fn transition_equals_the_dense_product() {
        let f_n = Vector3::new(-0.8, 2.1, -9.9);
        let c = *nalgebra::Rotation3::from_euler_angles(-0.4, 1.1, 0.9).matrix();
        let dt = 0.006;
        let phi = Cov::identity() + dense_f(&f_n, &c) * dt;
        let x = State::from_fn(|i, _| (i as f64 * 0.61).cos());
        let got = Ekf::transition(&StepTerms { f_n, c_nb: c }, dt, &x);
        assert!((got - phi * x).norm() < 1e-14);
    }

    /// A swing's worth of steps: specific force and attitude changing each step.
    fn swing(n: usize) -> Vec<StepTerms> {
        (0..n)
            .map(|k| {
                let x = k as f64 * 0.04;
                StepTerms {
                    f_n: Vector3::new(12.0 * x.sin(), 4.0 * (1.7 * x).cos(), -9.8 + 6.0 * x.cos()),
                    c_nb: *nalgebra::Rotation3::from_euler_angles(0.9 * x, -0.4 + x, 0.3 * x.sin())
                        .matrix(),
                }
            })
            .collect()
    }

    /// Deferred steps, propagated together, give the per-step prediction where their noise
    /// model is exact: velocity and attitude noise, which `Noise` carries through the steps
    /// exactly. Over fewer steps than `MAX_DEFERRED` and over more (settled on the way), and a
    /// lone deferred step to the bit.
    #[test]
    fn deferred_steps_equal_the_per_step_prediction_for_velocity_and_attitude_noise() {
        let q = ProcessNoise {
            vel: 0.08 * 0.08,
            att: 3e-3 * 3e-3,
            accel_bias: 0.0,
            gyro_bias: 0.0,
        };
        let dt = 0.005;
        for n in [1, 7, MAX_DEFERRED as usize + 9, 3 * MAX_DEFERRED as usize] {
            let mut each = Ekf::new(p0(), q, 0.01);
            each.zupt(&Vector3::new(0.01, 0.0, -0.02), 0.0).unwrap();
            let mut deferred = each.clone();
            let mut noise = Noise::default();
            for terms in swing(n) {
                each.predict(&terms, dt);
                deferred.defer(&terms, dt);
                noise += deferred.take_noise().to_noise();
            }
            deferred.settle();
            noise += deferred.take_noise().to_noise();
            let scale = each.p.abs().max();
            let off = (deferred.p - each.p).abs().max();
            if n == 1 {
                assert_eq!(deferred.p, each.p, "a lone step is the prediction");
            }
            assert!(off < 1e-13 * scale, "{n} steps: {off:e} of {scale:e}");
            // The noise reported is all that was added (the attitude's is not carried into
            // anything else, so its sums are the same).
            let total = each.take_noise().to_noise();
            assert!(
                (noise.th - total.th).abs() < 1e-12 * total.th,
                "{n}: {noise:?} {total:?}"
            );
        }
    }

    /// With the bias noise on too (every figure larger than the configuration's), the bias
    /// noise added where the deferred steps end, not carried through their transition, leaves
    /// `P` within about a part in 10⁷ of the per-step prediction over `MAX_DEFERRED` steps of
    /// a vigorous swing (1.3 × 10⁻⁷ of the geometric mean of the two variances when written,
    /// against 2.6 × 10⁻³ over half as many steps when the attitude noise was added at the end
    /// too).
    #[test]
    fn deferred_steps_stay_close_to_the_per_step_prediction_with_all_noise() {
        let q = ProcessNoise {
            vel: 0.08 * 0.08,
            att: 3e-3 * 3e-3,
            accel_bias: 1e-4 * 1e-4,
            gyro_bias: 1e-5 * 1e-5,
        };
        let dt = 0.005;
        let mut each = Ekf::new(p0(), q, 0.01);
        each.zupt(&Vector3::new(0.01, 0.0, -0.02), 0.0).unwrap();
        let mut deferred = each.clone();
        for terms in swing(MAX_DEFERRED as usize) {
            each.predict(&terms, dt);
            deferred.defer(&terms, dt);
        }
        assert_eq!(deferred.pending.steps, 0, "settled at the limit");
        // Entry by entry, against the geometric mean of the two variances (the scale of a
        // covariance between states of different units).
        let mut worst = 0.0f64;
        for i in 0..15 {
            for j in 0..15 {
                let scale = (each.p[(i, i)] * each.p[(j, j)]).sqrt();
                worst = worst.max((deferred.p[(i, j)] - each.p[(i, j)]).abs() / scale);
            }
        }
        assert!(worst < 1e-6, "{worst:e}");
        assert!(worst > 0.0, "the lumped noise does show");
    }

    /// A random covariance: `L Lᵀ` plus a floor, with state scales as different as a walk's
    /// (positions and velocities of order one, biases a thousandth of that).
    fn random_cov(l: &[f64], floor: f64) -> Cov {
        let scale = |i: usize| if i < 9 { 1.0 } else { 1e-3 };
        let l = Cov::from_fn(|i, j| l[i * 15 + j] * scale(i));
        l * l.transpose() + Cov::from_fn(|i, j| if i == j { floor * scale(i) } else { 0.0 })
    }

    proptest! {
        /// The row-combination prediction equals the block form to the bit, on random
        /// covariances and transitions, also when the (θ, θ) block is not exactly symmetric
        /// (the clipped-gyro noise is added to it without mirroring).
        #[test]
        fn prediction_equals_the_block_form_to_the_bit(
            l in proptest::collection::vec(-1.0..1.0f64, 225),
            f in proptest::collection::vec(-30.0..30.0f64, 3),
            e in proptest::collection::vec(-3.0..3.0f64, 3),
            skew_th in proptest::collection::vec(-1e-9..1e-9f64, 3),
            dt in 1e-3..1.0f64,
        ) {
            // Every block of order one and steps longer than a sample's, so that each product's
            // last bit reaches the result: with a walk's scales (biases a thousandth, dt 5 ms)
            // the small terms' rounding is lost in the sums and a changed order goes unseen.
            let l = Cov::from_column_slice(&l);
            let mut p = l * l.transpose() + Cov::identity() * 1e-6;
            for (k, (i, j)) in [(0, 1), (0, 2), (1, 2)].into_iter().enumerate() {
                p[(idx::TH + i, idx::TH + j)] += skew_th[k];
            }
            let terms = StepTerms {
                f_n: Vector3::from_column_slice(&f),
                c_nb: *nalgebra::Rotation3::from_euler_angles(e[0], e[1], e[2]).matrix(),
            };
            let mut fast = Ekf::new(p, noise(), 0.01);
            let mut blocks = fast.clone();
            fast.predict(&terms, dt);
            predict_by_blocks(&mut blocks, &terms, dt);
            for (x, y) in fast.p.iter().zip(blocks.p.iter()) {
                prop_assert_eq!(x.to_bits(), y.to_bits());
            }
        }

        /// The three scalar updates in turn equal the textbook block update with a diagonal R
        /// (gain `K = P Hᵀ S⁻¹`, Joseph `P`, equal for that gain), and the smoother's step back over them equals
        /// `Hᵀ S⁻¹ y + (I − K H)ᵀ λ`, on random states.
        #[test]
        fn sequential_scalar_updates_equal_the_block_update(
            l in proptest::collection::vec(-1.0..1.0f64, 225),
            floor in 1e-6..1.0f64,
            y in proptest::collection::vec(-1.0..1.0f64, 3),
            r in proptest::collection::vec(1e-6..1.0f64, 3),
            lambda in proptest::collection::vec(-10.0..10.0f64, 15),
            zaru in any::<bool>(),
        ) {
            let p = random_cov(&l, floor);
            let y = Vector3::from_column_slice(&y);
            let r = Vector3::from_column_slice(&r);
            let lambda = State::from_column_slice(&lambda);
            let block = if zaru { idx::BG } else { idx::V };
            let mut ekf = Ekf::new(p, noise(), 0.01);
            let u = *ekf.update_block(block, &y, &r, 0.0).unwrap();

            let mut h = SMatrix::<f64, 3, 15>::zeros();
            h.fixed_view_mut::<3, 3>(0, block).copy_from(&Matrix3::identity());
            let rm = Matrix3::from_diagonal(&r);
            let s_inv = (h * p * h.transpose() + rm).try_inverse().unwrap();
            let k = p * h.transpose() * s_inv;
            let ikh = Cov::identity() - k * h;
            let want_p = ikh * p * ikh.transpose() + k * rm * k.transpose();
            let want_dx = k * y;
            let want_lambda = h.transpose() * (s_inv * y) + ikh.transpose() * lambda;
            let got_lambda = Ekf::update_transpose(&u.k, &u.s_inv_y, block, &lambda);

            let close = |a: f64, b: f64| a <= 1e-9 * b.max(1e-300);
            prop_assert!(close((ekf.p - want_p).norm(), want_p.norm()), "P off by {}", (ekf.p - want_p).norm());
            prop_assert!(close((u.dx - want_dx).norm(), want_dx.norm().max(1e-6)), "dx off by {}", (u.dx - want_dx).norm());
            prop_assert!(close((got_lambda - want_lambda).norm(), want_lambda.norm()), "λ off by {}", (got_lambda - want_lambda).norm());
            prop_assert!((ekf.p - ekf.p.transpose()).norm() == 0.0);
        }

        /// The prediction and the update give the same bits from their AVX2 builds, which
        /// `predict` and `update_block` call on a processor that has AVX2 (as this machine's
        /// and CI's do), as from the baseline build.
        #[test]
        fn both_builds_give_the_same_bits(
            l in proptest::collection::vec(-1.0..1.0f64, 225),
            f in proptest::collection::vec(-30.0..30.0f64, 3),
            e in proptest::collection::vec(-3.0..3.0f64, 3),
            dt in 1e-3..1.0f64,
            y in proptest::collection::vec(-1.0..1.0f64, 3),
            r in proptest::collection::vec(1e-6..1.0f64, 3),
            zaru in any::<bool>(),
        ) {
            let terms = StepTerms {
                f_n: Vector3::from_column_slice(&f),
                c_nb: *nalgebra::Rotation3::from_euler_angles(e[0], e[1], e[2]).matrix(),
            };
            let (y, r) = (Vector3::from_column_slice(&y), Vector3::from_column_slice(&r));
            let block = if zaru { idx::BG } else { idx::V };
            let mut dispatched = Ekf::new(random_cov(&l, 1e-6), noise(), 0.01);
            let mut baseline = dispatched.clone();
            dispatched.predict(&terms, dt);
            baseline.predict_columns(&terms, dt);
            let ud = *dispatched.update_block(block, &y, &r, 0.0).unwrap();
            let ub = *baseline.update_columns(block, &y, &r, 0.0).unwrap();
            let bits = |m: &[f64]| m.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            prop_assert_eq!(bits(dispatched.p.as_slice()), bits(baseline.p.as_slice()));
            prop_assert_eq!(bits(ud.dx.as_slice()), bits(ub.dx.as_slice()));
            prop_assert_eq!(bits(ud.k.as_slice()), bits(ub.k.as_slice()));
        }

        /// P stays symmetric positive semi-definite over random predictions and updates.
        #[test]
        fn covariance_stays_symmetric_psd(
            steps in proptest::collection::vec((-20.0..20.0f64, -20.0..20.0f64, -20.0..20.0f64, -3.0..3.0f64, -3.0..3.0f64, -3.0..3.0f64, any::<bool>()), 1..200)
        ) {
            let mut ekf = Ekf::new(p0(), noise(), 0.01);
            for (fx, fy, fz, r, p, y, update) in steps {
                let c = *nalgebra::Rotation3::from_euler_angles(r, p, y).matrix();
                ekf.predict(&StepTerms { f_n: Vector3::new(fx, fy, fz), c_nb: c }, 0.005);
                if update {
                    ekf.zupt(&(Vector3::new(fx, fy, fz) * 0.01), 0.0).unwrap();
                }
                prop_assert!((ekf.p - ekf.p.transpose()).norm() == 0.0);
                let eig = ekf.p.symmetric_eigenvalues();
                let scale = ekf.p.norm();
                prop_assert!(eig.min() > -1e-12 * scale, "min eigenvalue {}", eig.min());
            }
        }
    }
}
