//! The reference of the contact-prediction test: the pair's flight from its own closed form,
//! `h` and `h'` sampled on a fine grid with every extremum refined, and the dips of `h` below zero
//! bisected to the last bit. It shares no code with the library's predictor.

use shearbox::Vec3;

/// Grid cells over the window: a pass lasts ~sigma/|dv|, hundreds of cells here, so no cell holds
/// more than one extremum of `h`, which is what the refinement needs.
pub(crate) const GRID: usize = 4096;
/// Depth beyond which a dip is a contact the predictor must find: six orders above the rounding
/// of `h` (~1e-15 sigma^2 here), so a miss is the finder's fault and not rounding's.
pub(crate) const DEEP: f64 = 1e-9;
/// Relative accuracy required of a reported contact time (on top of the rounding floor, which
/// only matters for grazes, where the root itself is ill-conditioned).
pub(crate) const T_REL: f64 = 1e-10;
pub(crate) const EPS: f64 = f64::EPSILON;

/// Independent pair flight: `(dr, d(dr)/dt)` from the closed form of docs/physics.md §2, written
/// out here rather than borrowed from `trajectory`, with `d(dr)/dt` differentiated by hand (not
/// assembled from `dC + shear dy e_x` as the library does).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Motion {
    pub(crate) shear: f64,
    pub(crate) tau: Option<f64>,
    pub(crate) dr0: Vec3,
    pub(crate) dc0: Vec3,
}

/// `F(s) = s (1 + e^-s) - 2 (1 - e^-s)` and `F'(s) = 1 - e^-s - s e^-s`; series (to convergence)
/// below 0.25 where both closed forms cancel.
pub(crate) fn f_and_slope(s: f64) -> (f64, f64) {
    if s < 0.25 {
        // F = sum_{k>=3} (-1)^(k+1) (k-2) s^k / k!, F' = its termwise derivative.
        let (mut f, mut fp) = (0.0, 0.0);
        let mut p = s * s / 2.0;
        for k in 3..40 {
            let c = if k % 2 == 1 { 1.0 } else { -1.0 } * (k as f64 - 2.0);
            fp += c * p;
            p *= s / k as f64;
            f += c * p;
        }
        (f, fp)
    } else {
        let e = (-s).exp();
        let em1 = (-s).exp_m1();
        (s * (1.0 + e) + 2.0 * em1, -em1 - s * e)
    }
}

impl Motion {
    pub(crate) fn at(&self, t: f64) -> (Vec3, Vec3) {
        let (g, r, c) = (self.shear, self.dr0, self.dc0);
        match self.tau {
            None => {
                let v = Vec3::new(c.x + g * r.y, c.y, c.z);
                (r + v * t, v)
            }
            Some(tau) => {
                let s = t / tau;
                let e = (-s).exp();
                let reach = -tau * (-s).exp_m1();
                let (f, fp) = f_and_slope(s);
                let dr = Vec3::new(
                    r.x + g * r.y * t + reach * c.x + g * tau * tau * f * c.y,
                    r.y + reach * c.y,
                    r.z + reach * c.z,
                );
                let dv = Vec3::new(g * r.y + e * c.x + g * tau * fp * c.y, e * c.y, e * c.z);
                (dr, dv)
            }
        }
    }

    /// Sum of the magnitudes of the terms of `dr(t)`: the scale on which its rounding acts.
    pub(crate) fn scale(&self, t: f64) -> f64 {
        let reach = self.tau.map_or(t, |tau| t.min(tau));
        let g = self.shear.abs();
        self.dr0.norm() + g * t * self.dr0.y.abs() + reach * self.dc0.norm() * (1.0 + g * t)
    }

    /// Sum of the magnitudes of the terms of `d(dr)/dt` at `t`.
    pub(crate) fn velocity_scale(&self, t: f64) -> f64 {
        let g = self.shear.abs();
        self.dc0.norm() * (1.0 + g * t) + g * self.scale(t)
    }

    /// Bound on `|h''|` at `t`: `h'' = 2|dv|^2 - (2/tau) dr.dC` (docs/physics.md §3).
    pub(crate) fn curvature(&self, dr: &Vec3, dv: &Vec3) -> f64 {
        let rate = self.tau.map_or(0.0, |tau| 2.0 / tau);
        let dc = Vec3::new(dv.x - self.shear * dr.y, dv.y, dv.z);
        2.0 * dv.norm_squared() + rate * dr.norm() * dc.norm()
    }

    /// The state at `t` that flows to `(dr_m, dc_m)` at `t_m`: the flight map inverted by hand, so
    /// grazing pairs can be built from the moment of tangency.
    pub(crate) fn ending_at(
        shear: f64,
        tau: Option<f64>,
        dr_m: Vec3,
        dc_m: Vec3,
        t_m: f64,
    ) -> Motion {
        let g = shear;
        let (dr0, dc0) = match tau {
            None => {
                let dc0 = Vec3::new(dc_m.x + g * t_m * dc_m.y, dc_m.y, dc_m.z);
                let dy0 = dr_m.y - t_m * dc0.y;
                let dz0 = dr_m.z - t_m * dc0.z;
                let dx0 = dr_m.x - (dc0.x + g * dy0) * t_m;
                (Vec3::new(dx0, dy0, dz0), dc0)
            }
            Some(tau) => {
                let s = t_m / tau;
                let grow = s.exp();
                let cy = dc_m.y * grow;
                let dc0 = Vec3::new(dc_m.x * grow + g * t_m * cy, cy, dc_m.z * grow);
                let reach = -tau * (-s).exp_m1();
                let (f, _) = f_and_slope(s);
                let dy0 = dr_m.y - reach * dc0.y;
                let dz0 = dr_m.z - reach * dc0.z;
                let dx0 = dr_m.x - g * dy0 * t_m - reach * dc0.x - g * tau * tau * f * dc0.y;
                (Vec3::new(dx0, dy0, dz0), dc0)
            }
        };
        Motion {
            shear,
            tau,
            dr0,
            dc0,
        }
    }

