//! Cost of one simulated control step (one simulated second: ten implicit sub-steps of the RC
//! network, the power model, sensors) — goal ≤ 10 µs. Also the cost of a whole baseline step
//! through the runner's path (policy, apply, step, read).
//!
//! `cargo bench -p thermal-plant --bench plant`

// criterion's `criterion_group!` generates an undocumented `pub fn`.
#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use thermal_plant::{CoreSetting, Plant, Scenario, SimPlant};

fn step(c: &mut Criterion) {
    for scenario in [Scenario::Ground, Scenario::Iss] {
        let mut plant = SimPlant::preset(scenario, 1).unwrap_or_else(|e| panic!("preset: {e}"));
        let settings: Vec<CoreSetting> = (0..plant.num_managed_cores())
            .map(|i| CoreSetting {
                online: i % 7 != 0,
                opp_index: i % 11,
            })
            .collect();
        c.bench_function(
            &format!("plant step ({}, 1 simulated s)", scenario.name()),
            |b| {
                b.iter(|| {
                    plant.step().unwrap_or_else(|e| panic!("step: {e}"));
                    std::hint::black_box(plant.read_sensors_c().ok());
                })
            },
        );
        c.bench_function(&format!("plant apply+step ({})", scenario.name()), |b| {
            b.iter(|| {
                plant
                    .apply(&settings)
                    .unwrap_or_else(|e| panic!("apply: {e}"));
                plant.step().unwrap_or_else(|e| panic!("step: {e}"));
            })
        });
    }
}

criterion_group!(benches, step);
criterion_main!(benches);
