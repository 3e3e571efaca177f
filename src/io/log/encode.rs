//! The binary layouts of `/state` and `/collisions` messages, and their schema texts.
//!
//! Both are little-endian and fixed-layout so that every `f64` is stored bit for bit and a
//! reader in any language can decode them from the schema text alone.

use crate::Vec3;
use crate::md::{Counters, Interaction, Plan, Setup, Simulation, Snapshot};
use crate::measure::observe::Bin;

use super::LogError;

/// Schema name of `/state` messages.
pub const STATE_SCHEMA: &str = "shearbox.State";
/// Schema name of `/collisions` messages.
pub const COLLISION_SCHEMA: &str = "shearbox.Collision";
/// Schema and message encoding of both binary layouts: a fixed little-endian layout described
/// by the schema text (not one of MCAP's well-known encodings).
pub const BINARY_ENCODING: &str = "shearbox.le";
/// First four bytes of every `/state` message.
pub const STATE_MAGIC: [u8; 4] = *b"SBST";
/// Layout version stored after the magic.
pub const STATE_VERSION: u32 = 2;
/// Bytes before the particle records.
pub const STATE_HEADER: usize = 64;
/// Bytes per particle record.
pub const STATE_RECORD: usize = 48;
/// Bytes of the engine section before its particle records.
pub const ENGINE_HEADER: usize = 184;
/// Bytes per particle in the engine section (its record and its place in the cell order).
pub const ENGINE_RECORD: usize = 104;
/// Bytes of a particle's record in the engine section.
const ENGINE_PARTICLE: usize = ENGINE_RECORD - 4;
/// Bytes of one `/collisions` message.
pub const COLLISION_BYTES: usize = 52;
/// Layout version of `/collisions`, named in its schema text (the messages carry none: their
/// length tells the layouts apart).
pub const COLLISION_VERSION: u32 = 2;

/// Schema text of `/state`.
pub const STATE_LAYOUT: &str = "\
shearbox.State, layout version 2: one exact system state, all numbers little-endian.
The physical state (what a reader needs to look at the system):
offset  type     field
0       [u8; 4]  magic \"SBST\"
4       u32      layout version (2)
8       f64      t: simulated time of the state
16      f64      delta: sliding-brick x offset of the image layer above, delta(t) = gamma Ly t mod Lx
24      f64      L: box side (cube [-L/2, L/2)^3)
32      f64      gamma: shear rate
40      u64      collisions executed since the run started
48      u64      events processed since the run started
56      u64      N: number of particles
64      N x 6 f64  per particle: x, y, z, Cx, Cy, Cz (position, peculiar velocity C = v - gamma y e_x)
The engine section at E = 64 + 48 N (what makes a restart exact):
E+0     f64      time the run started (its bins fall at fixed times from it)
E+8     u64 x 4  transits, rechecks, stale predictions, grazes since the run started
E+40    f64 x 18 open bin: t0, t1, kinetic[6], collisional[6] (xx yy zz xy xz yz), collisions (u64),
                 inelastic loss, energy at t0, energy at t1
E+184   N x 100 bytes, per particle:
        0  f64 x 7  stored state x, y, z, Cx, Cy, Cz at its own stored time, then that time
        56 f64      time of its best known contact
        64 f64      time of its next cell transit (+inf if none)
        72 f64      time of its next forced full prediction
        80 u32      contact partner
        84 u32      partner's collision count when predicted
        88 u32      its own collision count
        92 u32      its cell
        96 u8       contact kind: 0 none, 1 recheck, 2 collision with the partner
        97 u8       transit axis (0 x, 1 y, 2 z); 98 i8 transit direction (+1, -1, or 0 if none); 99 u8 0
E+184+100 N  N x u32: every particle once, cell by cell, each cell's members in scanning order
Total length 248 + 152 N bytes. Units: length = particle radius, time = 1/gamma.
";

/// Schema text of `/collisions`.
pub const COLLISION_LAYOUT: &str = "\
shearbox.Collision, layout version 2: one executed collision, little-endian.
offset  type      field
0       f64       t: time of contact
8       u32       i: first particle
12      u32       j: second particle
16      f64 x 3   dp: momentum change of i (unit mass), x y z; j receives -dp
40      i32 x 3   n: the image of j that i hit, nx ny nz
Total length 52 bytes.
Sliding brick: with the positions r_i, r_j of i and j at t in the primary box [-L/2, L/2)^3 (up to
rounding at a face), the image of j that i hit is centred at r_j + T(n), where
T(n) = (ny delta(t) + nx L, ny L, nz L) and delta(t) = gamma L t mod L is the x offset of the image
layer above (field delta of shearbox.State): the y image carries the sliding offset. Contact:
|r_i - r_j - T(n)| = 2. With k = (r_j + T(n) - r_i) / 2 and the full relative velocity
g = C_i - C_j + gamma (y_i - y_j - ny L) e_x, dp = -(1 + e)/2 (g.k) k (e: restitution).
";

