//! Equations of state, chosen once per run as a type so the loops carry no branch on it.

/// P(rho, u) and the sound speed; `EVOLVES_U` says whether u has an equation of its own.
pub trait Eos: Copy + Send + Sync + 'static {
    const EVOLVES_U: bool;
    fn pressure(&self, rho: f64, u: f64) -> f64;
    fn sound_speed(&self, rho: f64, u: f64) -> f64;
    /// u(rho_new) / u(rho_old) along an adiabat (at fixed entropy), for a density ratio
    /// rho_new / rho_old: the solution of du/dt = (P / rho^2) d rho/dt.
    fn adiabat(&self, rho_ratio: f64) -> f64;
}

/// Ideal gas: P = (gamma - 1) rho u, c_s = sqrt(gamma P / rho).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Adiabatic {
    pub gamma: f64,
}

impl Eos for Adiabatic {
    const EVOLVES_U: bool = true;

    #[inline(always)]
    fn pressure(&self, rho: f64, u: f64) -> f64 {
        (self.gamma - 1.0) * rho * u
    }

    #[inline(always)]
    fn sound_speed(&self, _rho: f64, u: f64) -> f64 {
        (self.gamma * (self.gamma - 1.0) * u).max(0.0).sqrt()
    }

    /// u ~ rho^(gamma - 1) at fixed entropy.
    #[inline(always)]
    fn adiabat(&self, rho_ratio: f64) -> f64 {
        rho_ratio.powf(self.gamma - 1.0)
    }
}

/// Isothermal: P = c_s^2 rho; u is carried but not evolved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Isothermal {
    pub cs: f64,
}

impl Eos for Isothermal {
    const EVOLVES_U: bool = false;

    #[inline(always)]
    fn pressure(&self, rho: f64, _u: f64) -> f64 {
        self.cs * self.cs * rho
    }

    #[inline(always)]
    fn sound_speed(&self, _rho: f64, _u: f64) -> f64 {
        self.cs
    }

    /// u is not evolved.
    #[inline(always)]
    fn adiabat(&self, _rho_ratio: f64) -> f64 {
        1.0
    }
}
