//! Model C's linearization (MODEL.md 4.8) for any parameter set: the second-order matrices
//! M, G, K (coordinates X = [q_a, q_o, q_i, β_x, β_y, ε_p, ε_r]) and E0, E1, E2 (inputs
//! u = [z0, φ0, ψ0]), the first-order form, the 7 outputs of `vocab::layout::SIM_PLATFORM`
//! (θ_b, ϕ_b, z_b, β_x, β_y, q_o, q_i), T(s) in the derivative and the proper form, and poles.
//!
//! Variants ([`Variant`]): the full model, the caged one (β ≡ 0, so k_c and k_k act on
//! nothing) and the tandem limit of 4.10 check 3 (the six single-gyro J_o entries zeroed).
//! With `sensor = "ideal"` the pendulum coordinates are replaced by ε_p = −θ_b, ε_r = −ϕ_b,
//! as Model A does it (its rows dropped, its columns substituted).
//!
//! Air-spring gimbals (`spring_outer`, `spring_inner`) enter as MODEL.md 2.6 linearizes them
//! ([`crate::pneumatic::AirSprings::linear`]): pneumatic springs with closed valves as the
//! stiffness k_θ in place of k_O (k_I) and no compensation; the servo, and pneumatic springs
//! with working valves (τ_v = (τ_in + τ_out)/2), as one (A4) torque state per gimbal
//! ([`ServoAxis`]), which replaces k_O (k_I) and the direct compensation k_c. The first-order
//! form appends those states after [X; Ẋ]; T(s) in the derivative form carries them as the
//! dynamic stiffness [k_c β + k_θ τ_v s q]/(τ_v s + 1).

use nalgebra::{DMatrix, DVector};

use super::params::PlatformParams;
use crate::error::{ReplayError, Result};
use crate::linear::{C64, Poly, try_eigenvalues};
use crate::params::VerticalSensor;
use crate::pneumatic::LinearAir;

/// Coordinate indices of the full 7-coordinate X.
pub const QA: usize = 0;
pub const QO: usize = 1;
pub const QI: usize = 2;
pub const BX: usize = 3;
pub const BY: usize = 4;
pub const EP: usize = 5;
pub const ER: usize = 6;
/// The coordinates' names, in the order of X.
pub const COORDINATES: [&str; 7] = ["q_a", "q_o", "q_i", "beta_x", "beta_y", "eps_p", "eps_r"];
/// Input indices of u.
pub const Z0: usize = 0;
pub const PHI0: usize = 1;
pub const PSI0: usize = 2;
/// The inputs' names, in the order of u.
pub const INPUTS: [&str; 3] = ["z0", "phi0", "psi0"];
/// Output indices, in the order of `vocab::layout::SIM_PLATFORM`.
pub const BED_PITCH: usize = 0;
pub const BED_ROLL: usize = 1;
pub const BED_Z: usize = 2;
pub const BETA_X: usize = 3;
pub const BETA_Y: usize = 4;
pub const OUTER: usize = 5;
pub const INNER: usize = 6;
/// Number of outputs.
pub const N_OUT: usize = 7;

/// Which linear model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// The single-gyro model of 4.8.
    Full,
    /// Gyros caged: β_x = β_y ≡ 0 (their coordinates removed), k_c = k_k = 0.
    Caged,
    /// 4.10 check 3: each gyro a geared tandem of two half gyros, i.e. M o βy, M βy o, M i βx,
    /// M βx i, E2 βx ψ0 and E2 βy φ0 set to zero.
    TandemLimit,
}

/// A gimbal whose air torque M_a is a state (A4): M_a' = (−k_c β − M_a)/τ_v − k_θ q', and
/// M_a acts on q. Indices are positions in [`SecondOrder::coordinates`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoAxis {
    /// The gimbal's coordinate (q_o or q_i).
    pub q: usize,
    /// The precession angle its compensation reads (β_x or β_y); none when caged.
    pub beta: Option<usize>,
    pub k_c: f64,
    pub k_theta: f64,
    pub tau_v_s: f64,
}