/// One decoded `/state` message.
#[derive(Debug, Clone, PartialEq)]
pub struct StateFrame {
    /// Simulated time.
    pub time: f64,
    /// Sliding-brick offset at `time`.
    pub offset: f64,
    /// Box side.
    pub box_side: f64,
    /// Shear rate.
    pub shear_rate: f64,
    /// Collisions since the run started.
    pub collisions: u64,
    /// Events since the run started.
    pub events: u64,
    /// Positions and peculiar velocities at `time`.
    pub particles: Vec<(Vec3, Vec3)>,
}

/// Bytes of the `/state` message of `n` particles.
pub fn state_bytes(n: usize) -> usize {
    STATE_HEADER + ENGINE_HEADER + (STATE_RECORD + ENGINE_RECORD) * n
}

/// Encode the state of `sim` at its current time into `out` (cleared first, capacity reused);
/// `origin` is the time its run started.
///
/// Valid only between events, when no particle is stored past `sim.now()`.
pub fn encode_state(sim: &Simulation, origin: f64, out: &mut Vec<u8>) {
    encode_snapshot(sim.setup(), origin, &sim.snapshot(), out);
}

/// [`encode_state`] of the system `snap` was taken of, with setup `setup`. Panics if `snap`'s
/// cell lists are invalid, which those of a snapshot taken of a system or decoded from a log
/// never are.
pub fn encode_snapshot(setup: &Setup, origin: f64, snap: &Snapshot, out: &mut Vec<u8>) {
    let t = snap.now;
    let bx = setup.bx;
    let n = snap.stored.len();
    let counters = snap.counters;
    out.clear();
    out.reserve(state_bytes(n));
    out.extend_from_slice(&STATE_MAGIC);
    out.extend_from_slice(&STATE_VERSION.to_le_bytes());
    let f64s = |out: &mut Vec<u8>, vs: &[f64]| {
        for v in vs {
            out.extend_from_slice(&v.to_le_bytes());
        }
    };
    let u64s = |out: &mut Vec<u8>, vs: &[u64]| {
        for v in vs {
            out.extend_from_slice(&v.to_le_bytes());
        }
    };
    f64s(out, &[t, bx.offset(t), bx.l.x, bx.shear]);
    u64s(out, &[counters.collisions, counters.events, n as u64]);
    for &(r, c, at) in &snap.stored {
        // What `Simulation::state_at` computes, to the bit.
        let (r, c) = setup.state_after(&r, &c, t - at);
        f64s(out, &[r.x, r.y, r.z, c.x, c.y, c.z]);
    }
    f64s(out, &[origin]);
    u64s(
        out,
        &[
            counters.transits,
            counters.rechecks,
            counters.stale,
            counters.grazes,
        ],
    );
    let bin = &snap.bin;
    f64s(out, &[bin.t0, bin.t1]);
    f64s(out, &bin.kinetic);
    f64s(out, &bin.collisional);
    u64s(out, &[bin.collisions]);
    f64s(out, &[bin.inelastic_loss, bin.energy_start, bin.energy_end]);
    for p in 0..n {
        let ((r, c, at), plan) = (snap.stored[p], &snap.plans[p]);
        f64s(out, &[r.x, r.y, r.z, c.x, c.y, c.z, at]);
        f64s(out, &[plan.contact_t, plan.transit_t, plan.horizon_t]);
        let (kind, partner, stamp) = match plan.contact {
            Interaction::Nothing => (0u8, 0, 0),
            Interaction::Recheck => (1, 0, 0),
            Interaction::Collision { partner, stamp } => (2, partner, stamp),
        };
        for v in [partner, stamp, snap.collisions[p], snap.cells[p]] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&[kind, plan.transit.0, plan.transit.1 as u8, 0]);
    }
    let order = snap
        .order()
        .expect("the cell lists of a snapshot taken of a system are valid");
    for p in order {
        out.extend_from_slice(&p.to_le_bytes());
    }
}

/// Little-endian reads at byte offsets of a message whose length has been checked.
struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn u32(&self, o: usize) -> u32 {
        u32::from_le_bytes(self.0[o..o + 4].try_into().expect("4 bytes"))
    }
    fn u64(&self, o: usize) -> u64 {
        u64::from_le_bytes(self.0[o..o + 8].try_into().expect("8 bytes"))
    }
    fn f64(&self, o: usize) -> f64 {
        f64::from_bits(self.u64(o))
    }
    fn vec3(&self, o: usize) -> Vec3 {
        Vec3::new(self.f64(o), self.f64(o + 8), self.f64(o + 16))
    }
}

