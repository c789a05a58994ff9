//! Retraining one (class, task) from 5 exemplars: the work the service does after an upload.
//! The exemplars are the expert's marking of sim's training instance at five yaws and
//! sampling seeds.

use criterion::{criterion_group, criterion_main, Criterion};
use keygrasp::geometry::{Isometry3, UnitQuaternion, Vector3};
use keygrasp::sim::{make_instance, TRAINING_INSTANCE};
use keygrasp::store::ModelStore;
use keygrasp::task_model::{train, Exemplar};
use keygrasp::tools::defaults::{expert_exemplar, ExpertConfig};
use nalgebra::Translation3;

const SHIPPED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models");

fn exemplars(class: &str, task: &str) -> Vec<Exemplar> {
    let object = make_instance(class, TRAINING_INSTANCE).expect("training instance");
    (0..5)
        .map(|k| {
            let pose = Isometry3::from_parts(
                Translation3::from(Vector3::new(0.02 * k as f64, -0.01 * k as f64, 0.0)),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.1 * k as f64),
            );
            let placed = object.placed(&pose, 1.0);
            let config = ExpertConfig {
                seed: 100 + k,
                ..ExpertConfig::default()
            };
            expert_exemplar(&placed, task, &config).expect("expert exemplar")
        })
        .collect()
}

fn bench_train(c: &mut Criterion) {
    let store = ModelStore::open(std::path::Path::new(SHIPPED)).expect("shipped models");
    let classes = store.classes().expect("class definitions");
    let mut group = c.benchmark_group("retrain_5_exemplars");
    group.sample_size(10);
    for (class, task) in [("screwdriver", "tool_use"), ("cup", "pour")] {
        let def = &classes[class];
        let set = exemplars(class, task);
        group.bench_function(format!("{class}/{task}"), |b| {
            b.iter(|| train(def, task, &set, 1, 7).expect("training succeeds"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_train);
criterion_main!(benches);
