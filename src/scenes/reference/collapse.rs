//! A 1D spherically symmetric Lagrangian hydro solver with self-gravity: the reference
//! of `evrard` (the adiabatic collapse of a cold gas sphere, Evrard 1988).
//!
//! Staggered mesh in mass: N equal-mass shells between interfaces r_0 = 0 < r_1 < ... <
//! r_N, velocities at the interfaces, density and specific energy per shell
//! (Richtmyer & Morton 1967, ch. 12; Bowers & Wilson 1991, ch. 4):
//! ```text
//! rho_j       = dm_j / (4 pi / 3 (r_{j+1}^3 - r_j^3))
//! du_i/dt     = -4 pi r_i^2 (p_j + q_j - p_{j-1} - q_{j-1}) / dm_i - G m(r_i) / r_i^2
//! de_j/dt     = -(p_j + q_j) dV_j/dt / dm_j,     dV_j/dt = 4 pi (r_{j+1}^2 u_{j+1} - r_j^2 u_j)
//! q_j         = rho_j (C_2 du^2 + C_1 c_s |du|)  where du = u_{j+1} - u_j < 0, else 0
//! ```
//! with dm_i the interface's mass (half of each shell beside it), m(r_i) the mass within
//! it, no pressure outside the sphere, and the artificial viscosity q of von Neumann &
//! Richtmyer (1950) with a linear term. The gravitational energy is exact for shells:
//! -G sum_j m(r_{j+1/2}) dm_j / r at each shell's midpoint radius is replaced by the
//! interface form sum_i G m_i dm_i / r_i, whose gradient the momentum equation is.
//! Kick-drift-kick in time; the energy update takes p at the step's mid-point (the new p
//! solved in closed form for an ideal gas), which conserves the total to the step's
//! order. Steps: C_cfl min_j dr_j / (c_s,j + 2 |du_j|) and sqrt of dr / |a|.
//!
//! **Depends on**: nothing.

use std::f64::consts::PI;

/// The Courant factor of the steps.
const CFL: f64 = 0.25;
/// von Neumann-Richtmyer's quadratic coefficient and the linear one.
const Q_QUADRATIC: f64 = 2.0;
const Q_LINEAR: f64 = 0.25;

/// A spherical gas: the state of the solver.
#[derive(Debug, Clone)]
pub struct Collapse {
    gamma: f64,
    g: f64,
    /// Interface radii and velocities (N + 1 each).
    r: Vec<f64>,
    u: Vec<f64>,
    /// Shell masses and specific internal energies (N each).
    dm: Vec<f64>,
    e: Vec<f64>,
    /// The mass within each interface.
    m_in: Vec<f64>,
    pub t: f64,
}

/// The profiles at one time, per shell, in increasing radius.
#[derive(Debug, Clone, Default)]
pub struct Profile {
    /// Shell midpoints (the radius halving the shell's volume).
    pub r: Vec<f64>,
    pub rho: Vec<f64>,
    /// Radial velocity (the mean of the shell's interfaces).
    pub v: Vec<f64>,
    /// The entropy function A = P / rho^gamma.
    pub entropy: Vec<f64>,
}

impl Profile {
    /// (rho, v, A) at radius r, linear between shell midpoints (the end values outside).
    pub fn at(&self, r: f64) -> (f64, f64, f64) {
        let n = self.r.len();
        let k = self.r.partition_point(|&x| x < r);
        if k == 0 || k == n {
            let j = if k == 0 { 0 } else { n - 1 };
            return (self.rho[j], self.v[j], self.entropy[j]);
        }
        let w = (r - self.r[k - 1]) / (self.r[k] - self.r[k - 1]);
        let lerp = |f: &[f64]| f[k - 1] + w * (f[k] - f[k - 1]);
        (lerp(&self.rho), lerp(&self.v), lerp(&self.entropy))
    }
}

/// Energies of the solver's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Energies {
    pub kinetic: f64,
    pub internal: f64,
    pub potential: f64,
}

impl Energies {
    pub fn total(&self) -> f64 {
        self.kinetic + self.internal + self.potential
    }
}

