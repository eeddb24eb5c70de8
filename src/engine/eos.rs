//! Equations of state. They are evaluated per particle, outside the pair loops, so the
//! run's one is a value chosen at run time ([`Eos`]) rather than a type: a branch per
//! particle costs nothing the loops can measure, and the engine is compiled once for both.

/// The run's equation of state: P(rho, u), the sound speed and the adiabat.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Eos {
    Adiabatic(Adiabatic),
    Isothermal(Isothermal),
}

impl Eos {
    /// Whether u has an equation of its own (adiabatic) or is only carried (isothermal).
    #[inline(always)]
    pub fn evolves_u(&self) -> bool {
        matches!(self, Eos::Adiabatic(_))
    }

    #[inline(always)]
    pub fn pressure(&self, rho: f64, u: f64) -> f64 {
        match self {
            Eos::Adiabatic(e) => e.pressure(rho, u),
            Eos::Isothermal(e) => e.pressure(rho),
        }
    }

    #[inline(always)]
    pub fn sound_speed(&self, _rho: f64, u: f64) -> f64 {
        match self {
            Eos::Adiabatic(e) => e.sound_speed(u),
            Eos::Isothermal(e) => e.cs,
        }
    }

    /// u(rho_new) / u(rho_old) along an adiabat (at fixed entropy), for a density ratio
    /// rho_new / rho_old: the solution of du/dt = (P / rho^2) d rho/dt; 1 where u is not
    /// evolved.
    #[inline(always)]
    pub fn adiabat(&self, rho_ratio: f64) -> f64 {
        match self {
            Eos::Adiabatic(e) => e.adiabat(rho_ratio),
            Eos::Isothermal(_) => 1.0,
        }
    }
}

impl From<Adiabatic> for Eos {
    fn from(e: Adiabatic) -> Self {
        Eos::Adiabatic(e)
    }
}

impl From<Isothermal> for Eos {
    fn from(e: Isothermal) -> Self {
        Eos::Isothermal(e)
    }
}

/// Ideal gas: P = (gamma - 1) rho u, c_s = sqrt(gamma P / rho).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Adiabatic {
    pub gamma: f64,
}

impl Adiabatic {
    #[inline(always)]
    pub fn pressure(&self, rho: f64, u: f64) -> f64 {
        (self.gamma - 1.0) * rho * u
    }

    #[inline(always)]
    pub fn sound_speed(&self, u: f64) -> f64 {
        (self.gamma * (self.gamma - 1.0) * u).max(0.0).sqrt()
    }

    /// u ~ rho^(gamma - 1) at fixed entropy.
    #[inline(always)]
    pub fn adiabat(&self, rho_ratio: f64) -> f64 {
        rho_ratio.powf(self.gamma - 1.0)
    }
}

/// Isothermal: P = c_s^2 rho; u is carried but not evolved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Isothermal {
    pub cs: f64,
}

impl Isothermal {
    #[inline(always)]
    pub fn pressure(&self, rho: f64) -> f64 {
        self.cs * self.cs * rho
    }
}