/// M Ẍ + G Ẋ + K X + E0 u + E1 u̇ + E2 ü = 0, y = Cy X + Dy u, with the servo gimbals' torques
/// [`ServoAxis`] acting on their coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct SecondOrder {
    /// Which of the 7 coordinates X holds, in order (fewer when caged or ideal).
    pub coordinates: Vec<usize>,
    pub m: DMatrix<f64>,
    pub g: DMatrix<f64>,
    pub k: DMatrix<f64>,
    pub e0: DMatrix<f64>,
    pub e1: DMatrix<f64>,
    pub e2: DMatrix<f64>,
    /// N_OUT × n.
    pub cy: DMatrix<f64>,
    /// N_OUT × 3.
    pub dy: DMatrix<f64>,
    /// The gimbals whose air torque is a state (outer first).
    pub servos: Vec<ServoAxis>,
}

/// The 7-coordinate matrices of the table of 4.8, pendulum sensors, every gyro entry.
fn table(p: &PlatformParams) -> SecondOrder {
    let (sg, cg) = p.gamma0_rad.sin_cos();
    let (la, g, h0) = (p.l_a_m, p.g_m_per_s2, p.h0_m);
    let (h, jo, jpp) = (p.h_n_m_s, p.j_o_kg_m2, p.j_pp_kg_m2);
    let pend_p = p.m_i_kg * p.e_m + p.m_o_kg * p.e_o_m;
    let pend_r = p.m_i_kg * p.e_m;
    let mpl = p.m_p_kg * p.l_p_m;
    let mgl = mpl * g;
    let ms_half = p.m_s() + p.m_a_kg / 2.0;
    let z = |r, c| DMatrix::<f64>::zeros(r, c);
    let (mut m, mut gm, mut k) = (z(7, 7), z(7, 7), z(7, 7));
    let (mut e0, mut e1, mut e2) = (z(7, 3), z(7, 3), z(7, 3));
    // M
    m[(QA, QA)] = p.m_aa();
    m[(QA, QO)] = la * sg * pend_p;
    m[(QO, QA)] = la * sg * pend_p;
    m[(QO, QO)] = p.j_p();
    m[(QI, QI)] = p.j_r();
    for (r, c) in [(QO, BY), (BY, QO), (QI, BX), (BX, QI), (BX, BX), (BY, BY)] {
        m[(r, c)] = jo;
    }
    m[(EP, QA)] = mpl * la * sg;
    m[(EP, QO)] = jpp - mpl * p.z_s_m;
    m[(ER, QI)] = jpp - mpl * p.z_s_m;
    m[(EP, EP)] = jpp;
    m[(ER, ER)] = jpp;
    // G: damping, gyroscopic terms, derivative gains (Model A's way: compensation on β̇,
    // correction on ε̇).
    gm[(QA, QA)] = p.g_aa();
    gm[(QO, QO)] = p.b_o_n_m_s_per_rad;
    gm[(QI, QI)] = p.b_i_n_m_s_per_rad;
    gm[(QO, BX)] = h + p.k_cd_n_m_s_per_rad;
    gm[(QI, BY)] = h + p.k_cd_n_m_s_per_rad;
    gm[(BX, QO)] = -h;
    gm[(BY, QI)] = -h;
    gm[(BX, BX)] = p.b_delta_n_m_s_per_rad;
    gm[(BY, BY)] = p.b_delta_n_m_s_per_rad;
    gm[(BX, EP)] = p.k_kd_n_m_s_per_rad;
    gm[(BY, ER)] = p.k_kd_n_m_s_per_rad;
    gm[(EP, EP)] = p.b_p_n_m_s_per_rad;
    gm[(ER, ER)] = p.b_p_n_m_s_per_rad;
    // K
    k[(QA, QA)] = p.k_aa();
    k[(QO, QO)] = p.k_o_n_m_per_rad + g * pend_p;
    k[(QI, QI)] = p.k_i_n_m_per_rad + g * pend_r;
    k[(QO, BX)] = p.k_c_n_m_per_rad;
    k[(QI, BY)] = p.k_c_n_m_per_rad;
    k[(BX, BX)] = p.k_delta_n_m_per_rad;
    k[(BY, BY)] = p.k_delta_n_m_per_rad;
    k[(BX, EP)] = p.k_k_n_m_per_rad;
    k[(BY, ER)] = p.k_k_n_m_per_rad;
    for (r, c) in [(EP, QO), (EP, EP), (ER, QI), (ER, ER)] {
        k[(r, c)] = mgl;
    }
    // E0, E1, E2
    e0[(QA, PHI0)] = g * la * sg * ms_half;
    e0[(QO, PHI0)] = g * pend_p;
    e0[(QI, PSI0)] = g * pend_r;
    e0[(EP, PHI0)] = mgl;
    e0[(ER, PSI0)] = mgl;
    e1[(BX, PHI0)] = -h;
    e1[(BY, PSI0)] = -h;
    e2[(QA, Z0)] = la * cg * ms_half;
    e2[(QA, PHI0)] = -p.j_a2_kg_m2
        + (p.m_a_kg * la / 4.0) * (la + 2.0 * (p.d_u_m - h0) * sg)
        + la * sg * (p.m_i_kg * (p.e_m - h0) + p.m_o_kg * (p.e_o_m - h0) + p.m_u_kg * (p.c_u_m - h0));
    e2[(QO, PHI0)] = p.j_p() - h0 * pend_p;
    e2[(QI, PSI0)] = p.j_r() - h0 * pend_r;
    e2[(BX, PSI0)] = jo;
    e2[(BY, PHI0)] = jo;
    e2[(EP, PHI0)] = jpp - mpl * (h0 + p.z_s_m);
    e2[(ER, PSI0)] = jpp - mpl * (h0 + p.z_s_m);
    // Outputs
    let mut cy = z(N_OUT, 7);
    let mut dy = z(N_OUT, 3);
    cy[(BED_PITCH, QO)] = 1.0;
    cy[(BED_ROLL, QI)] = 1.0;
    cy[(BED_Z, QA)] = la * cg;
    cy[(BETA_X, BX)] = 1.0;
    cy[(BETA_Y, BY)] = 1.0;
    cy[(OUTER, QO)] = 1.0;
    cy[(INNER, QI)] = 1.0;
    dy[(BED_PITCH, PHI0)] = 1.0;
    dy[(BED_ROLL, PSI0)] = 1.0;
    dy[(BED_Z, Z0)] = 1.0;
    SecondOrder {
        coordinates: (0..7).collect(),
        m,
        g: gm,
        k,
        e0,
        e1,
        e2,
        cy,
        dy,
        servos: Vec::new(),
    }
}

