//! What the self-gravitating spheres (`polytrope`, `evrard`) share: equal-mass particles
//! of a cubic lattice cut to a ball and stretched radially to an enclosed-mass profile
//! (a lattice point at radius s of the unit ball, whose uniform mass within is s^3, goes
//! to the radius r where the profile's mass fraction is s^3), the profiles measured
//! about the centre of mass, and the open domain.
//!
//! **Depends on**: `engine::state`, `stretch`. **Never touches**: the engine.

use super::stretch::invert_cumulative;
use crate::engine::state::{Domain, ParticleState};
use crate::spec::{RunConfig, SpecError};

/// A gravitating sphere's checks: an adiabatic gas (`adiabatic`, why) and its own
/// gravity on (`held`, why).
pub fn validate(config: &RunConfig, adiabatic: &str, held: &str) -> Result<(), SpecError> {
    super::require_adiabatic(config, adiabatic)?;
    if config.gravity.is_none() {
        return Err(SpecError::new("unsupported", "gravity.self", held));
    }
    Ok(())
}

/// Beyond this many lattice points a side the ball's count is estimated (it is only
/// compared with the particle limit then, which it exceeds many times over).
const COUNT_EXACT_MAX: u64 = 2048;

/// The lattice coordinate of index i of n across [-1, 1].
fn coordinate(i: u64, n: u64) -> f64 {
    -1.0 + (2 * i + 1) as f64 / n as f64
}

/// Points of the cubic lattice of n a side over [-1, 1]^3 inside the unit ball.
fn ball_points(n: u64) -> Vec<[f64; 3]> {
    let mut pts = Vec::new();
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = [coordinate(i, n), coordinate(j, n), coordinate(k, n)];
                if p.iter().map(|c| c * c).sum::<f64>() < 1.0 {
                    pts.push(p);
                }
            }
        }
    }
    pts
}

/// The number of points [`ball_points`] makes, counted column by column.
pub fn ball_count(n: u64) -> u64 {
    if n > COUNT_EXACT_MAX {
        return (std::f64::consts::PI / 6.0 * (n as f64).powi(3)) as u64;
    }
    let mut count = 0;
    for k in 0..n {
        for j in 0..n {
            let rest = 1.0 - coordinate(j, n).powi(2) - coordinate(k, n).powi(2);
            count += (0..n).filter(|&i| coordinate(i, n).powi(2) < rest).count() as u64;
        }
    }
    count
}

/// A ball of radius R and mass M whose enclosed-mass fraction is `fraction(r / R)`
/// (increasing from 0 to 1 on [0, 1], derivative `density_shape`), from the lattice of
/// `n` points across, at rest: positions and the common mass.
pub fn stretched_ball(
    n: u64,
    radius: f64,
    mass: f64,
    fraction: impl Fn(f64) -> f64,
    density_shape: impl Fn(f64) -> f64,
) -> (Vec<[f64; 3]>, f64) {
    let pts = ball_points(n);
    let m = mass / pts.len().max(1) as f64;
    let x = pts
        .iter()
        .map(|p| {
            let s = p.iter().map(|c| c * c).sum::<f64>().sqrt();
            if s == 0.0 {
                return [0.0; 3];
            }
            let r = invert_cumulative(&fraction, &density_shape, s * s * s, 0.0, 1.0);
            p.map(|c| c * r / s * radius)
        })
        .collect();
    (x, m)
}

/// Particles at positions x with mass m, at rest, specific energies u, first-guess h.
pub fn at_rest(x: Vec<[f64; 3]>, m: f64, u: Vec<f64>, h: Vec<f64>) -> ParticleState {
    let n = x.len();
    ParticleState {
        id: (0..n as u64).collect(),
        v: vec![[0.0; 3]; n],
        m: vec![m; n],
        fixed: vec![false; n],
        x,
        u,
        h,
        ..Default::default()
    }
}

/// An open domain around the ball of radius R (the bounds only frame the snapshots).
pub fn open_domain(radius: f64) -> Domain {
    Domain {
        lo: [-radius; 3],
        hi: [radius; 3],
        periodic: [false; 3],
    }
}

/// The centre of mass.
pub fn centre_of_mass(s: &ParticleState) -> [f64; 3] {
    let total: f64 = s.m.iter().sum();
    let mut c = [0.0; 3];
    for (x, m) in s.x.iter().zip(&s.m) {
        for k in 0..3 {
            c[k] += m * x[k];
        }
    }
    c.map(|ck| ck / total)
}

/// Each particle's radius about `centre` and radial velocity.
pub fn radial(s: &ParticleState, centre: &[f64; 3]) -> Vec<(f64, f64)> {
    s.x.iter()
        .zip(&s.v)
        .map(|(x, v)| {
            let d: [f64; 3] = std::array::from_fn(|k| x[k] - centre[k]);
            let r = d.iter().map(|c| c * c).sum::<f64>().sqrt();
            let vr = if r > 0.0 {
                (0..3).map(|k| d[k] * v[k]).sum::<f64>() / r
            } else {
                0.0
            };
            (r, vr)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_count_is_the_number_of_points() {
        for n in [1, 2, 5, 8, 13] {
            assert_eq!(ball_count(n), ball_points(n).len() as u64, "n = {n}");
        }
    }

    /// The stretch puts the mass fraction s^3 of the lattice within each new radius.
    #[test]
    fn the_stretch_follows_the_mass_profile() {
        let (x, _) = stretched_ball(20, 2.0, 1.0, |r| r * r, |r| 2.0 * r);
        let mut r: Vec<f64> = x
            .iter()
            .map(|p| p.iter().map(|c| c * c).sum::<f64>().sqrt())
            .collect();
        r.sort_by(f64::total_cmp);
        let n = r.len() as f64;
        for q in [0.25, 0.5, 0.75] {
            let within = r.iter().filter(|&&ri| ri < 2.0 * q).count() as f64 / n;
            assert!((within - q * q).abs() < 0.02, "{q}: {within}");
        }
    }
}
