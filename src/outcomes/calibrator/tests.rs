use super::*;

fn s(score: f64, success: bool) -> CalibrationSample {
    CalibrationSample { score, success }
}

fn h(stability: f64, held: bool) -> HoldSample {
    HoldSample { stability, held }
}

/// A prior where success rises with the score for cup/pour and cup/handover, and holding
/// rises with stability for the cup.
fn calibrator() -> Calibrator {
    let mut prior = BTreeMap::new();
    let rising = |offset: f64| -> Vec<CalibrationSample> {
        (0..40)
            .map(|i| {
                let x = i as f64 / 40.0;
                s(x, x > offset + 0.1 * ((i * 7) % 5) as f64 / 5.0)
            })
            .collect()
    };
    prior.insert("cup/pour".to_string(), rising(0.4));
    prior.insert("cup/handover".to_string(), rising(0.2));
    let mut hold = BTreeMap::new();
    hold.insert(
        "cup".to_string(),
        (0..40)
            .map(|i| h(i as f64 / 40.0, i % 4 != 0 && i > 8))
            .collect(),
    );
    Calibrator::new(Some(CalibrationFile::new("test".into(), prior, hold)))
}

#[test]
fn reports_move_the_estimate_and_count_apart() {
    let mut prior = BTreeMap::new();
    prior.insert("cup/pour".to_string(), vec![s(0.5, false), s(0.6, true)]);
    let mut c = Calibrator::new(Some(CalibrationFile::new(
        "test".into(),
        prior,
        BTreeMap::new(),
    )));
    let before = c.estimate("cup/pour", 1, 0.55);
    assert_eq!((before.sim_samples, before.reported_samples), (2, 0));
    assert_eq!(before.event, SuccessEvent::HeldAndTaskMet);
    for _ in 0..8 {
        c.report("cup/pour", 1, s(0.5, true));
    }
    let after = c.estimate("cup/pour", 1, 0.5);
    assert_eq!(after.reported_samples, 8);
    assert!(after.probability > 0.8, "{after:?}");
    // Another version's reports do not count.
    assert_eq!(c.estimate("cup/pour", 2, 0.5).reported_samples, 0);
    // A key without a prior of its own takes every key's, and says so.
    assert_eq!(c.estimate("mug/pour", 1, 0.5).key, "*");
}

#[test]
fn hold_estimate_is_of_holding_monotone_and_learns_from_reports() {
    let mut c = calibrator();
    let low = c.estimate_hold("cup", 0.1);
    let high = c.estimate_hold("cup", 0.9);
    assert_eq!(low.event, SuccessEvent::Held);
    assert_eq!(low.event.key(), "held");
    assert_eq!((low.key.as_str(), low.method), ("cup", "isotonic"));
    assert_eq!((low.sim_samples, low.reported_samples), (40, 0));
    assert!(
        low.probability < 0.2 && high.probability > 0.6,
        "{low:?} {high:?}"
    );
    let mut last = 0.0;
    for i in 0..=50 {
        let p = c.estimate_hold("cup", i as f64 / 50.0).probability;
        assert!((0.0..=1.0).contains(&p) && p >= last - 1e-12, "{i}: {p}");
        last = p;
    }
    // Real drops at high stability pull the estimate down; any task's or version's count.
    // Spread over 0.9–0.975: forty drops at one stability are pooled into one isotonic step
    // with the prior's holds there, and barely move the estimate at 0.9.
    for i in 0..40 {
        c.report_hold("cup", h(0.9 + 0.025 * (i % 4) as f64, false));
    }
    let after = c.estimate_hold("cup", 0.9);
    assert_eq!(after.reported_samples, 40);
    assert!(after.probability < high.probability - 0.2, "{after:?}");
    // A class without samples takes every class's, and says so.
    let other = c.estimate_hold("spoon", 0.9);
    assert_eq!((other.key.as_str(), other.sim_samples), ("*", 40));
    assert_eq!(other.reported_samples, 40);
}