impl Collapse {
    /// N equal-mass shells of a sphere of mass `mass` and radius `radius` at rest, with
    /// enclosed-mass fraction `fraction(r / R)` (increasing, 0 to 1) and specific energy
    /// `e(r)` at each shell's midpoint.
    pub fn new(
        n: usize,
        mass: f64,
        radius: f64,
        gamma: f64,
        g: f64,
        inverse_fraction: impl Fn(f64) -> f64,
        e: impl Fn(f64) -> f64,
    ) -> Self {
        let r: Vec<f64> = (0..=n)
            .map(|i| radius * inverse_fraction(i as f64 / n as f64))
            .collect();
        let dm = vec![mass / n as f64; n];
        let m_in = (0..=n).map(|i| mass * i as f64 / n as f64).collect();
        let mut s = Collapse {
            gamma,
            g,
            u: vec![0.0; n + 1],
            e: Vec::new(),
            r,
            dm,
            m_in,
            t: 0.0,
        };
        s.e = (0..n).map(|j| e(s.midpoint(j))).collect();
        s
    }

    fn midpoint(&self, j: usize) -> f64 {
        (0.5 * (self.r[j].powi(3) + self.r[j + 1].powi(3))).cbrt()
    }

    fn volume(&self, j: usize) -> f64 {
        4.0 / 3.0 * PI * (self.r[j + 1].powi(3) - self.r[j].powi(3))
    }

    /// Density, pressure and viscous pressure of shell j.
    fn shell(&self, j: usize) -> (f64, f64, f64) {
        let rho = self.dm[j] / self.volume(j);
        let p = (self.gamma - 1.0) * rho * self.e[j];
        let du = self.u[j + 1] - self.u[j];
        let q = if du < 0.0 {
            let cs = (self.gamma * p / rho).sqrt();
            rho * (Q_QUADRATIC * du * du + Q_LINEAR * cs * du.abs())
        } else {
            0.0
        };
        (rho, p, q)
    }

    /// The interfaces' accelerations (the centre's is zero).
    fn accelerations(&self, out: &mut [f64]) {
        let n = self.dm.len();
        let pq: Vec<f64> = (0..n)
            .map(|j| {
                let (_, p, q) = self.shell(j);
                p + q
            })
            .collect();
        out[0] = 0.0;
        for i in 1..=n {
            let inner = pq[i - 1];
            let outer = if i < n { pq[i] } else { 0.0 };
            let dm_i = 0.5 * (self.dm[i - 1] + if i < n { self.dm[i] } else { 0.0 });
            let r = self.r[i];
            out[i] = -4.0 * PI * r * r * (outer - inner) / dm_i - self.g * self.m_in[i] / (r * r);
        }
    }

    fn timestep(&self, acc: &[f64]) -> f64 {
        let mut dt = f64::INFINITY;
        for j in 0..self.dm.len() {
            let (rho, p, _) = self.shell(j);
            let cs = (self.gamma * p / rho).sqrt();
            let dr = self.r[j + 1] - self.r[j];
            let du = (self.u[j + 1] - self.u[j]).abs();
            dt = dt.min(CFL * dr / (cs + 2.0 * du + 1e-300));
            let a = acc[j + 1].abs().max(1e-300);
            dt = dt.min(CFL * (dr / a).sqrt());
        }
        dt
    }

    /// Advances to time `t_end` (kick-drift-kick).
    pub fn run_to(&mut self, t_end: f64) {
        let n = self.dm.len();
        let mut acc = vec![0.0; n + 1];
        self.accelerations(&mut acc);
        while self.t < t_end {
            let dt = self.timestep(&acc).min(t_end - self.t);
            for i in 1..=n {
                self.u[i] += 0.5 * dt * acc[i];
            }
            let before: Vec<(f64, f64, f64)> = (0..n)
                .map(|j| {
                    let (_, p, q) = self.shell(j);
                    (self.volume(j), p, q)
                })
                .collect();
            for i in 1..=n {
                self.r[i] += dt * self.u[i];
            }
            for (j, &(v0, p0, q)) in before.iter().enumerate() {
                // e1 = e0 - ((p0 + p1) / 2 + q) dV / dm, with p1 = (gamma - 1) e1 dm / V1.
                let (v1, dm) = (self.volume(j), self.dm[j]);
                let dv = v1 - v0;
                let k = 0.5 * (self.gamma - 1.0) * dv / v1;
                self.e[j] = (self.e[j] - (0.5 * p0 + q) * dv / dm) / (1.0 + k);
            }
            self.accelerations(&mut acc);
            for i in 1..=n {
                self.u[i] += 0.5 * dt * acc[i];
            }
            self.t += dt;
        }
    }

