//! Temperature sensors: one per core, each reading its core's hot spot (or, by the `placement`
//! procedure option, the die or the board node) with Gaussian noise and then quantised to the
//! sensor resolution (`reading = round((T + σ·n) / r)·r`, n ~ N(0, 1)).
//!
//! The noise is drawn from the plant's own seeded ChaCha8 stream, one draw per sensor per
//! reading even when σ = 0, so changing σ never shifts the random stream of anything else.

use rand::Rng;
use rand_distr::StandardNormal;

use super::config::{SensorConfig, SensorPlacement};
use super::thermal::NodeTemps;

/// Reads the nodes the sensors are placed on into noisy, quantised sensor values.
/// One sensor per core, on the node `cfg.placement` names.
pub fn read_nodes<R: Rng>(
    cfg: &SensorConfig,
    rng: &mut R,
    temps: &NodeTemps,
    out_c: &mut Vec<f64>,
) {
    let node = match cfg.placement {
        SensorPlacement::Hotspot => return read_into(cfg, rng, &temps.cores_c, out_c),
        SensorPlacement::Die => temps.die_c,
        SensorPlacement::Board => temps.board_c,
    };
    read_into(cfg, rng, &vec![node; temps.cores_c.len()], out_c);
}

/// Reads true temperatures into noisy, quantised sensor values.
pub fn read_into<R: Rng>(cfg: &SensorConfig, rng: &mut R, true_c: &[f64], out_c: &mut Vec<f64>) {
    out_c.clear();
    for &t in true_c {
        let n: f64 = rng.sample(StandardNormal);
        out_c.push(quantise(t + cfg.noise_sd_c * n, cfg.resolution_c));
    }
}

/// Rounds to the nearest multiple of `resolution_c` (no rounding when it is 0).
pub fn quantise(temp_c: f64, resolution_c: f64) -> f64 {
    if resolution_c > 0.0 {
        (temp_c / resolution_c).round() * resolution_c
    } else {
        temp_c
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn readings_are_quantised_and_noisy_with_the_configured_spread() {
        let cfg = SensorConfig {
            noise_sd_c: 0.3,
            resolution_c: 0.5,
            placement: Default::default(),
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let truth = vec![50.1; 16];
        let mut out = Vec::new();
        let (mut sum, mut sum2, mut n) = (0.0, 0.0, 0.0);
        for _ in 0..5000 {
            read_into(&cfg, &mut rng, &truth, &mut out);
            for &r in &out {
                assert_eq!((r / 0.5).fract(), 0.0, "{r} not on the 0.5 °C grid");
                sum += r - 50.1;
                sum2 += (r - 50.1) * (r - 50.1);
                n += 1.0;
            }
        }
        let mean = sum / n;
        let sd = (sum2 / n - mean * mean).sqrt();
        assert!(mean.abs() < 0.02, "bias {mean}");
        // Noise 0.3 plus uniform quantisation error 0.5/√12 ≈ 0.144 → ≈0.333.
        assert!((sd - 0.333).abs() < 0.02, "sd {sd}");
    }

    #[test]
    fn zero_resolution_means_no_rounding() {
        assert_eq!(quantise(50.123, 0.0), 50.123);
        assert_eq!(quantise(50.26, 0.5), 50.5);
    }
}
