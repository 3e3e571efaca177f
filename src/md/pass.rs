//! The neighbour scan of one particle and its pair visitor (docs/physics.md §3, §4): which cells
//! are walked, then per pair the screen, the exact contact search, and the scanning particle's
//! plan improved by what it finds. Contract: a pair is skipped only when the screen proves no
//! contact within its window, so the scan stays as complete as the neighbourhood it walks.

use super::{Interaction, Particle, Plan, Setup, Simulation};
use crate::md::cells::XImage;
use crate::md::predict::{Contact, contact, contact_any_x_image};
use crate::md::screen::Screen;
use crate::{Vec3, min_num};

/// The cells a scan walks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Scope {
    /// The whole neighbourhood of the particle's cell.
    Full,
    /// Without shear, the layer newly adjacent after a transit across `(axis, dir)`.
    Layer(u8, i8),
    /// The cells already listed in the simulation's neighbourhood buffer.
    Hood,
}

impl Simulation {
    /// Contacts of `p` with the particles of the cells `scope` names, improving `p`'s plan.
    pub(super) fn scan(&mut self, p: usize, scope: Scope) {
        let t = self.now;
        let setup = &self.setup;
        let me = &self.particles[p];
        let (rp, cp) = setup.flow.advance(&me.r, &me.c, t - me.t);
        let pass = Pass {
            p,
            t,
            setup,
            particles: &self.particles,
            collisions: &self.collisions,
            screen: Screen::new(&setup.flow, setup.sigma, setup.bx.l.x, &rp, &cp),
            rp,
            cp,
        };
        let grid = &self.grid;
        let mut plan = self.plans[p];
        let cell = grid.cell_of(p);
        let entered = match scope {
            Scope::Layer(axis, dir) => Some((axis, dir)),
            _ => None,
        };
        if scope != Scope::Hood
            && let Some(block) = grid.interior(cell, entered)
        {
            // Interior (most cells): no displacement and no x-image search, known here once for
            // all runs, and no list of runs to fill.
            let zero = Vec3::zeros();
            for i in 0..3 {
                for j in 0..block.inners() {
                    let (first, end) = block.run(i, j);
                    for &head in grid.heads(first, end) {
                        for q in grid.chain(head) {
                            pass.pair(&mut plan, q, &zero, XImage::Given);
                        }
                    }
                }
            }
            self.plans[p] = plan;
            return;
        }
        let hood = &mut self.hood;
        match scope {
            Scope::Layer(axis, dir) => grid.new_neighbours(cell, axis, dir, hood),
            Scope::Full => grid.neighbours(cell, hood),
            Scope::Hood => {}
        }
        // The sliding offset (an exact but slow `fmod`) only matters for runs seen through a y
        // image; `image_at_offset` ignores it for the others.
        let delta = if hood.any_y_image() {
            setup.bx.offset(t)
        } else {
            0.0
        };
        for nb in hood.runs() {
            let shift = setup.bx.image_at_offset(nb.image, delta);
            for &head in grid.heads(nb.first, nb.end) {
                for q in grid.chain(head) {
                    pass.pair(&mut plan, q, &shift, nb.x);
                }
            }
        }
        self.plans[p] = plan;
    }
}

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
    /// `shift`, its x-image chosen as `x` says. Inlined into each of the scan's loops, so that
    /// the interior one folds the zero displacement away.
    #[inline(always)]
    pub(super) fn pair(&self, plan: &mut Plan, q: usize, shift: &Vec3, x: XImage) {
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
        let stored = (&other.r, &other.c, age);
        let mut shift = *shift;
        if x == XImage::Nearest {
            shift.x += self.screen.nearest_x_image(stored, &shift);
        }
        let any_x_image = x == XImage::Every;
        if !self.screen.near(stored, w, &shift, any_x_image) {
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
