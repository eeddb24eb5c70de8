//! Pairwise hydrodynamics: what neighbour b adds to particle a's acceleration and energy
//! rate. Pure functions; the loop in `forces/mod.rs` decides who meets whom.
//!
//! Equations (Price 2012, JCP 231, 759, "P12"; Price et al. 2018, PASA 35, e031, "Ph18"):
//!
//! ```text
//! momentum with grad-h terms (P12 eq. 35, Ph18 eq. 34):
//!   dv_a/dt = -sum_b m_b [ (P_a + q_a)/(Omega_a rho_a^2) grad W_ab(h_a)
//!                        + (P_b + q_b)/(Omega_b rho_b^2) grad W_ab(h_b) ]
//! artificial viscosity, signal-velocity form (Monaghan 1997; Ph18 eqs. 39-40):
//!   q_a = -1/2 rho_a v_sig,a (v_ab . r_ab) for approaching pairs, else 0
//!   v_sig,a = alpha_a c_s,a + beta |v_ab . r_ab|
//! energy, the matching P dV work plus viscous heating (P12 eq. 36; Ph18 eq. 35):
//!   du_a/dt = (P_a + q_a)/(Omega_a rho_a^2) sum_b m_b v_ab . grad W_ab(h_a)
//! artificial conductivity (Price 2008; Ph18 eq. 41), v_sig,u = sqrt(|P_a - P_b| / rho_ab):
//!   du_a/dt += sum_b m_b alpha_u v_sig,u (u_a - u_b)
//!              * 1/2 [F_ab(h_a)/(Omega_a rho_a) + F_ab(h_b)/(Omega_b rho_b)]
//! ```
//!
//! Every pair term is antisymmetric in (a, b), so momentum and energy are conserved to
//! round-off whatever the gather order.

use crate::engine::density::KernelScale;

/// Per-particle inputs of the force pass, packed so that a neighbour is one read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceIn<const D: usize> {
    pub x: [f64; D],
    pub v: [f64; D],
    pub m: f64,
    pub h: f64,
    pub rho: f64,
    pub pressure: f64,
    pub cs: f64,
    pub u: f64,
    pub alpha: f64,
    /// 1 / (Omega rho^2), the grad-h weight of the momentum equation.
    pub inv_omega_rho2: f64,
    /// 1/h and sigma/h^d, taken once per particle rather than once per pair.
    pub scale: KernelScale,
}

impl<const D: usize> Default for ForceIn<D> {
    fn default() -> Self {
        ForceIn {
            x: [0.0; D],
            v: [0.0; D],
            m: 0.0,
            h: 0.0,
            rho: 0.0,
            pressure: 0.0,
            cs: 0.0,
            u: 0.0,
            alpha: 0.0,
            inv_omega_rho2: 0.0,
            scale: KernelScale::default(),
        }
    }
}

/// Geometry of one pair: the separation and both kernel gradients' radial parts.
#[derive(Debug, Clone, Copy)]
pub struct Pair<const D: usize> {
    /// Unit vector from b to a.
    pub rhat: [f64; D],
    /// dW/dr at h_a and at h_b (F_ab(h) in Ph18 notation, times the kernel normalisation).
    pub f_a: f64,
    pub f_b: f64,
}

/// Constants of the dissipation terms, fixed for a run.
#[derive(Debug, Clone, Copy)]
pub struct Dissipation {
    pub beta: f64,
    pub alpha_u: f64,
}

/// What one neighbour adds to particle a.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceTerm<const D: usize> {
    pub dv_dt: [f64; D],
    pub du_dt: f64,
    /// Signal speed of the pair for the Courant condition.
    pub v_sig: f64,
}

/// The viscous pressure q_a of Ph18 eq. 39 for one pair (zero for receding pairs).
#[inline(always)]
pub fn viscous_pressure(rho: f64, alpha: f64, cs: f64, beta: f64, vdotr: f64) -> f64 {
    if vdotr < 0.0 {
        -0.5 * rho * (alpha * cs + beta * vdotr.abs()) * vdotr
    } else {
        0.0
    }
}

/// Conductivity signal speed for non-gravitating flows, Price 2008 / Ph18 eq. 41.
#[inline(always)]
pub fn conductivity_signal_speed<const D: usize>(a: &ForceIn<D>, b: &ForceIn<D>) -> f64 {
    ((a.pressure - b.pressure).abs() / (0.5 * (a.rho + b.rho))).sqrt()
}

/// The whole hydrodynamic pair interaction. `COND` compiles conductivity in or out.
#[inline(always)]
pub fn force_pair<const D: usize, const COND: bool>(
    a: &ForceIn<D>,
    b: &ForceIn<D>,
    g: &Pair<D>,
    diss: &Dissipation,
) -> ForceTerm<D> {
    let vab: [f64; D] = std::array::from_fn(|k| a.v[k] - b.v[k]);
    let vdotr = super::super::vec::dot(&vab, &g.rhat);
    let q_a = viscous_pressure(a.rho, a.alpha, a.cs, diss.beta, vdotr);
    let q_b = viscous_pressure(b.rho, b.alpha, b.cs, diss.beta, vdotr);
    let wa = (a.pressure + q_a) * a.inv_omega_rho2 * g.f_a;
    let wb = (b.pressure + q_b) * b.inv_omega_rho2 * g.f_b;
    let coef = -b.m * (wa + wb);
    let mut du_dt = b.m * wa * vdotr;
    if COND {
        // 1/(Omega rho) = rho / (Omega rho^2)
        let avg = 0.5 * (g.f_a * a.inv_omega_rho2 * a.rho + g.f_b * b.inv_omega_rho2 * b.rho);
        du_dt += b.m * diss.alpha_u * conductivity_signal_speed(a, b) * (a.u - b.u) * avg;
    }
    ForceTerm {
        dv_dt: g.rhat.map(|r| coef * r),
        du_dt,
        v_sig: a.cs.max(b.cs) + 2.0 * (-vdotr).max(0.0),
    }
}
