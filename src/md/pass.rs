//! The neighbour scans (docs/physics.md §3, §4): which cells a scan walks (the whole
//! neighbourhood, the cells gained at a transit, or those gained at a row shift), then per pair
//! the screen, the exact contact search, and the scanning particle's plan improved by what it
//! finds. Contract: a pair is skipped only when the screen proves no contact within its window,
//! so the scan stays as complete as the neighbourhood it walks.

use super::{Interaction, Particle, Plan, Setup, Simulation};
use crate::md::cells::XImage;
use crate::md::predict::{Contact, contact, contact_any_x_image, straight_contact_masked};
use crate::md::screen::Screen;
use crate::physics::trajectory::Drag;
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
    /// The cells already in the simulation's patch buffer.
    Patch,
}

impl Simulation {
    /// An interior transit of `p` from cell `from` into cell `to` across its face
    /// `(axis, dir)`: the move, the new transit, and contacts with the cells that have just
    /// become neighbours (the rest were scanned before, with windows that outlast the transit).
    /// Which cells those are depends on the two cells alone, so they are known, and can be
    /// asked for, before the move and the transit's prediction.
    pub(super) fn cross_into(&mut self, p: usize, (from, to): (usize, usize), axis: u8, dir: i8) {
        let grid = &self.grid;
        let scope = if !grid.dims().iter().all(|&k| k >= 3) {
            Scope::Full
        } else if grid.layers().is_none() {
            Scope::Layer(axis, dir)
        } else if grid.gained_patch(from, to, axis, dir, &mut self.patch) {
            Scope::Patch
        } else {
            grid.gained(from, to, axis, dir, &mut self.hood);
            Scope::Hood
        };
        self.warm_scope(to, scope);
        self.grid.relocate(p, to);
        self.predict_transit(p);
        self.warm_schedule(p);
        self.scan(p, scope);
        self.reschedule(p);
    }

    /// A transit of `p` out of cell `cell` through the box's face `(axis, dir)`: the stored
    /// state is brought to now and onto its image inside the box. The cell entered is then the
    /// periodic neighbour across the face, and only what it gains is new, as at an interior
    /// transit (the neighbourhood wraps with the box), except through a sliding face, whose
    /// image lands in a cell that follows from the offset, or where rounding put the image
    /// elsewhere: then everything is predicted afresh.
    pub(super) fn cross_box_face(&mut self, p: usize, cell: usize, axis: u8, dir: i8) {
        let t = self.now;
        self.advance(p, t);
        let mut r = self.particles[p].r;
        self.setup.bx.cross(&mut r, axis, dir, t);
        self.particles[p].r = r;
        let target = self.grid.flat(self.grid.locate(&r, t));
        let fixed = self.grid.layers().is_none() || axis == 2;
        if fixed && target == self.grid.across_box_face(cell, axis, dir) {
            self.cross_into(p, (cell, target), axis, dir);
        } else {
            self.grid.relocate(p, target);
            self.predict_full(p);
        }
    }

    /// A row shift (docs/physics.md §4): every particle scans the cells its upper rows gain,
    /// cell by cell in flat order, and the shift count moves on.
    pub(super) fn row_shift(&mut self) {
        let cells = self.grid.dims().iter().product::<usize>();
        let mut members = std::mem::take(&mut self.shift_members);
        for c in 0..cells {
            members.clear();
            members.extend(self.grid.members(c));
            if members.is_empty() {
                continue;
            }
            let scope = if self.grid.shift_gained_patch(c, &mut self.patch) {
                Scope::Patch
            } else {
                self.grid.shift_gained(c, &mut self.hood);
                Scope::Hood
            };
            for &p in &members {
                let before = self.plans[p].contact_t;
                self.scan(p, scope);
                if self.plans[p].contact_t != before {
                    self.reschedule(p);
                }
            }
        }
        self.shift_members = members;
        self.grid.advance_shift();
        self.schedule_row_shift();
    }

    /// Contacts of `p` with the particles of the cells `scope` names, improving `p`'s plan.
    #[inline(always)]
    pub(super) fn scan(&mut self, p: usize, scope: Scope) {
        let straight = self.setup.flow.drag == Drag::None;
        match (self.grid.layers().is_some(), straight) {
            (true, true) => self.scan_streaming::<true>(p, scope),
            (true, false) => self.scan_streaming::<false>(p, scope),
            (false, true) => self.scan_fixed::<true>(p, scope),
            (false, false) => self.scan_fixed::<false>(p, scope),
        }
    }

