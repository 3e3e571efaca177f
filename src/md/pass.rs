//! The pair visitor of a neighbour scan ([`super::Simulation::scan`]): screen, exact contact
//! search, and the scanning particle's plan improved by what it finds. Contract: a pair is
//! skipped only when the screen proves no contact within its window, so the scan stays as
//! complete as the neighbourhood it walks.

use super::{Interaction, Particle, Plan, Setup};
use crate::md::predict::{Contact, contact, contact_any_x_image};
use crate::md::screen::Screen;
use crate::{Vec3, min_num};

/// One scan's fixed part: the scanning particle `p` at time `t` and what every pair needs.
pub(super) struct Pass<'a> {
    pub(super) p: usize,
    pub(super) t: f64,
    pub(super) setup: &'a Setup,
    pub(super) particles: &'a [Particle],
    pub(super) collisions: &'a [u32],
    pub(super) screen: Screen,
    /// `p`'s state at `t`.
    pub(super) rp: Vec3,
    pub(super) cp: Vec3,
}

impl Pass<'_> {
    /// Improve `plan` (`p`'s) by the contact with `q`, seen through an image displaced by
    /// `shift` (and through every x-image if `any_x_image`). Inlined into each of the scan's
    /// loops, so that the interior one folds the zero displacement away.
    #[inline(always)]
    pub(super) fn pair(&self, plan: &mut Plan, q: usize, shift: &Vec3, any_x_image: bool) {
        if q == self.p {
            return;
        }
        let (t, setup) = (self.t, self.setup);
        let other = &self.particles[q];
        let end = min_num(plan.full_at(), other.full_at);
        if end <= t {
            return;
        }
        let (w, age) = (end - t, t - other.t);
        if !self
            .screen
            .near((&other.r, &other.c, age), w, shift, any_x_image)
        {
            return;
        }
        let (rq, cq) = setup.flow.advance(&other.r, &other.c, age);
        let dr = self.rp - rq - shift;
        let dc = self.cp - cq;
        let found = if any_x_image {
            contact_any_x_image(&setup.flow, &dr, &dc, setup.sigma, w, setup.bx.l.x)
        } else {
            contact(&setup.flow, &dr, &dc, setup.sigma, w)
        };
        match found {
            Contact::At(u) => {
                plan.contact_t = t + u;
                plan.contact = Interaction::Collision {
                    partner: q as u32,
                    stamp: self.collisions[q],
                };
            }
            Contact::Recheck(u) => {
                plan.contact_t = t + u;
                plan.contact = Interaction::Recheck;
            }
            Contact::None => {}
        }
    }
}
