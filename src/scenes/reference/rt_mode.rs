//! The fastest-growing linear Rayleigh-Taylor mode of a hydrostatic, compressible
//! atmosphere between two walls, for adiabatic perturbations (Chandrasekhar 1961, ch. X,
//! without the incompressible limit).
//!
//! For a displacement xi ~ e^(ikx + sigma t) of a state rho(y), P(y) with P' = -g rho
//! (gravity g pointing down, -y), the x-momentum gives xi_x = -ik p / (rho sigma^2), and
//! the y-momentum and the adiabatic Eulerian pressure perturbation p close the system
//!
//! ```text
//!   d xi_y / dy = (rho g xi_y - p (1 + gamma P k^2 / (rho sigma^2))) / (gamma P)
//!   d p / dy    = -rho sigma^2 xi_y + g rho D + g rho' xi_y,   D = (rho g xi_y - p) / (gamma P)
//! ```
//!
//! with D = div xi and xi_y = 0 at both walls. The equations hold sigma^2 only, so from a
//! velocity sigma xi with no displacement the mode's velocity grows as cosh(sigma t). The
//! growth rate is found by shooting: xi_y(H) from xi_y(0) = 0, p(0) = 1 is negative for
//! large sigma and first changes sign at the fastest mode, which has no node.

/// Integration steps across the layer (classical Runge-Kutta).
const STEPS: usize = 4000;
/// Steps of the downward scan for the sign change, and the factor of each.
const SCAN_STEPS: usize = 400;
const SCAN_FACTOR: f64 = 0.98;
/// Bisections of the bracketed growth rate: 2^-60 of the bracket.
const BISECTIONS: usize = 60;

/// A hydrostatic atmosphere on [0, `height`] and the mode's wavenumber.
pub struct Atmosphere<'a> {
    pub density: &'a dyn Fn(f64) -> f64,
    pub density_slope: &'a dyn Fn(f64) -> f64,
    pub pressure: &'a dyn Fn(f64) -> f64,
    pub gamma: f64,
    /// Gravity's magnitude, pointing down (-y).
    pub g: f64,
    pub k: f64,
    pub height: f64,
}

/// A linear mode: its growth rate and, on the integration grid, its vertical velocity
/// profile (peak 1) and the horizontal one that goes with it.
#[derive(Debug, Clone)]
pub struct Mode {
    pub growth_rate: f64,
    height: f64,
    vy: Vec<f64>,
    vx: Vec<f64>,
}

