//! The engine's view of a run from outside: particle fields padded to 3 components, so
//! that scenes, the driver and snapshots need not be generic over dimension.
//!
//! A `ParticleState` is both the initial condition a scene builds and the full evolved
//! state a snapshot holds: restarting from it reproduces the run bitwise, because every
//! quantity the next step reads (including the last accelerations and rates) is in it.

/// The simulated region. Non-periodic directions are bounded by walls of fixed particles
/// that the scene places, or open (`gresho` with `params.periodic=0`); `lo`/`hi` then only
/// bound the initial fluid for reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Domain {
    pub lo: [f64; 3],
    pub hi: [f64; 3],
    pub periodic: [bool; 3],
}

impl Domain {
    pub fn size(&self) -> [f64; 3] {
        [
            self.hi[0] - self.lo[0],
            self.hi[1] - self.lo[1],
            self.hi[2] - self.lo[2],
        ]
    }
}

/// Particle fields in structure-of-arrays form, vectors padded with zeros to 3 components.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ParticleState {
    pub id: Vec<u64>,
    pub x: Vec<[f64; 3]>,
    pub v: Vec<[f64; 3]>,
    pub m: Vec<f64>,
    /// Smoothing length; a scene's value is the starting guess of the h-rho iteration.
    pub h: Vec<f64>,
    /// Specific internal energy (for isothermal runs: c_s^2 / (gamma - 1) is not used; u is kept as given).
    pub u: Vec<f64>,
    /// Walls: held fixed, flagged `IsBoundary` in snapshots.
    pub fixed: Vec<bool>,
    /// Per-particle artificial viscosity parameter alpha.
    pub alpha: Vec<f64>,
    /// Magnetic flux density B (units with mu0 = 1). MHD runs only: empty for hydro.
    pub b: Vec<[f64; 3]>,
    /// The evolved divergence-cleaning variable psi / c_h (Tricco, Price & Bate 2016).
    /// MHD runs only: empty for hydro, zero in initial conditions.
    pub psi: Vec<f64>,
    // Derived by the engine; empty in initial conditions.
    pub rho: Vec<f64>,
    pub pressure: Vec<f64>,
    pub omega: Vec<f64>,
    pub div_v: Vec<f64>,
    pub a: Vec<[f64; 3]>,
    /// The rate u is kicked with: du/dt with block steps, its non-adiabatic part with
    /// global ones (`sim`'s module documentation).
    pub du_dt: Vec<f64>,
    /// MHD only: dB/dt and d(psi/c_h)/dt of the last force pass, and div B there.
    pub db_dt: Vec<[f64; 3]>,
    pub dpsi_dt: Vec<f64>,
    pub div_b: Vec<f64>,
    /// MHD only: the artificial resistivity parameter alpha_B for the next step.
    pub alpha_b: Vec<f64>,
    /// Block timesteps only: each particle's next step length (`engine::block`).
    pub dt: Vec<f64>,
    /// Self-gravity only (empty otherwise): the gravitational part of `a` and the
    /// potential phi_a = G sum_b m_b phi_ab, from each particle's last update.
    pub a_grav: Vec<[f64; 3]>,
    pub potential: Vec<f64>,
}

impl ParticleState {
    /// Every field, reordered (the engine's tests hand it shuffled states; the loop
    /// benchmark times the sort on one).
    pub fn permute(&mut self, p: &super::order::Permutation) {
        p.apply(&mut self.id);
        p.apply(&mut self.fixed);
        for f in [
            &mut self.x,
            &mut self.v,
            &mut self.b,
            &mut self.a,
            &mut self.db_dt,
            &mut self.a_grav,
        ] {
            p.apply(f);
        }
        for f in [
            &mut self.m,
            &mut self.h,
            &mut self.u,
            &mut self.alpha,
            &mut self.psi,
            &mut self.rho,
            &mut self.pressure,
            &mut self.omega,
            &mut self.div_v,
            &mut self.du_dt,
            &mut self.dpsi_dt,
            &mut self.div_b,
            &mut self.alpha_b,
            &mut self.dt,
            &mut self.potential,
        ] {
            p.apply(f);
        }
    }
}

impl Totals {
    /// The total energy, e_pot included.
    pub fn energy(&self) -> f64 {
        self.e_kin + self.e_int + self.e_mag + self.e_pot
    }
}

impl ParticleState {
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// Whether particle `i` is held fixed (a wall); a state without flags has none.
    pub fn is_fixed(&self, i: usize) -> bool {
        self.fixed.get(i).copied().unwrap_or(false)
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
}

/// A scene's initial conditions.
#[derive(Debug, Clone)]
pub struct InitialConditions {
    pub dim: u8,
    pub domain: Domain,
    pub particles: ParticleState,
}

/// Everything besides particles that the next step depends on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clock {
    pub t: f64,
    pub step: u64,
    /// The timestep the last force evaluation allows for the next step.
    pub dt_next: f64,
}

/// The divergence error of B, h |div B| / |B|, its mean and maximum.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DivergenceB {
    pub mean: f64,
    pub max: f64,
}

/// h |div B| / |B| over the particles not held fixed whose field is not zero (where |B|
/// vanishes, at points of the Orszag-Tang vortex or outside a field loop, the ratio
/// measures nothing); `None` if there are none. `fixed` may be empty (no walls).
/// Sequential, for the same bits on any thread count.
pub fn divergence_error(
    h: &[f64],
    b: &[[f64; 3]],
    div_b: &[f64],
    fixed: &[bool],
) -> Option<DivergenceB> {
    let (mut sum, mut max, mut count) = (0.0, 0.0f64, 0usize);
    for (i, bi) in b.iter().enumerate() {
        let bmag = super::vec::norm2(bi).sqrt();
        if bmag == 0.0 || fixed.get(i).copied().unwrap_or(false) {
            continue;
        }
        let e = h[i] * div_b[i].abs() / bmag;
        sum += e;
        max = max.max(e);
        count += 1;
    }
    (count > 0).then(|| DivergenceB {
        mean: sum / count as f64,
        max,
    })
}

/// Conserved totals, for diagnostics and conservation checks.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Totals {
    pub e_kin: f64,
    pub e_int: f64,
    /// Magnetic energy sum_a m_a B_a^2 / (2 rho_a); zero for hydro.
    pub e_mag: f64,
    /// Potential energy in the external field, sum_a m_a Phi(x_a) over the particles
    /// not held fixed, plus that of self-gravity, (1/2) sum_a m_a phi_a; zero without
    /// either.
    pub e_pot: f64,
    pub momentum: [f64; 3],
    pub angular_momentum: [f64; 3],
}