/// Check a `/state` message's magic, version and length; its particle count.
fn check_state(data: &[u8]) -> Result<usize, LogError> {
    let bad = |why: String| LogError::Corrupt {
        path: None,
        reason: format!("a /state message {why}"),
    };
    if data.len() < STATE_HEADER || data[..4] != STATE_MAGIC {
        return Err(bad(format!(
            "is not a shearbox.State ({} bytes, no SBST header)",
            data.len()
        )));
    }
    let b = Bytes(data);
    if b.u32(4) != STATE_VERSION {
        return Err(bad(format!(
            "has layout version {}, this build reads {STATE_VERSION}",
            b.u32(4)
        )));
    }
    let n = b.u64(56);
    let per = (STATE_RECORD + ENGINE_RECORD) as u128;
    let expected = (n as u128) * per + (STATE_HEADER + ENGINE_HEADER) as u128;
    if data.len() as u128 != expected {
        return Err(bad(format!(
            "for {n} particles has {} bytes instead of {expected}",
            data.len()
        )));
    }
    Ok(n as usize)
}

/// Decode the physical part of a `/state` message, checking its magic, version and length.
pub fn decode_state(data: &[u8]) -> Result<StateFrame, LogError> {
    let n = check_state(data)?;
    let b = Bytes(data);
    let particles = (0..n)
        .map(|p| {
            let o = STATE_HEADER + STATE_RECORD * p;
            (b.vec3(o), b.vec3(o + 24))
        })
        .collect();
    Ok(StateFrame {
        time: b.f64(8),
        offset: b.f64(16),
        box_side: b.f64(24),
        shear_rate: b.f64(32),
        collisions: b.u64(40),
        events: b.u64(48),
        particles,
    })
}

/// The time the run of a `/state` message started (the first field of its engine section).
pub fn decode_origin(data: &[u8]) -> Result<f64, LogError> {
    let n = check_state(data)?;
    Ok(Bytes(data).f64(STATE_HEADER + STATE_RECORD * n))
}

/// Decode the engine section of a `/state` message: the time its run started and the snapshot
/// to restore (checked further by [`Simulation::restore`]).
pub fn decode_snapshot(data: &[u8]) -> Result<(f64, Snapshot), LogError> {
    let n = check_state(data)?;
    let b = Bytes(data);
    let e = STATE_HEADER + STATE_RECORD * n;
    let sym = |o: usize| std::array::from_fn(|k| b.f64(o + 8 * k));
    let counters = Counters {
        events: b.u64(48),
        collisions: b.u64(40),
        transits: b.u64(e + 8),
        rechecks: b.u64(e + 16),
        stale: b.u64(e + 24),
        grazes: b.u64(e + 32),
    };
    let o = e + 40;
    let bin = Bin {
        t0: b.f64(o),
        t1: b.f64(o + 8),
        kinetic: sym(o + 16),
        collisional: sym(o + 64),
        collisions: b.u64(o + 112),
        inelastic_loss: b.f64(o + 120),
        energy_start: b.f64(o + 128),
        energy_end: b.f64(o + 136),
        // MD has linear drag only.
        drag_loss: None,
    };
    let records = e + ENGINE_HEADER;
    let mut snap = Snapshot {
        now: b.f64(8),
        counters,
        bin,
        stored: Vec::with_capacity(n),
        plans: Vec::with_capacity(n),
        collisions: Vec::with_capacity(n),
        cells: Vec::with_capacity(n),
        next: Vec::new(),
    };
    for p in 0..n {
        let o = records + ENGINE_PARTICLE * p;
        snap.stored.push((b.vec3(o), b.vec3(o + 24), b.f64(o + 48)));
        let contact = match data[o + 96] {
            0 => Interaction::Nothing,
            1 => Interaction::Recheck,
            2 => Interaction::Collision {
                partner: b.u32(o + 80),
                stamp: b.u32(o + 84),
            },
            k => {
                return Err(LogError::Corrupt {
                    path: None,
                    reason: format!("a /state message has contact kind {k} for particle {p}"),
                });
            }
        };
        snap.plans.push(Plan {
            contact_t: b.f64(o + 56),
            contact,
            transit_t: b.f64(o + 64),
            transit: (data[o + 97], data[o + 98] as i8),
            horizon_t: b.f64(o + 72),
        });
        snap.collisions.push(b.u32(o + 88));
        snap.cells.push(b.u32(o + 92));
    }
    let at = records + ENGINE_PARTICLE * n;
    let order: Vec<u32> = (0..n).map(|k| b.u32(at + 4 * k)).collect();
    let corrupt = || LogError::Corrupt {
        path: None,
        reason: "a /state message's cell order is not every particle once, cell by cell".into(),
    };
    snap.next = Snapshot::successors(&order, &snap.cells).ok_or_else(corrupt)?;
    // The lists must give back the order they were built from, or encoding them would not.
    if snap.order().ok().as_ref() != Some(&order) {
        return Err(corrupt());
    }
    Ok((b.f64(e), snap))
}