    /// [`Simulation::scan`] on a grid without shear; `STRAIGHT` without drag (see
    /// [`Pass::pair`]).
    fn scan_fixed<const STRAIGHT: bool>(&mut self, p: usize, scope: Scope) {
        // A grid has streaming layers exactly under shear, so `STRAIGHT` is free flight here.
        debug_assert!(self.setup.flow.shear == 0.0);
        let pass = Pass::new(p, self.now, &self.setup, &self.particles, &self.collisions);
        let grid = &self.grid;
        let prefetching = self.prefetching();
        // In place: a copy would read the transit just written as a wider word than it was
        // stored in, which waits for the store to land.
        let plan = &mut self.plans[p];
        let mut fresh = false;
        let cell = grid.cell_of(p);
        let entered = match scope {
            Scope::Layer(axis, dir) => Some((axis, dir)),
            _ => None,
        };
        if let Some(block) = grid.interior(cell, entered) {
            // Interior (most cells): no displacement, known here once for all runs, and no list
            // of runs to fill.
            let zero = Vec3::zeros();
            if prefetching {
                grid.warm_runs(block.runs(), pass.particles);
            }
            grid.visit_occupied(&grid.block_occupancy(&block), |q| {
                fresh |= pass.pair::<STRAIGHT, STRAIGHT>(plan, q, &zero, XImage::Given);
            });
        } else {
            let hood = &mut self.hood;
            grid.collect(cell, entered, hood);
            // Every run has its own image, with no sliding offset.
            for nb in hood.runs() {
                let shift = pass.setup.bx.image_at_offset(nb.image, 0.0);
                for &head in grid.heads(nb.first, nb.end) {
                    for q in grid.chain(head) {
                        fresh |= pass.pair::<STRAIGHT, STRAIGHT>(plan, q, &shift, XImage::Given);
                    }
                }
            }
        }
        pass.stamp(plan, fresh);
    }