impl SecondOrder {
    /// Model C's linearization (4.8) of `p` in `variant`; `p` is validated first.
    pub fn new(p: &PlatformParams, variant: Variant) -> Result<Self> {
        p.validate()?;
        let mut s = table(p);
        // Air-spring gimbals (MODEL.md 2.6's linearizations), on the 7 coordinates.
        let air = p.air_springs();
        let mut servos = Vec::new();
        for (q, beta, k, spring) in [
            (QO, BX, p.k_o_n_m_per_rad, p.spring_outer),
            (QI, BY, p.k_i_n_m_per_rad, p.spring_inner),
        ] {
            match air.linear(spring, k, p.k_c_n_m_per_rad) {
                LinearAir::Spring { k: k_air, k_c } => {
                    s.k[(q, q)] += k_air - k;
                    s.k[(q, beta)] = k_c;
                }
                LinearAir::Servo { k_theta, tau_v_s } => {
                    s.k[(q, q)] -= k;
                    s.k[(q, beta)] = 0.0;
                    servos.push((q, beta, k_theta, tau_v_s));
                }
            }
        }
        if variant == Variant::TandemLimit {
            for (r, c) in [(QO, BY), (BY, QO), (QI, BX), (BX, QI)] {
                s.m[(r, c)] = 0.0;
            }
            s.e2[(BX, PSI0)] = 0.0;
            s.e2[(BY, PHI0)] = 0.0;
        }
        if p.sensor == VerticalSensor::Ideal {
            // ε_p = −(q_o + φ0), ε_r = −(q_i + ψ0): each ε column moves onto q and u.
            for (eps, q, u) in [(EP, QO, PHI0), (ER, QI, PSI0)] {
                for r in 0..7 {
                    for (mat, ex) in [
                        (&mut s.m, &mut s.e2),
                        (&mut s.g, &mut s.e1),
                        (&mut s.k, &mut s.e0),
                    ] {
                        let v = mat[(r, eps)];
                        mat[(r, q)] -= v;
                        ex[(r, u)] -= v;
                        mat[(r, eps)] = 0.0;
                    }
                }
            }
        }
        let keep: Vec<usize> = (0..7)
            .filter(|&c| !(variant == Variant::Caged && (c == BX || c == BY)))
            .filter(|&c| !(p.sensor == VerticalSensor::Ideal && (c == EP || c == ER)))
            .collect();
        let sq = |a: &DMatrix<f64>| DMatrix::from_fn(keep.len(), keep.len(), |i, j| a[(keep[i], keep[j])]);
        let rows = |a: &DMatrix<f64>| DMatrix::from_fn(keep.len(), a.ncols(), |i, j| a[(keep[i], j)]);
        Ok(SecondOrder {
            m: sq(&s.m),
            g: sq(&s.g),
            k: sq(&s.k),
            e0: rows(&s.e0),
            e1: rows(&s.e1),
            e2: rows(&s.e2),
            cy: DMatrix::from_fn(N_OUT, keep.len(), |i, j| s.cy[(i, keep[j])]),
            dy: s.dy,
            servos: servos
                .iter()
                .filter_map(|&(q, beta, k_theta, tau_v_s)| {
                    Some(ServoAxis {
                        q: keep.iter().position(|&c| c == q)?,
                        beta: keep.iter().position(|&c| c == beta),
                        k_c: p.k_c_n_m_per_rad,
                        k_theta,
                        tau_v_s,
                    })
                })
                .collect(),
            coordinates: keep,
        })
    }