    pub(crate) fn peculiar(&self, dr: &Vec3, dv: &Vec3) -> Vec3 {
        Vec3::new(dv.x - self.shear * dr.y, dv.y, dv.z)
    }
}

/// An interval of the reference's `h <= 0`: where it starts and how deep it gets.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Dip {
    pub(crate) entry: f64,
    pub(crate) depth: f64,
    /// `|h'|` at entry and the rounding of `h` there: together they say how well-conditioned the
    /// entry time is.
    pub(crate) slope: f64,
    pub(crate) floor: f64,
    /// Which x-image (0 unless the pair is searched over images).
    pub(crate) image: i64,
}

/// Rounding of `h` at a point with separation `dr` on magnitude scale `scale` (generous: both the
/// predictor and the reference round).
pub(crate) fn h_floor(sigma: f64, dr: &Vec3, scale: f64) -> f64 {
    64.0 * EPS * (sigma * sigma + dr.norm() * scale)
}

#[derive(Clone, Copy)]
pub(crate) struct Point {
    pub(crate) t: f64,
    pub(crate) h: f64,
    pub(crate) hp: f64,
}

/// Dips of `h` over the samples, in time order, and the least `h` (extrema included) up to `end`.
/// `eval(t) = (h, h', rounding floor of h)`.
pub(crate) fn dips(
    samples: &[Point],
    eval: &impl Fn(f64) -> (f64, f64, f64),
    end: f64,
) -> (Vec<Dip>, f64) {
    let point = |t: f64| {
        let (h, hp, _) = eval(t);
        Point { t, h, hp }
    };
    // Split every cell where h' changes sign at its extremum, so that h is monotone on each piece.
    let mut pts = Vec::with_capacity(samples.len() + 16);
    pts.push(samples[0]);
    for w in samples.windows(2) {
        let (a, b) = (w[0], w[1]);
        if a.hp * b.hp < 0.0 {
            let (mut lo, mut hi) = (a.t, b.t);
            loop {
                let m = 0.5 * (lo + hi);
                if m <= lo || m >= hi {
                    break;
                }
                if (point(m).hp > 0.0) == (a.hp > 0.0) {
                    lo = m;
                } else {
                    hi = m;
                }
            }
            let (pl, ph) = (point(lo), point(hi));
            pts.push(if pl.h < ph.h { pl } else { ph });
        }
        pts.push(b);
    }
    let entry_dip = |t: f64| {
        let (h, hp, floor) = eval(t);
        Dip {
            entry: t,
            depth: h.min(0.0),
            slope: hp.abs(),
            floor,
            image: 0,
        }
    };
    #[derive(PartialEq)]
    enum Phase {
        Clear,
        Inside,
        /// Starting overlapped but separating (rounding just after a collision): not a contact.
        Separating,
    }
    let least = pts
        .iter()
        .filter(|p| p.t <= end)
        .fold(f64::INFINITY, |m, p| m.min(p.h));
    let mut out: Vec<Dip> = Vec::new();
    let p0 = pts[0];
    let mut phase = if p0.h > 0.0 {
        Phase::Clear
    } else if p0.hp < 0.0 {
        out.push(entry_dip(0.0));
        Phase::Inside
    } else {
        Phase::Separating
    };
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        match phase {
            Phase::Clear if b.h <= 0.0 => {
                let (mut lo, mut hi) = (a.t, b.t);
                loop {
                    let m = 0.5 * (lo + hi);
                    if m <= lo || m >= hi {
                        break;
                    }
                    if point(m).h > 0.0 {
                        lo = m;
                    } else {
                        hi = m;
                    }
                }
                let mut d = entry_dip(hi);
                d.depth = d.depth.min(b.h);
                out.push(d);
                phase = Phase::Inside;
            }
            Phase::Clear => {}
            Phase::Inside => {
                let d = out.last_mut().unwrap();
                d.depth = d.depth.min(b.h);
                if b.h > 0.0 {
                    phase = Phase::Clear;
                }
            }
            Phase::Separating => {
                if b.h > 0.0 {
                    phase = Phase::Clear;
                } else if b.h < a.h {
                    // Turned back while never clear: a re-contact at rounding level.
                    let mut d = entry_dip(a.t);
                    d.depth = b.h;
                    out.push(d);
                    phase = Phase::Inside;
                }
            }
        }
    }
    (out, least)
}

/// The reference's view of a case.
pub(crate) struct Reference {
    pub(crate) dips: Vec<Dip>,
    /// The x-images it sampled.
    pub(crate) images: Vec<i64>,
    /// Least `h` over the window and all images.
    pub(crate) least: f64,
}
