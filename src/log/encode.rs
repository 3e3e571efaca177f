//! The binary layouts of `/state` and `/collisions` messages, and their schema texts.
//!
//! Both are little-endian and fixed-layout so that every `f64` is stored bit for bit and a
//! reader in any language can decode them from the schema text alone.

use crate::Vec3;
use crate::md::Simulation;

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
pub const STATE_VERSION: u32 = 1;
/// Bytes before the particle records.
pub const STATE_HEADER: usize = 64;
/// Bytes per particle record.
pub const STATE_RECORD: usize = 48;
/// Bytes of one `/collisions` message.
pub const COLLISION_BYTES: usize = 16;

/// Schema text of `/state`.
pub const STATE_LAYOUT: &str = "\
shearbox.State, layout version 1: one exact system state, all numbers little-endian.
offset  type     field
0       [u8; 4]  magic \"SBST\"
4       u32      layout version (1)
8       f64      t: simulated time of the state
16      f64      delta: sliding-brick x offset of the image layer above, delta(t) = gamma Ly t mod Lx
24      f64      L: box side (cube [-L/2, L/2)^3)
32      f64      gamma: shear rate
40      u64      collisions executed since the run started
48      u64      events processed since the run started
56      u64      N: number of particles
64      N x 6 f64  per particle: x, y, z, Cx, Cy, Cz (position, peculiar velocity C = v - gamma y e_x)
Total length 64 + 48 N bytes. Units: length = particle radius, time = 1/gamma.
";

/// Schema text of `/collisions`.
pub const COLLISION_LAYOUT: &str = "\
shearbox.Collision, layout version 1: one executed collision, little-endian.
offset  type  field
0       f64   t: time of contact
8       u32   i: first particle
12      u32   j: second particle
Total length 16 bytes.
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

/// Encode the state of `sim` at its current time into `out` (cleared first, capacity reused).
///
/// Valid only between events, when no particle is stored past `sim.now()`.
pub fn encode_state(sim: &Simulation, out: &mut Vec<u8>) {
    let t = sim.now();
    let bx = sim.setup().bx;
    let n = sim.particles().len();
    let counters = sim.counters();
    out.clear();
    out.reserve(STATE_HEADER + STATE_RECORD * n);
    out.extend_from_slice(&STATE_MAGIC);
    out.extend_from_slice(&STATE_VERSION.to_le_bytes());
    for v in [t, bx.offset(t), bx.l.x, bx.shear] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    for v in [counters.collisions, counters.events, n as u64] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    for p in 0..n {
        let (r, c) = sim.state_at(p, t);
        for v in [r.x, r.y, r.z, c.x, c.y, c.z] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
}

/// Decode a `/state` message, checking its magic, version and length.
pub fn decode_state(data: &[u8]) -> Result<StateFrame, LogError> {
    let bad = |why: String| LogError::Corrupt {
        reason: format!("a /state message {why}"),
    };
    if data.len() < STATE_HEADER || data[..4] != STATE_MAGIC {
        return Err(bad(format!(
            "is not a shearbox.State ({} bytes, no SBST header)",
            data.len()
        )));
    }
    let u32_at = |o: usize| u32::from_le_bytes(data[o..o + 4].try_into().expect("4 bytes"));
    let u64_at = |o: usize| u64::from_le_bytes(data[o..o + 8].try_into().expect("8 bytes"));
    let f64_at = |o: usize| f64::from_bits(u64_at(o));
    if u32_at(4) != STATE_VERSION {
        return Err(bad(format!(
            "has layout version {}, this build reads {STATE_VERSION}",
            u32_at(4)
        )));
    }
    let n = u64_at(56);
    let expected = (n as u128) * STATE_RECORD as u128 + STATE_HEADER as u128;
    if data.len() as u128 != expected {
        return Err(bad(format!(
            "for {n} particles has {} bytes instead of {expected}",
            data.len()
        )));
    }
    let particles = (0..n as usize)
        .map(|p| {
            let o = STATE_HEADER + STATE_RECORD * p;
            let v = |k: usize| f64_at(o + 8 * k);
            (Vec3::new(v(0), v(1), v(2)), Vec3::new(v(3), v(4), v(5)))
        })
        .collect();
    Ok(StateFrame {
        time: f64_at(8),
        offset: f64_at(16),
        box_side: f64_at(24),
        shear_rate: f64_at(32),
        collisions: u64_at(40),
        events: u64_at(48),
        particles,
    })
}

/// Encode one collision.
pub fn encode_collision(t: f64, i: usize, j: usize) -> [u8; COLLISION_BYTES] {
    let mut out = [0u8; COLLISION_BYTES];
    out[..8].copy_from_slice(&t.to_le_bytes());
    out[8..12].copy_from_slice(&(i as u32).to_le_bytes());
    out[12..].copy_from_slice(&(j as u32).to_le_bytes());
    out
}

/// Decode one collision: `(t, i, j)`.
pub fn decode_collision(data: &[u8]) -> Result<(f64, u32, u32), LogError> {
    if data.len() != COLLISION_BYTES {
        return Err(LogError::Corrupt {
            reason: format!(
                "a /collisions message has {} bytes instead of {COLLISION_BYTES}",
                data.len()
            ),
        });
    }
    let t = f64::from_le_bytes(data[..8].try_into().expect("8 bytes"));
    let i = u32::from_le_bytes(data[8..12].try_into().expect("4 bytes"));
    let j = u32::from_le_bytes(data[12..].try_into().expect("4 bytes"));
    Ok((t, i, j))
}

/// MCAP log time of simulated time `t`: one time unit is shown as one second.
pub fn log_time(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run;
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
        encode_state(&sim, &mut buf);
        assert_eq!(buf.len(), STATE_HEADER + STATE_RECORD * 30);
        let f = decode_state(&buf).unwrap();
        assert_eq!(f.time, 0.7);
        assert_eq!(f.offset, sim.setup().bx.offset(0.7));
        assert_eq!(f.collisions, sim.counters().collisions);
        for (p, state) in f.particles.iter().enumerate() {
            assert_eq!(*state, sim.state_at(p, 0.7));
        }
        assert!(decode_state(&buf[..buf.len() - 1]).is_err());
        let mut wrong = buf.clone();
        wrong[0] = b'X';
        assert!(decode_state(&wrong).is_err());
    }

    #[test]
    fn a_collision_round_trips() {
        let data = encode_collision(1.25, 3, 17);
        assert_eq!(decode_collision(&data).unwrap(), (1.25, 3, 17));
        assert!(decode_collision(&data[..15]).is_err());
    }
}