    /// The first-order form's state count: [X; Ẋ] and one torque per servo gimbal.
    pub fn states(&self) -> usize {
        2 * self.m.nrows() + self.servos.len()
    }

    /// K with the servos' static stiffness (M_a = −k_c β at rest): the statics K X = −E0 u.
    pub fn static_stiffness(&self) -> DMatrix<f64> {
        let mut k = self.k.clone();
        for s in &self.servos {
            if let Some(b) = s.beta {
                k[(s.q, b)] += s.k_c;
            }
        }
        k
    }

    /// Where coordinate `c` (e.g. [`QO`]) sits in X, if it is kept.
    pub fn index(&self, c: usize) -> Option<usize> {
        self.coordinates.iter().position(|&k| k == c)
    }

    /// The first-order form; a singular M is refused.
    pub fn first_order(&self) -> Result<FirstOrder> {
        let n = self.m.nrows();
        let lu = self.m.clone().lu();
        let inv = lu.try_inverse().filter(|i| i.iter().all(|v| v.is_finite()));
        let minv = inv.ok_or(ReplayError::SingularMatrix {
            what: "Model C's mass matrix M",
        })?;
        let ns = self.states();
        let mut a = DMatrix::<f64>::zeros(ns, ns);
        a.view_mut((0, n), (n, n)).copy_from(&DMatrix::identity(n, n));
        a.view_mut((n, 0), (n, n)).copy_from(&(-&minv * &self.k));
        a.view_mut((n, n), (n, n)).copy_from(&(-&minv * &self.g));
        for (j, s) in self.servos.iter().enumerate() {
            let m_a = 2 * n + j;
            // M_a acts on q: Ẍ gains M⁻¹ e_q M_a.
            a.view_mut((n, m_a), (n, 1)).copy_from(&minv.column(s.q));
            if let Some(b) = s.beta {
                a[(m_a, b)] = -s.k_c / s.tau_v_s;
            }
            a[(m_a, n + s.q)] = -s.k_theta;
            a[(m_a, m_a)] = -1.0 / s.tau_v_s;
        }
        let bk = |e: &DMatrix<f64>| {
            let mut b = DMatrix::<f64>::zeros(ns, 3);
            b.view_mut((n, 0), (n, 3)).copy_from(&(-&minv * e));
            b
        };
        let mut c = DMatrix::<f64>::zeros(N_OUT, ns);
        c.view_mut((0, 0), (N_OUT, n)).copy_from(&self.cy);
        Ok(FirstOrder {
            b0: bk(&self.e0),
            b1: bk(&self.e1),
            b2: bk(&self.e2),
            a,
            c,
            dy: self.dy.clone(),
        })
    }