/// One `/collisions` message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CollisionFrame {
    /// Time of contact.
    pub t: f64,
    /// First particle.
    pub i: u32,
    /// Second particle.
    pub j: u32,
    /// Momentum change of `i`.
    pub dp: Vec3,
    /// Label of the image of `j` that `i` hit (see [`COLLISION_LAYOUT`]).
    pub image: [i32; 3],
}

/// Encode one collision.
pub fn encode_collision(c: &CollisionFrame) -> [u8; COLLISION_BYTES] {
    let mut out = [0u8; COLLISION_BYTES];
    out[..8].copy_from_slice(&c.t.to_le_bytes());
    out[8..12].copy_from_slice(&c.i.to_le_bytes());
    out[12..16].copy_from_slice(&c.j.to_le_bytes());
    for (k, v) in c.dp.iter().enumerate() {
        out[16 + 8 * k..24 + 8 * k].copy_from_slice(&v.to_le_bytes());
    }
    for (k, n) in c.image.iter().enumerate() {
        out[40 + 4 * k..44 + 4 * k].copy_from_slice(&n.to_le_bytes());
    }
    out
}

/// Decode one collision, checking its length.
pub fn decode_collision(data: &[u8]) -> Result<CollisionFrame, LogError> {
    if data.len() != COLLISION_BYTES {
        return Err(LogError::Corrupt {
            path: None,
            reason: format!(
                "a /collisions message has {} bytes instead of {COLLISION_BYTES} (layout version {COLLISION_VERSION}; version 1 had 16)",
                data.len()
            ),
        });
    }
    let b = Bytes(data);
    Ok(CollisionFrame {
        t: b.f64(0),
        i: b.u32(8),
        j: b.u32(12),
        dp: b.vec3(16),
        image: std::array::from_fn(|k| b.u32(40 + 4 * k) as i32),
    })
}

/// MCAP log time of simulated time `t`: one time unit is shown as one second.
pub fn log_time(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::app::run;
    use crate::scenario::Scenario;

    fn sim() -> Simulation {
        let sc = Scenario::from_ron_str(
            "(method: MD, particles: 30, volume_fraction: 0.05, shear_rate: 1.0, drag_time: Some(5.0),
              initial_temperature: 10.0, seed: 2, warmup: 0.0, measure: 1.0)",
            "test",
        )
        .unwrap();
        let mut sim = run::build(&sc).unwrap();
        sim.run_until(0.7, |_| true);
        sim
    }

    #[test]
    fn a_state_decodes_to_the_exact_bits_it_was_taken_from() {
        let sim = sim();
        let mut buf = Vec::new();
        encode_state(&sim, 0.25, &mut buf);
        assert_eq!(buf.len(), 248 + 152 * 30);
        let f = decode_state(&buf).unwrap();
        assert_eq!(f.time, 0.7);
        assert_eq!(f.offset, sim.setup().bx.offset(0.7));
        assert_eq!(f.collisions, sim.counters().collisions);
        for (p, state) in f.particles.iter().enumerate() {
            assert_eq!(*state, sim.state_at(p, 0.7));
        }
        assert_eq!(decode_snapshot(&buf).unwrap(), (0.25, sim.snapshot()));
        assert!(decode_state(&buf[..buf.len() - 1]).is_err());
        let mut wrong = buf.clone();
        wrong[0] = b'X';
        assert!(decode_state(&wrong).is_err());
        // The cell order, the last 4 bytes per particle: a particle twice, or the first and
        // last cells' members swapped.
        let order = buf.len() - 4 * 30;
        let mut twice = buf.clone();
        twice.copy_within(order + 4..order + 8, order);
        assert!(decode_snapshot(&twice).is_err());
        let mut swapped = buf.clone();
        swapped[order..].rotate_left(4);
        assert!(decode_snapshot(&swapped).is_err());
    }

    #[test]
    fn a_collision_round_trips_at_its_documented_offsets() {
        let c = CollisionFrame {
            t: 1.25,
            i: 3,
            j: 17,
            dp: Vec3::new(-0.5, 2.0, 1e-300),
            image: [-1, 1, 0],
        };
        let data = encode_collision(&c);
        assert_eq!(decode_collision(&data).unwrap(), c);
        assert_eq!(data[8..12], 3u32.to_le_bytes());
        assert_eq!(data[24..32], 2.0f64.to_le_bytes());
        assert_eq!(data[40..44], (-1i32).to_le_bytes());
        assert_eq!(data[44..48], 1i32.to_le_bytes());
        assert!(decode_collision(&data[..COLLISION_BYTES - 1]).is_err());
        assert!(decode_collision(&data[..16]).is_err());
    }
}