#[test]
fn a_prior_without_hold_samples_says_nothing_stands_behind_the_hold_figure() {
    let mut prior = BTreeMap::new();
    prior.insert("cup/pour".to_string(), vec![s(0.5, true)]);
    let mut c = Calibrator::new(Some(CalibrationFile::new(
        "old".into(),
        prior,
        BTreeMap::new(),
    )));
    let e = c.estimate_hold("cup", 0.7);
    assert_eq!((e.method, e.probability, e.sim_samples), ("none", 0.5, 0));
    c.report_hold("cup", h(0.7, true));
    let e = c.estimate_hold("cup", 0.7);
    assert_eq!(
        (e.method, e.key.as_str(), e.reported_samples),
        ("isotonic", "cup", 1)
    );
    assert_eq!(e.probability, 1.0);
}

fn sequence(c: &Calibrator, p1_part: f64, factors: [f64; 2]) -> SuccessEstimate {
    // w1 = 0.2, w2 = 0.2, w3 = 0.6, w4 = 0: total = 0.2·p1 + 0.2·p2 + 0.6·p3.
    let p3 = factors[0] * factors[1];
    let total = 0.2 * p1_part + 0.2 * 0.8 + 0.6 * p3;
    let parts: Vec<SequencePart> = ["pour", "handover"]
        .iter()
        .zip(factors)
        .map(|(t, f)| SequencePart {
            key: format!("cup/{t}"),
            model_version: 1,
            score: task_alone_score(total, p3, f, 0.6),
        })
        .collect();
    c.estimate_sequence("cup/pour>handover", 1, total, &parts)
}

#[test]
fn sequence_is_the_product_of_its_tasks_in_range_and_monotone() {
    let c = calibrator();
    let e = sequence(&c, 0.9, [0.8, 0.7]);
    assert_eq!(e.key, "cup/pour>handover");
    assert_eq!(
        (e.method, e.event),
        ("product_of_tasks", SuccessEvent::HeldAndTaskMet)
    );
    assert_eq!(e.parts.len(), 2);
    assert_eq!(e.parts[0].key, "cup/pour");
    assert_eq!(e.parts[1].key, "cup/handover");
    assert_eq!(e.sim_samples, 80);
    let product: f64 = e.parts.iter().map(|p| p.probability).product();
    assert!((e.probability - product).abs() < 1e-12);
    // Each task's part sees the score the grasp would have had for it alone.
    assert!((e.parts[0].score - (e.score + 0.6 * (0.8 - 0.56))).abs() < 1e-12);
    // In [0, 1] and non-decreasing as the score rises with the factors held, or as either
    // factor rises.
    let mut last = 0.0;
    for i in 0..=40 {
        let p = sequence(&c, i as f64 / 40.0, [0.8, 0.7]).probability;
        assert!((0.0..=1.0).contains(&p) && p >= last - 1e-12, "{i}: {p}");
        last = p;
    }
    last = 0.0;
    for f in [[0.2, 0.7], [0.4, 0.7], [0.6, 0.7], [0.6, 0.9], [1.0, 1.0]] {
        let p = sequence(&c, 0.9, f).probability;
        assert!((0.0..=1.0).contains(&p) && p >= last - 1e-12, "{f:?}: {p}");
        last = p;
    }
    assert!(sequence(&c, 1.0, [1.0, 1.0]).probability > 0.5);
    assert!(sequence(&c, 0.0, [0.2, 0.2]).probability < 0.1);
}

#[test]
fn a_sequence_with_enough_reports_of_its_own_is_calibrated_on_them() {
    let mut c = calibrator();
    for i in 0..SEQUENCE_OWN_MIN - 1 {
        c.report("cup/pour>handover", 1, s(0.3 + i as f64 / 100.0, false));
    }
    assert_eq!(sequence(&c, 0.9, [0.8, 0.7]).method, "product_of_tasks");
    c.report("cup/pour>handover", 1, s(0.9, false));
    let e = sequence(&c, 0.9, [0.8, 0.7]);
    assert_eq!(
        (e.method, e.key.as_str()),
        ("isotonic", "cup/pour>handover")
    );
    assert_eq!(
        (e.sim_samples, e.reported_samples),
        (0, SEQUENCE_OWN_MIN as u64)
    );
    assert_eq!(e.probability, 0.0);
    // Another version's reports do not count.
    let parts = [];
    assert_eq!(
        c.estimate_sequence("cup/pour>handover", 2, 0.5, &parts)
            .method,
        "product_of_tasks"
    );
}