    /// T(s) directly from the second-order form: Cy X + Dy with
    /// (M s² + G s + K + the servos' dynamic stiffness) X = −(E0 + s E1 + s² E2).
    pub fn transfer(&self, s: C64) -> Result<DMatrix<C64>> {
        let cx = |a: &DMatrix<f64>| a.map(|v| C64::new(v, 0.0));
        let mut z = cx(&self.m) * (s * s) + cx(&self.g) * s + cx(&self.k);
        let one = C64::new(1.0, 0.0);
        for a in &self.servos {
            let lag = one / (s * a.tau_v_s + one);
            if let Some(b) = a.beta {
                z[(a.q, b)] += lag * a.k_c;
            }
            z[(a.q, a.q)] += lag * s * (a.k_theta * a.tau_v_s);
        }
        let rhs = -(cx(&self.e0) + cx(&self.e1) * s + cx(&self.e2) * (s * s));
        let x = z.lu().solve(&rhs).ok_or(ReplayError::SingularMatrix {
            what: "Model C's dynamic stiffness M s² + G s + K",
        })?;
        Ok(cx(&self.cy) * x + cx(&self.dy))
    }
}

/// x' = A x + B0 u + B1 u̇ + B2 ü, y = C x + Dy u, with x = [X; Ẋ].
#[derive(Debug, Clone, PartialEq)]
pub struct FirstOrder {
    pub a: DMatrix<f64>,
    pub b0: DMatrix<f64>,
    pub b1: DMatrix<f64>,
    pub b2: DMatrix<f64>,
    pub c: DMatrix<f64>,
    pub dy: DMatrix<f64>,
}

/// A proper realization x' = A x + B u, y = C x + D u for the inputs (z0, φ0, ψ0) alone.
#[derive(Debug, Clone, PartialEq)]
pub struct Proper {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub c: DMatrix<f64>,
    pub d: DMatrix<f64>,
}

fn complex(a: &DMatrix<f64>) -> DMatrix<C64> {
    a.map(|v| C64::new(v, 0.0))
}

/// C (sI − A)⁻¹ V.
fn resolvent(a: &DMatrix<f64>, c: &DMatrix<f64>, s: C64, v: &DMatrix<C64>) -> Result<DMatrix<C64>> {
    let n = a.nrows();
    let m = DMatrix::<C64>::identity(n, n) * s - complex(a);
    let x = m.lu().solve(v).ok_or(ReplayError::SingularMatrix {
        what: "sI − A (s is a pole)",
    })?;
    Ok(complex(c) * x)
}

impl FirstOrder {
    /// B = B0 + A B1 + A² B2, D = Dy + C A B2 (C B1 = C B2 = 0).
    pub fn proper(&self) -> Proper {
        let ab2 = &self.a * &self.b2;
        Proper {
            b: &self.b0 + &self.a * &self.b1 + &self.a * &ab2,
            d: &self.dy + &self.c * &ab2,
            a: self.a.clone(),
            c: self.c.clone(),
        }
    }

    /// T(s) = C (sI − A)⁻¹ (B0 + s B1 + s² B2) + Dy (N_OUT × 3).
    pub fn transfer(&self, s: C64) -> Result<DMatrix<C64>> {
        let v = complex(&self.b0) + complex(&self.b1) * s + complex(&self.b2) * (s * s);
        Ok(resolvent(&self.a, &self.c, s, &v)? + complex(&self.dy))
    }

    /// The eigenvalues of A, sorted ([`try_eigenvalues`]).
    pub fn poles(&self) -> Result<Vec<C64>> {
        try_eigenvalues(&self.a)
    }

    /// The eigenvector of A at the pole `lambda`, by one step of inverse iteration.
    pub fn mode_shape(&self, lambda: C64) -> Option<DVector<C64>> {
        let n = self.a.nrows();
        let shift = lambda + C64::new(1e-9 * (1.0 + lambda.norm()), 0.0);
        let m = DMatrix::<C64>::identity(n, n) * shift - complex(&self.a);
        let lu = m.lu();
        let mut x = DVector::<C64>::from_element(n, C64::new(1.0, 0.0));
        for _ in 0..3 {
            x = lu.solve(&x)?;
            let norm = x.norm();
            if !(norm.is_finite() && norm > 0.0) {
                return None;
            }
            x /= C64::new(norm, 0.0);
        }
        Some(x)
    }
}

