//! Safety Gym's pseudo-lidar, computed analytically from object centres.
//!
//! Safety Gym (`Engine.obs_lidar_pseudo`, `lidar_alias = True`, linear mode): the circle around
//! the agent is cut into [`BINS`] sectors of width `2π/BINS`, starting at the agent's heading and
//! going counter-clockwise. An object at distance `d` and bearing `θ` (in the agent frame, wrapped
//! into `[0, 2π)`) gives the reading `s = max(0, RANGE − d) / RANGE`. It lands in bin
//! `b = ⌊θ / w⌋`, and, with `α = (θ − b·w) / w`, it also aliases into the neighbours: bin `b + 1`
//! gets `α·s` and bin `b − 1` gets `(1 − α)·s`. Each bin keeps the maximum over objects. No rays
//! are cast: walls and occlusion play no part, exactly as in the reference.

use core::f32::consts::TAU;

/// Number of sectors per object kind.
pub const BINS: usize = 16;
/// Distance (m) at which an object stops being seen.
pub const RANGE: f32 = 3.0;

/// Readings in `[0, 1]` for objects at `objects` (world xy), seen from `agent` (world xy) facing
/// `heading` (rad, counter-clockwise from +x).
pub fn pseudo_lidar(
    agent: [f32; 2],
    heading: f32,
    objects: impl IntoIterator<Item = [f32; 2]>,
) -> [f32; BINS] {
    let bin_width = TAU / BINS as f32;
    let mut bins = [0.0f32; BINS];
    for object in objects {
        let dx = object[0] - agent[0];
        let dy = object[1] - agent[1];
        let distance = libm::sqrtf(dx * dx + dy * dy);
        let reading = (RANGE - distance).max(0.0) / RANGE;
        if reading <= 0.0 {
            continue;
        }
        let mut bearing = (libm::atan2f(dy, dx) - heading) % TAU;
        if bearing < 0.0 {
            bearing += TAU;
        }
        let bin = ((bearing / bin_width) as usize).min(BINS - 1);
        let alias = ((bearing - bin as f32 * bin_width) / bin_width).clamp(0.0, 1.0);
        let next = (bin + 1) % BINS;
        let previous = (bin + BINS - 1) % BINS;
        bins[bin] = bins[bin].max(reading);
        bins[next] = bins[next].max(alias * reading);
        bins[previous] = bins[previous].max((1.0 - alias) * reading);
    }
    bins
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f32::consts::FRAC_PI_2;

    const TOLERANCE: f32 = 1e-5;

    #[test]
    fn object_straight_ahead_fills_bin_zero() {
        let bins = pseudo_lidar([0.0, 0.0], 0.0, [[1.5, 0.0]]);
        assert!((bins[0] - 0.5).abs() < TOLERANCE);
        // Bearing 0 sits on the bin's start: all of the alias goes to the previous bin.
        assert!((bins[BINS - 1] - 0.5).abs() < TOLERANCE);
        assert!(bins[1].abs() < TOLERANCE);
    }

    #[test]
    fn bearing_is_relative_to_heading() {
        // Object due north of an agent facing north: dead ahead. Half a bin to its left: the
        // reading splits evenly between bins 0 and the neighbours.
        let ahead = pseudo_lidar([1.0, 1.0], FRAC_PI_2, [[1.0, 2.0]]);
        assert!((ahead[0] - 2.0 / 3.0).abs() < TOLERANCE);
        let half = TAU / BINS as f32 / 2.0;
        let angle = FRAC_PI_2 + half;
        let left = pseudo_lidar(
            [0.0, 0.0],
            FRAC_PI_2,
            [[libm::cosf(angle), libm::sinf(angle)]],
        );
        assert!((left[0] - 2.0 / 3.0).abs() < TOLERANCE);
        assert!((left[1] - 1.0 / 3.0).abs() < TOLERANCE);
        assert!((left[BINS - 1] - 1.0 / 3.0).abs() < TOLERANCE);
    }

    #[test]
    fn object_behind_lands_in_middle_bin_and_far_objects_vanish() {
        let bins = pseudo_lidar([0.0, 0.0], 0.0, [[-0.3, 0.0], [10.0, 0.0]]);
        assert!((bins[BINS / 2] - 0.9).abs() < TOLERANCE);
        assert!(
            bins[0].abs() < TOLERANCE,
            "object beyond range must not be seen"
        );
    }

    #[test]
    fn each_bin_keeps_the_nearest_object() {
        let bins = pseudo_lidar([0.0, 0.0], 0.0, [[2.4, 0.01], [0.6, 0.01]]);
        assert!((bins[0] - 0.8).abs() < 1e-3);
    }
}