impl Atmosphere<'_> {
    /// (xi_y, p) across the layer for growth rate `sigma`, at the grid's STEPS + 1 points.
    fn shoot(&self, sigma: f64, steps: usize) -> Vec<[f64; 2]> {
        let s2 = sigma * sigma;
        let rhs = |y: f64, [xi, p]: [f64; 2]| -> [f64; 2] {
            let (rho, gp) = ((self.density)(y), self.gamma * (self.pressure)(y));
            let d = (rho * self.g * xi - p) / gp;
            let dxi = (rho * self.g * xi - p * (1.0 + gp * self.k * self.k / (rho * s2))) / gp;
            let dp = -rho * s2 * xi + self.g * rho * d + self.g * (self.density_slope)(y) * xi;
            [dxi, dp]
        };
        let dy = self.height / steps as f64;
        let mut out = Vec::with_capacity(steps + 1);
        let mut s = [0.0, 1.0];
        out.push(s);
        for i in 0..steps {
            let y = i as f64 * dy;
            let step = |a: [f64; 2], b: [f64; 2], f: f64| [a[0] + f * b[0], a[1] + f * b[1]];
            let k1 = rhs(y, s);
            let k2 = rhs(y + dy / 2.0, step(s, k1, dy / 2.0));
            let k3 = rhs(y + dy / 2.0, step(s, k2, dy / 2.0));
            let k4 = rhs(y + dy, step(s, k3, dy));
            for c in 0..2 {
                s[c] += dy / 6.0 * (k1[c] + 2.0 * k2[c] + 2.0 * k3[c] + k4[c]);
            }
            out.push(s);
        }
        out
    }

    /// The fastest-growing mode, or `None` if none grows faster than the scan reaches
    /// (a stable atmosphere).
    pub fn fastest(&self) -> Option<Mode> {
        self.fastest_on(STEPS)
    }

    fn fastest_on(&self, steps: usize) -> Option<Mode> {
        // xi_y(H) has one sign above every growing mode; the fastest is its first change.
        let fast = |sigma: f64| self.shoot(sigma, steps)[steps][0] < 0.0;
        // Above any growth the atmosphere can have: sqrt(g k) bounds the interface's,
        // and the layers' Brunt-Vaisala rates here are far below it.
        let mut hi = 4.0 * (self.g * self.k).sqrt();
        if !fast(hi) {
            return None;
        }
        let mut lo = hi;
        for _ in 0..SCAN_STEPS {
            lo *= SCAN_FACTOR;
            if !fast(lo) {
                break;
            }
            hi = lo;
        }
        if fast(lo) {
            return None;
        }
        for _ in 0..BISECTIONS {
            let mid = 0.5 * (lo + hi);
            if fast(mid) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        let sigma = 0.5 * (lo + hi);
        let profile = self.shoot(sigma, steps);
        // The signed value of largest magnitude, so that the peak is +1.
        let peak = profile
            .iter()
            .map(|s| s[0])
            .fold(0.0f64, |m, v| if v.abs() > m.abs() { v } else { m });
        let dy = self.height / steps as f64;
        let vx = profile
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let rho = (self.density)(i as f64 * dy);
                self.k * s[1] / (rho * sigma * sigma) / peak
            })
            .collect();
        Some(Mode {
            growth_rate: sigma,
            height: self.height,
            vy: profile.iter().map(|s| s[0] / peak).collect(),
            vx,
        })
    }
}

impl Mode {
    /// The mode's velocity at (x, y) for peak vertical velocity `amplitude`:
    /// v_y = A w(y) cos(kx), v_x = A u(y) sin(kx); zero outside the layer.
    pub fn velocity(&self, k: f64, x: [f64; 2], amplitude: f64) -> [f64; 2] {
        let (sin, cos) = (k * x[0]).sin_cos();
        [
            amplitude * interpolate(&self.vx, x[1] / self.height) * sin,
            amplitude * interpolate(&self.vy, x[1] / self.height) * cos,
        ]
    }

    /// The vertical velocity profile w(y), peak 1.
    pub fn w(&self, y: f64) -> f64 {
        interpolate(&self.vy, y / self.height)
    }
}

/// ln cosh(s) without overflow at large |s|.
pub fn ln_cosh(s: f64) -> f64 {
    let a = s.abs();
    a + (-2.0 * a).exp().ln_1p() - std::f64::consts::LN_2
}

/// Linear interpolation of values on an even grid of [0, 1] at `s`; 0 outside.
fn interpolate(values: &[f64], s: f64) -> f64 {
    let cells = values.len() - 1;
    let s = s * cells as f64;
    if !(0.0..cells as f64).contains(&s) {
        return 0.0;
    }
    let i = s.floor() as usize;
    let f = s - i as f64;
    values[i] * (1.0 - f) + values[i + 1] * f
}

#[cfg(test)]
mod tests {
    use super::*;

    const K: f64 = 4.0 * std::f64::consts::PI;
    const G: f64 = 0.5;