impl Proper {
    /// T(s) = C (sI − A)⁻¹ B + D (N_OUT × 3).
    pub fn transfer(&self, s: C64) -> Result<DMatrix<C64>> {
        Ok(resolvent(&self.a, &self.c, s, &complex(&self.b))? + complex(&self.d))
    }
}

/// s = i 2π f.
pub fn s_of(f_hz: f64) -> C64 {
    C64::new(0.0, 2.0 * std::f64::consts::PI * f_hz)
}

/// The per-axis stability rule of 4.8: ((k_c + k_k)/H, b/J + b_δ/J_o) for pitch (b_O, J_p)
/// and roll (b_I, J_r); it holds when the first is below the second.
pub fn stability_rule(p: &PlatformParams) -> [(f64, f64); 2] {
    let lhs = (p.k_c_n_m_per_rad + p.k_k_n_m_per_rad) / p.h_n_m_s;
    let bd = p.b_delta_n_m_s_per_rad / p.j_o_kg_m2;
    [
        (lhs, p.b_o_n_m_s_per_rad / p.j_p() + bd),
        (lhs, p.b_i_n_m_s_per_rad / p.j_r() + bd),
    ]
}

/// The vertical suspension alone: (f_z [Hz], ζ_z) of M_aa s² + G_aa s + K_aa.
pub fn vertical_mode(p: &PlatformParams) -> (f64, f64) {
    let (m, g, k) = (p.m_aa(), p.g_aa(), p.k_aa());
    (
        (k / m).sqrt() / (2.0 * std::f64::consts::PI),
        g / (2.0 * (k * m).sqrt()),
    )
}

// ---------------------------------------------------------------- for `replay tune`

/// The poles of the full 14-state model (`tune::Plant::Platform`).
pub fn poles(p: &PlatformParams) -> Result<Vec<C64>> {
    SecondOrder::new(p, Variant::Full)?.first_order()?.poles()
}

/// det(M s² + G s + K) = det(M) · Π (s − λ) over the poles λ: the characteristic polynomial
/// for the Routh table and the Hurwitz determinants, built from the eigenvalues (so those
/// checks restate the eigenvalues' verdict, they are not independent of it).
pub fn characteristic(p: &PlatformParams) -> Result<Poly> {
    let so = SecondOrder::new(p, Variant::Full)?;
    let lambdas = so.first_order()?.poles()?;
    let mut c = vec![C64::new(1.0, 0.0)];
    for l in &lambdas {
        // c(s) · (s − λ), coefficients from the constant term up.
        let mut next = vec![C64::new(0.0, 0.0); c.len() + 1];
        for (i, &a) in c.iter().enumerate() {
            next[i + 1] += a;
            next[i] -= a * l;
        }
        c = next;
    }
    let det = so.m.determinant();
    Ok(Poly(c.iter().map(|v| v.re * det).collect()))
}

/// The larger of the direct pitch and roll transmissions θ_b/φ0 and ϕ_b/ψ0 at f (the one
/// `replay tune` minimizes; equal for a symmetric set).
pub fn direct_transmissibility(p: &PlatformParams, f_hz: f64) -> Result<C64> {
    let t = SecondOrder::new(p, Variant::Full)?.transfer(s_of(f_hz))?;
    let (pitch, roll) = (t[(BED_PITCH, PHI0)], t[(BED_ROLL, PSI0)]);
    Ok(if pitch.norm() >= roll.norm() { pitch } else { roll })
}

/// The static precession β_x under a constant base pitch `tilt_rad` (K X = −E0 u).
pub fn static_precession(p: &PlatformParams, tilt_rad: f64) -> Option<f64> {
    let so = SecondOrder::new(p, Variant::Full).ok()?;
    let rhs = -(so.e0.column(PHI0) * tilt_rad);
    let x = so.static_stiffness().lu().solve(&rhs)?;
    so.index(BX).map(|i| x[i])
}
