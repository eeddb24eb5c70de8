//! The leapfrog's kicks and drift, and the timestep (kick-drift-kick with predicted
//! velocities for the dissipation terms; Price et al. 2018, section 2.3.4, eqs. 71-73).

use rayon::prelude::*;

use super::Engine;
use crate::engine::kernel::Kernel;
use crate::engine::vec;

impl<const D: usize, K: Kernel, const MHD: bool> Engine<D, K, MHD> {
    /// The first kick, the drift over `dt`, and v, u (and the magnetic state) predicted
    /// at its end for the dissipation terms and the inactive particles: `start(i)` is
    /// particle i's half step if its own step begins now (every particle with global
    /// steps), `lever(i)` the time from its half step to the end of this one.
    pub(super) fn kick_and_drift(
        &mut self,
        dt: f64,
        start: impl Fn(usize) -> Option<f64> + Sync,
        lever: impl Fn(usize) -> f64 + Sync,
    ) {
        let (space, evolves_u) = (self.space, self.eos.evolves_u());
        let (fixed, acc, fout) = (&self.fixed, &self.acc, &self.fout);
        self.x
            .par_iter_mut()
            .zip(self.v.par_iter_mut())
            .zip(self.v_half.par_iter_mut())
            .zip(self.u.par_iter_mut().zip(self.u_half.par_iter_mut()))
            .enumerate()
            .for_each(|(i, (((x, v), vh), (u, uh)))| {
                if fixed[i] {
                    return;
                }
                let (a, du_dt) = (&acc[i], fout[i].du_dt);
                if let Some(half) = start(i) {
                    *vh = vec::axpy(v, half, a);
                    if evolves_u {
                        *uh = *u + half * du_dt;
                    }
                }
                *x = vec::axpy(x, dt, vh);
                space.wrap(x);
                let l = lever(i);
                *v = vec::axpy(vh, l, a);
                if evolves_u {
                    *u = *uh + l * du_dt;
                }
            });
        if MHD {
            self.mag.kick_and_predict(fixed, &start, &lever);
        }
    }

    /// The second kick, `half(i)` long, with the new forces, of every active particle not
    /// held fixed (all of them with global steps).
    pub(super) fn final_kick(&mut self, half: impl Fn(usize) -> f64 + Sync) {
        let (active, fixed, evolves_u) = (&self.active, &self.fixed, self.eos.evolves_u());
        let (v_half, u_half, acc, fout) = (&self.v_half, &self.u_half, &self.acc, &self.fout);
        self.v
            .par_iter_mut()
            .zip(self.u.par_iter_mut())
            .enumerate()
            .filter(|(i, _)| active[*i] && !fixed[*i])
            .for_each(|(i, (v, u))| {
                let h = half(i);
                *v = vec::axpy(&v_half[i], h, &acc[i]);
                if evolves_u {
                    *u = u_half[i] + h * fout[i].du_dt;
                }
            });
        if MHD {
            self.mag.final_kick(fixed, |i| active[i].then(|| half(i)));
        }
    }

    /// The largest stable global step (Ph18 eqs. 71-73).
    pub(super) fn timestep(&self) -> f64 {
        (0..self.x.len())
            .into_par_iter()
            .filter(|&i| !self.fixed[i])
            .map(|i| self.particle_dt(i))
            .reduce(|| f64::INFINITY, f64::min)
    }

    /// Particle i's own limit, min(C_cour h / v_sig, C_force sqrt(h / |a|)) (Ph18 eqs.
    /// 71-73; and gravity's, `gravity_dt`), from its last force pass. With MHD, v_sig is at least the cleaning speed:
    /// the psi waves are explicit too, and over-cleaning (c_h above the fast speed)
    /// shortens the step.
    pub(super) fn particle_dt(&self, i: usize) -> f64 {
        let (c, cf) = (self.params.courant, self.params.force_factor);
        let h = self.h[i];
        let f = &self.fout[i];
        let mut v_sig = f.v_sig;
        if MHD {
            v_sig = v_sig.max(self.params.mhd.cleaning_speed(self.fin[i].cs));
        }
        let dt_c = if v_sig > 0.0 {
            c * h / v_sig
        } else {
            f64::INFINITY
        };
        let mut a2 = vec::norm2(&self.acc[i]);
        if MHD {
            a2 += vec::norm2(&self.mag.a_out[i]);
        }
        let amag = a2.sqrt();
        let dt_f = if amag > 0.0 {
            cf * (h / amag).sqrt()
        } else {
            f64::INFINITY
        };
        dt_c.min(dt_f).min(self.gravity_dt(i))
    }

    /// With self-gravity, its own condition C_grav sqrt(h / |a_grav|): in an equilibrium
    /// the total acceleration nearly vanishes while gravity's does not.
    fn gravity_dt(&self, i: usize) -> f64 {
        match (&self.grav, &self.params.gravity) {
            (Some(g), Some(p)) => {
                let a = vec::norm2(&g.acc[i]).sqrt();
                if a > 0.0 {
                    p.timestep_factor * (self.h[i] / a).sqrt()
                } else {
                    f64::INFINITY
                }
            }
            _ => f64::INFINITY,
        }
    }
}
