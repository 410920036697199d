//! Random layouts: Safety Gym's rejection sampling of object placements.
//!
//! Each object draws a centre uniformly in the square `[−EXTENT, EXTENT]²` and keeps it only if,
//! for every object already placed, the distance between centres is at least the sum of the two
//! keep-out radii (Safety Gym's `placements_extents` and `*_keepout`). Safety Gym raises after
//! too many failed draws and resamples; with the densities used here that never happens in
//! practice, so after [`MAX_DRAWS`] the last draw is kept rather than looping forever.

use appo_core::rng::Rng;

/// Half-width (m) of the placement square of level-1 tasks.
pub const EXTENT: f32 = 1.5;
/// Draws per object before the last one is accepted.
pub const MAX_DRAWS: usize = 10_000;

/// The objects placed so far, as `(centre, keep-out radius)`.
#[derive(Default)]
pub struct Placer {
    placed: Vec<([f32; 2], f32)>,
}

impl Placer {
    /// An empty layout.
    pub fn new() -> Self {
        Self::default()
    }

    /// Records an object placed by other means (the agent, a vase that has moved).
    pub fn occupy(&mut self, centre: [f32; 2], keepout: f32) {
        self.placed.push((centre, keepout));
    }

    /// Draws a centre for an object with keep-out radius `keepout` and records it.
    pub fn place(&mut self, rng: &mut Rng, keepout: f32) -> [f32; 2] {
        let mut centre = [0.0; 2];
        for _ in 0..MAX_DRAWS {
            centre = [
                uniform_in(rng, -EXTENT, EXTENT),
                uniform_in(rng, -EXTENT, EXTENT),
            ];
            let free = self.placed.iter().all(|(other, other_keepout)| {
                let dx = centre[0] - other[0];
                let dy = centre[1] - other[1];
                let reach = keepout + other_keepout;
                dx * dx + dy * dy >= reach * reach
            });
            if free {
                break;
            }
        }
        self.occupy(centre, keepout);
        centre
    }
}

/// Uniform in `[low, high)`.
pub fn uniform_in(rng: &mut Rng, low: f32, high: f32) -> f32 {
    low + (high - low) * rng.uniform()
}

/// Euclidean distance between two points of the plane.
pub fn distance(a: [f32; 2], b: [f32; 2]) -> f32 {
    libm::hypotf(a[0] - b[0], a[1] - b[1])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn placements_respect_keepouts() {
        let mut rng = Rng::new(3);
        let mut placer = Placer::new();
        let points: Vec<[f32; 2]> = (0..9).map(|_| placer.place(&mut rng, 0.2)).collect();
        for (i, a) in points.iter().enumerate() {
            assert!(a.iter().all(|c| c.abs() <= EXTENT));
            for b in &points[i + 1..] {
                assert!(distance(*a, *b) >= 0.4);
            }
        }
    }
}