    pub fn energies(&self) -> Energies {
        let n = self.dm.len();
        let mut e = Energies {
            kinetic: 0.0,
            internal: 0.0,
            potential: 0.0,
        };
        for j in 0..n {
            e.internal += self.dm[j] * self.e[j];
        }
        for i in 1..=n {
            let dm_i = 0.5 * (self.dm[i - 1] + if i < n { self.dm[i] } else { 0.0 });
            e.kinetic += 0.5 * dm_i * self.u[i] * self.u[i];
            // -G int m(r) dm / r, by interfaces.
            e.potential -= self.g * self.m_in[i] * dm_i / self.r[i];
        }
        e
    }

    pub fn profile(&self) -> Profile {
        let n = self.dm.len();
        let mut p = Profile::default();
        for j in 0..n {
            let (rho, pressure, _) = self.shell(j);
            p.r.push(self.midpoint(j));
            p.rho.push(rho);
            p.v.push(0.5 * (self.u[j] + self.u[j + 1]));
            p.entropy.push(pressure / rho.powf(self.gamma));
        }
        p
    }
}

/// The Evrard (1988) collapse with G = M = R = 1: rho = 1 / (2 pi r), mass within r
/// r^2, u = 0.05, gamma 5/3, in `n` shells, at time t.
pub fn evrard(n: usize, t: f64) -> (Profile, Energies, Energies) {
    let mut c = Collapse::new(n, 1.0, 1.0, 5.0 / 3.0, 1.0, f64::sqrt, |_| 0.05);
    let start = c.energies();
    c.run_to(t);
    (c.profile(), start, c.energies())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Mean |log10 rho| difference, mean |v| difference and mean |log10 A| difference of
    /// profile a against b, over a's shells.
    fn difference(a: &Profile, b: &Profile) -> (f64, f64, f64) {
        let n = a.r.len() as f64;
        let mut d = (0.0, 0.0, 0.0);
        for j in 0..a.r.len() {
            let (rho, v, s) = b.at(a.r[j]);
            d.0 += (a.rho[j] / rho).log10().abs() / n;
            d.1 += (a.v[j] - v).abs() / n;
            d.2 += (a.entropy[j] / s).log10().abs() / n;
        }
        d
    }

    /// Before any shock, a uniform cold sphere falls as pressureless dust would:
    /// the outer radius reaches zero at the free-fall time pi / 2 sqrt(R^3 / 2 G M).
    #[test]
    fn a_cold_uniform_sphere_falls_freely() {
        let mut c = Collapse::new(200, 1.0, 1.0, 5.0 / 3.0, 1.0, f64::cbrt, |_| 1e-8);
        let t_ff = PI / 2.0 * (1.0f64 / 2.0).sqrt();
        c.run_to(0.5 * t_ff);
        // r(t) from the cycloid: t = sqrt(R^3 / 2GM) (eta + sin eta cos eta), r = R cos^2.
        let target = 0.5 * t_ff / (0.5f64).sqrt();
        let (mut lo, mut hi) = (0.0, PI / 2.0);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if mid + mid.sin() * mid.cos() < target {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let r_exact = lo.cos().powi(2);
        let r = c.r[200];
        assert!((r - r_exact).abs() < 1e-3, "{r} vs {r_exact}");
    }

    /// Energy is conserved through the bounce, and the profiles at t = 0.8 change
    /// little from 1,000 to 2,000 shells (less than from 500 to 1,000): converged.
    #[test]
    fn the_evrard_collapse_conserves_energy_and_converges() {
        let (p500, ..) = evrard(500, 0.8);
        let (p1000, e0, e1) = evrard(1000, 0.8);
        let (p2000, ..) = evrard(2000, 0.8);
        let drift = (e1.total() - e0.total()).abs() / e0.total().abs();
        println!("energy drift {drift:e}");
        assert!(drift < 5e-3, "energy drift {drift:e}");
        let coarse = difference(&p500, &p2000);
        let fine = difference(&p1000, &p2000);
        println!("500 vs 2000: {coarse:?}; 1000 vs 2000: {fine:?}");
        assert!(fine.0 < coarse.0 && fine.1 < coarse.1 && fine.2 < coarse.2);
        assert!(fine.0 < 0.01 && fine.1 < 0.01 && fine.2 < 0.02, "{fine:?}");
    }
}