    /// rho = 3/2 + tanh((y - 1/2) / w) / 2 at pressure `p0` at the interface.
    fn tanh_atmosphere(w: f64, p0: f64, gamma: f64, f: impl FnOnce(&Atmosphere) -> f64) -> f64 {
        let density = move |y: f64| 1.5 + 0.5 * ((y - 0.5) / w).tanh();
        let slope = move |y: f64| 0.5 / w * (1.0 - ((y - 0.5) / w).tanh().powi(2));
        let pressure = move |y: f64| p0 - G * (1.5 * (y - 0.5) + 0.5 * w * ln_cosh((y - 0.5) / w));
        f(&Atmosphere {
            density: &density,
            density_slope: &slope,
            pressure: &pressure,
            gamma,
            g: G,
            k: K,
            height: 1.0,
        })
    }

    #[test]
    fn a_thin_stiff_interface_grows_at_the_two_layer_rate() {
        // Nearly incompressible (gamma P >> rho g / k) and k w = 1e-3 resolved by eight
        // steps: n^2 = g k (rho2 - rho1) / ((rho2 + rho1) coth(k / 2)), layers 1/2 deep.
        let sigma = tanh_atmosphere(1e-4, 1e4, 5.0 / 3.0, |a| {
            a.fastest_on(80_000).expect("it grows").growth_rate
        });
        let exact = (G * K / (3.0 / (K / 2.0).tanh())).sqrt();
        assert!(
            (sigma / exact - 1.0).abs() < 2e-3,
            "{sigma} against {exact}"
        );
    }

    #[test]
    fn the_mode_is_divergence_free_in_the_stiff_limit_and_converges() {
        tanh_atmosphere(0.05, 1e4, 5.0 / 3.0, |a| {
            let m = a.fastest().expect("it grows");
            let coarse = a.fastest_on(STEPS / 4).expect("it grows");
            assert!((coarse.growth_rate / m.growth_rate - 1.0).abs() < 1e-6);
            // Peak 1 near the interface (a little below it: the light side is deeper
            // in the mode), none at the walls.
            assert!(m.w(0.5) > 0.95 && m.w(0.0) == 0.0 && m.w(1.0) == 0.0);
            // d v_x / dx + d v_y / dy = 0, here and there.
            let d = 1e-4;
            let v = |x: f64, y: f64| m.velocity(K, [x, y], 1.0);
            for y in [0.3, 0.45, 0.55, 0.7] {
                let dvx = (v(0.1 + d, y)[0] - v(0.1 - d, y)[0]) / (2.0 * d);
                let dvy = (v(0.1, y + d)[1] - v(0.1, y - d)[1]) / (2.0 * d);
                assert!((dvx + dvy).abs() < 1e-3 * dvy.abs(), "{y}: {dvx} {dvy}");
            }
            m.growth_rate
        });
    }

    #[test]
    fn soft_layers_grow_faster_and_a_stable_atmosphere_not_at_all() {
        // At P = 2.5 the layers of uniform density are themselves convectively unstable
        // (entropy falls upward), which adds to the interface's growth.
        let stiff = tanh_atmosphere(0.05, 1e4, 1.4, |a| a.fastest().expect("grows").growth_rate);
        let soft = tanh_atmosphere(0.05, 2.5, 1.4, |a| a.fastest().expect("grows").growth_rate);
        assert!(soft > stiff && soft < 1.2 * stiff, "{soft} against {stiff}");
        // Light over heavy: only the layers' own weak convection grows, at |N| =
        // g sqrt(rho / (gamma P)) ~ 4e-3.
        let density = |y: f64| 1.5 - 0.5 * ((y - 0.5) / 0.05).tanh();
        let slope = |y: f64| -0.5 / 0.05 * (1.0 - ((y - 0.5) / 0.05).tanh().powi(2));
        let pressure = |y: f64| 1e4 - G * (1.5 * (y - 0.5) - 0.025 * ln_cosh((y - 0.5) / 0.05));
        let stable = Atmosphere {
            density: &density,
            density_slope: &slope,
            pressure: &pressure,
            gamma: 5.0 / 3.0,
            g: G,
            k: K,
            height: 1.0,
        };
        let layers = stable.fastest().map_or(0.0, |m| m.growth_rate);
        assert!(layers < 1e-2, "{layers}");
    }
}