    /// [`Simulation::scan`] under shear; `STRAIGHT` without drag (see [`Pass::pair`]).
    fn scan_streaming<const STRAIGHT: bool>(&mut self, p: usize, scope: Scope) {
        let pass = Pass::new(p, self.now, &self.setup, &self.particles, &self.collisions);
        let grid = &self.grid;
        let prefetching = self.prefetching();
        // In place, as in `scan_fixed`.
        let plan = &mut self.plans[p];
        let mut fresh = false;
        let cell = grid.cell_of(p);
        let patched = match scope {
            Scope::Patch => true,
            Scope::Full => grid.patch(cell, &mut self.patch),
            _ => false,
        };
        if patched {
            // Inside the grid in y and z: no displacement, the nearest x-image.
            let (patch, zero) = (&self.patch, Vec3::zeros());
            if prefetching {
                grid.warm_runs(patch.every_run(), pass.particles);
            }
            for m in 0..patch.zrows() {
                let offset = patch.offset(m);
                for &(first, end) in patch.runs() {
                    for &head in grid.heads(first + offset, end + offset) {
                        for q in grid.chain(head) {
                            fresh |= pass.pair::<STRAIGHT, false>(plan, q, &zero, XImage::Nearest);
                        }
                    }
                }
            }
        } else {
            let hood = &mut self.hood;
            if scope == Scope::Full {
                grid.neighbours(cell, hood);
            }
            // The sliding offset (an exact but slow `fmod`) only matters for runs seen through
            // a y image; `image_at_offset` ignores it for the others.
            let delta = if hood.any_y_image() {
                pass.setup.bx.offset(pass.t)
            } else {
                0.0
            };
            for nb in hood.runs() {
                let shift = pass.setup.bx.image_at_offset(nb.image, delta);
                for &head in grid.heads(nb.first, nb.end) {
                    for q in grid.chain(head) {
                        fresh |= pass.pair::<STRAIGHT, false>(plan, q, &shift, nb.x);
                    }
                }
            }
        }
        pass.stamp(plan, fresh);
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

impl<'a> Pass<'a> {
    /// The pass of a scan of `p` at `t`.
    #[inline(always)]
    fn new(
        p: usize,
        t: f64,
        setup: &'a Setup,
        particles: &'a [Particle],
        collisions: &'a [u32],
    ) -> Self {
        let me = &particles[p];
        let (rp, cp) = setup.flow.advance(&me.r, &me.c, t - me.t);
        Pass {
            p,
            t,
            setup,
            particles,
            collisions,
            screen: Screen::new(&setup.flow, setup.sigma, setup.bx.l.x, &rp, &cp),
            rp,
            cp,
        }
    }

    /// Put into `plan` the partner's collision count of a collision found by this pass (`fresh`,
    /// see [`Pass::pair`]): read once, for the contact the scan kept, instead of for every
    /// contact it found.
    #[inline(always)]
    fn stamp(&self, plan: &mut Plan, fresh: bool) {
        if fresh && let Interaction::Collision { partner, stamp } = &mut plan.contact {
            *stamp = self.collisions[*partner as usize];
        }
    }

    /// Improve `plan` (`p`'s) by the contact with `q`, seen through an image displaced by
    /// `shift`, its x-image chosen as `x` says; `true` if that made `q` the partner, whose
    /// collision count [`Pass::stamp`] then puts into the plan once the scan is done.
    /// Inlined into each of the scan's loops, so that the interior one folds the zero
    /// displacement away. `STRAIGHT` (no drag) goes to [`Pass::straight_pair`] unless every
    /// x-image is to be tried; with `FREE` (neither drag nor shear) that takes the partner's
    /// flight as the straight line, which is what [`crate::physics::trajectory::Flow::advance`]
    /// computes then, without asking the flow which case it is.
    #[inline(always)]
    pub(super) fn pair<const STRAIGHT: bool, const FREE: bool>(
        &self,
        plan: &mut Plan,
        q: usize,
        shift: &Vec3,
        x: XImage,
    ) -> bool {
        let (t, setup) = (self.t, self.setup);
        if STRAIGHT && x != XImage::Every {
            return self.straight_pair::<FREE>(plan, q, shift, x);
        }
        if q == self.p {
            return false;
        }
        let other = &self.particles[q];
        let end = min_num(plan.full_at(), other.full_at);
        if end <= t {
            return false;
        }
        let (w, age) = (end - t, t - other.t);
        let stored = (&other.r, &other.c, age);
        let mut shift = *shift;
        let accel = self.screen.partner_acceleration(&other.c, age + w);
        if x == XImage::Nearest {
            shift.x += self
                .screen
                .checked_x_image(stored, &shift, accel)
                .unwrap_or_else(|| {
                    let x = setup.flow.advance(&other.r, &other.c, age).0.x;
                    self.screen.nearest_x_image_at(x, &shift)
                });
        }
        let any_x_image = x == XImage::Every;
        if !self.screen.near(stored, w, &shift, any_x_image, accel) {
            return false;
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
            Contact::At(u) => self.partnered(plan, q, t + u),
            Contact::Recheck(u) => {
                plan.contact_t = t + u;
                plan.contact = Interaction::Recheck;
                false
            }
            Contact::None => false,
        }
    }

    /// [`Pass::pair`] on straight paths through a given or nearest x-image: the closed-form
    /// contact without the screen, and one branch, rarely taken, on its outcome. The screen only
    /// ever spares a contact search that would find nothing, and this quadratic costs no more
    /// than the screen's own.
    #[inline(always)]
    fn straight_pair<const FREE: bool>(
        &self,
        plan: &mut Plan,
        q: usize,
        shift: &Vec3,
        x: XImage,
    ) -> bool {
        let (t, setup) = (self.t, self.setup);
        let other = &self.particles[q];
        let end = min_num(plan.full_at(), other.full_at);
        let (w, age) = (end - t, t - other.t);
        let mut shift = *shift;
        if x == XImage::Nearest {
            shift.x += self
                .screen
                .nearest_x_image((&other.r, &other.c, age), &shift);
        }
        let (rq, cq) = if FREE {
            (other.r + age * other.c, other.c)
        } else {
            setup.flow.advance(&other.r, &other.c, age)
        };
        let dr = self.rp - rq - shift;
        let dc = self.cp - cq;
        let sigma2 = setup.sigma * setup.sigma;
        let (u, hit) = straight_contact_masked(setup.flow.shear, &dr, &dc, sigma2, w);
        // `end > t`: a window that has not closed.
        if !(hit & (q != self.p) & (w > 0.0)) {
            return false;
        }
        self.partnered(plan, q, t + u)
    }

    /// Make `q` the partner of `plan`'s collision at `time`, its count left for
    /// [`Pass::stamp`] (asked for now); `true`, for [`Pass::pair`] to return.
    #[inline(always)]
    fn partnered(&self, plan: &mut Plan, q: usize, time: f64) -> bool {
        plan.contact_t = time;
        plan.contact = Interaction::Collision {
            partner: q as u32,
            stamp: 0,
        };
        crate::prefetch(&self.collisions[q]);
        true
    }
}
