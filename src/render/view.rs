//! Where the particles fall in a picture: the plane of the two axes across the line of
//! sight, its pixels over the box, the slice plane through the box's middle, and the
//! periodic images of particles near the faces of a box along its periodic axes.
//!
//! **Depends on**: `grid`. **Never touches**: files, kernels.

use super::grid::{Frame, Splat};

/// The line of sight and the two axes of the picture (horizontal, vertical): along z
/// one sees x and y, along y x and z, along x y and z (splash's convention).
pub fn plane_axes(line_of_sight: usize) -> (usize, usize) {
    match line_of_sight {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    }
}

/// The pixels over the box's extent along `axes`, from `origin` (scene coordinates):
/// `pixels` along the longer side, the shorter in proportion (at least one).
pub fn frame(origin: [f64; 3], box_size: [f64; 3], axes: (usize, usize), pixels: u32) -> Frame {
    let (la, lb) = (box_size[axes.0], box_size[axes.1]);
    let long = la.max(lb);
    let n = f64::from(pixels);
    let count = |l: f64| ((n * l / long).round() as usize).max(1);
    let (nx, ny) = (count(la), count(lb));
    Frame {
        nx,
        ny,
        x0: origin[axes.0],
        y0: origin[axes.1],
        dx: la / nx as f64,
        dy: lb / ny as f64,
    }
}

/// What the splats are made from: positions (scene coordinates, 3 a row), h, the two
/// weights per particle, the support radius in h, and the box.
pub struct Particles<'a> {
    pub positions: &'a [f64],
    pub h: &'a [f64],
    pub weights: Vec<[f64; 2]>,
    pub radius: f64,
    pub origin: [f64; 3],
    pub box_size: [f64; 3],
    /// Which axes are periodic.
    pub periodic: [bool; 3],
}

impl Particles<'_> {
    /// The splats of a picture along `line_of_sight`; `slice` puts the slice plane at
    /// the box's middle and records each particle's distance from it.
    pub fn splats(&self, line_of_sight: usize, slice: bool) -> Vec<Splat> {
        let (a, b) = plane_axes(line_of_sight);
        let k = line_of_sight;
        let mid = self.origin[k] + 0.5 * self.box_size[k];
        let mut out = Vec::with_capacity(self.h.len());
        for (i, (&h, &w)) in self.h.iter().zip(&self.weights).enumerate() {
            let x = &self.positions[3 * i..3 * i + 3];
            let dz = if slice { self.wrap(k, x[k] - mid) } else { 0.0 };
            let reach = self.radius * h;
            for sa in self.images(a, x[a], reach) {
                for sb in self.images(b, x[b], reach) {
                    out.push(Splat {
                        x: x[a] + sa,
                        y: x[b] + sb,
                        dz,
                        h,
                        w,
                    });
                }
            }
        }
        out
    }

    /// The minimum image of a separation along axis `k` of a periodic box.
    fn wrap(&self, k: usize, d: f64) -> f64 {
        let l = self.box_size[k];
        if self.periodic[k] && l > 0.0 {
            d - l * (d / l).round()
        } else {
            d
        }
    }

    /// The shifts of the images along axis `k` of a particle at `x` reaching `reach`
    /// about it: itself, and across each periodic face within reach.
    fn images(&self, k: usize, x: f64, reach: f64) -> Vec<f64> {
        let (lo, l) = (self.origin[k], self.box_size[k]);
        let mut shifts = vec![0.0];
        if self.periodic[k] && l > 0.0 {
            if x - lo < reach {
                shifts.push(l);
            }
            if lo + l - x < reach {
                shifts.push(-l);
            }
        }
        shifts
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_frame_keeps_the_box_aspect_and_covers_it() {
        let f = frame([-0.5, 0.0, 0.0], [2.0, 0.5, 1.0], (0, 1), 512);
        assert_eq!((f.nx, f.ny), (512, 128));
        assert_eq!((f.x0, f.y0), (-0.5, 0.0));
        assert!((f.dx * 512.0 - 2.0).abs() < 1e-12 && (f.dy * 128.0 - 0.5).abs() < 1e-12);
        assert_eq!(frame([0.0; 3], [1.0, 1e-6, 0.0], (0, 1), 16).ny, 1);
    }

    #[test]
    fn periodic_boxes_add_images_across_near_faces_only() {
        let positions = [0.05, 0.5, 0.98, 0.5, 0.5, 0.5];
        let h = [0.04, 0.04];
        let p = Particles {
            positions: &positions,
            h: &h,
            weights: vec![[1.0, 0.0]; 2],
            radius: 2.0,
            origin: [0.0; 3],
            box_size: [1.0; 3],
            periodic: [true; 3],
        };
        let along_z = p.splats(2, false);
        // The first particle is near x = 0 (an image at x + 1) and near z = 1, which a
        // view along z does not cross; the second is near no face.
        assert_eq!(along_z.len(), 3);
        assert!(along_z.iter().any(|s| (s.x - 1.05).abs() < 1e-12));
        // Seen along y, the first is near x = 0 and z = 1: itself and three images.
        let along_y = p.splats(1, true);
        assert_eq!(along_y.len(), 5);
        assert!(along_y
            .iter()
            .any(|s| (s.x - 1.05).abs() < 1e-12 && (s.y + 0.02).abs() < 1e-12));
        // A slice along y lies at y = 0.5, where both particles are.
        assert!(along_y.iter().all(|s| s.dz.abs() < 1e-12));
        let with = |periodic: [bool; 3]| Particles {
            periodic,
            weights: p.weights.clone(),
            ..p
        };
        assert_eq!(with([false; 3]).splats(1, true).len(), 2);
        // Open along x (a tube periodic across it): only the image across z = 1.
        let tube = with([false, true, true]).splats(1, true);
        assert_eq!(tube.len(), 3);
        assert!(tube.iter().all(|s| (s.x - 1.05).abs() > 1e-12));
    }
}
