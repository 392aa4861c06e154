//! The scaling study's own tests: the 2-link reach (every method reaches the threshold, every
//! final primitive but REINFORCE's ends within 10 cm), the statistics, the determinism across
//! thread counts, and the settings' errors.

use nac_motor::study::{
    Method, StudyError, StudySettings, Trial, TrialSpec, cell_episode, quantile, run_study, run_trial,
    summarize,
};

/// The 2-link, K = 5 cell with every method, one seed and `episodes` per trial.
fn two_link(episodes: usize) -> StudySettings {
    StudySettings {
        links: vec![2],
        bases: vec![5],
        seeds: 1,
        methods: Method::ALL.to_vec(),
        min_episodes: episodes,
        max_episodes: episodes,
        master_seed: 15,
        ..StudySettings::full()
    }
}

/// The methods of a summary that did not reach the threshold.
fn unreached(summary: &[nac_motor::study::CellSummary]) -> Vec<Method> {
    summary.iter().filter(|c| c.episodes.iter().any(|e| e.is_none())).map(|c| c.method).collect()
}

/// Done-when of issue 15, as the final policies show it: every method reaches, at some point,
/// 95% of the best improvement over `θ = 0` that any method found (returns are negative
/// costs); by a second route, on the *final* primitive (issue 23: not the best one seen),
/// every method but REINFORCE brings the end effector from 0.71 m to within 10 cm of the
/// target. REINFORCE touches the threshold (best miss 5.3 cm) and then leaves it: its final
/// primitive misses by 21.8 cm (return −0.105), and the test says so rather than passing on
/// its transient best.
#[test]
fn every_method_but_reinforce_ends_within_10_cm_on_the_two_link_reach() {
    let settings = two_link(6_000);
    let trials = run_study(&settings, |_| {}).unwrap();
    let summary = summarize(&trials, settings.target_fraction);
    assert_eq!(summary.len(), Method::ALL.len());
    let missing = unreached(&summary);
    let report: Vec<String> = trials
        .iter()
        .map(|t| {
            format!("{}: best {:.5}, final {:.5}", t.spec.method.id(), t.best_return(), t.final_return())
        })
        .collect();
    assert!(
        missing.is_empty(),
        "not within 5% of the best improvement (threshold {:.5}): {missing:?}\n{}",
        summary[0].threshold,
        report.join("\n")
    );
    let episode = cell_episode(2, 5).unwrap();
    let start = episode.evaluate(&episode.initial_params()).unwrap().final_distance;
    // the start pose's miss from geometry: the stretched arm at 45° against the target (0, 0.8)
    let h = std::f64::consts::FRAC_1_SQRT_2;
    assert!((start - h.hypot(h - 0.8)).abs() < 1e-9, "start distance {start}");
    for t in &trials {
        let best = episode.evaluate(&t.best_theta).unwrap().final_distance;
        let miss = episode.evaluate(&t.final_theta).unwrap().final_distance;
        eprintln!(
            "{}: final return {:.4}, final miss {miss:.4} m, best miss {best:.4} m",
            t.spec.method.id(),
            t.final_return()
        );
    }
    let missed: Vec<Method> = trials
        .iter()
        .filter(|t| episode.evaluate(&t.final_theta).unwrap().final_distance >= 0.1)
        .map(|t| t.spec.method)
        .collect();
    assert_eq!(missed, vec![Method::Reinforce], "the methods whose final primitive misses by 10 cm or more");
}

/// The check above can fail: a learner that never moves its mean (a flat curve at `R₀`) is
/// reported as not reaching the threshold.
#[test]
fn a_learner_that_does_not_learn_is_caught() {
    let settings = StudySettings { methods: vec![Method::EnacParams], ..two_link(1_000) };
    let mut trials = run_study(&settings, |_| {}).unwrap();
    let learned = summarize(&trials, 0.95);
    assert!(unreached(&learned).is_empty());
    // the injected fault: a second "method" whose mean stays at θ = 0
    let mut frozen = trials[0].clone();
    frozen.spec.method = Method::Power;
    frozen.curve = frozen.curve.iter().map(|&(e, _)| (e, frozen.curve[0].1)).collect();
    trials.push(frozen);
    let summary = summarize(&trials, 0.95);
    assert_eq!(unreached(&summary), vec![Method::Power]);
}

/// Same settings, same bits: a trial run twice, and a study on 1 and on 2 threads.
#[test]
fn trials_are_deterministic_whatever_the_thread_count() {
    let settings = StudySettings { links: vec![1, 2], seeds: 2, ..StudySettings::quick() };
    let spec = TrialSpec { links: 2, basis: 5, method: Method::Gpomdp, seed: 1 };
    let a = run_trial(&settings, spec).unwrap();
    let b = run_trial(&settings, spec).unwrap();
    assert_eq!(a, b);
    let pool = |n| rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap();
    let one = pool(1).install(|| run_study(&settings, |_| {})).unwrap();
    let two = pool(2).install(|| run_study(&settings, |_| {})).unwrap();
    assert_eq!(one.len(), settings.trials().len());
    for (x, y) in one.iter().zip(&two) {
        assert_eq!(x.spec, y.spec);
        let bits = |t: &Trial| t.curve.iter().map(|p| (p.0, p.1.to_bits())).collect::<Vec<_>>();
        assert_eq!(bits(x), bits(y), "{:?}", x.spec);
        assert_eq!(x.final_theta, y.final_theta);
    }
    // distinct seeds draw distinct streams
    let other = run_trial(&settings, TrialSpec { seed: 0, ..spec }).unwrap();
    assert_ne!(other.curve, a.curve);
}

/// A trial survives its JSON file (the cache of `cargo xtask motor`), `−∞` included.
#[test]
fn a_trial_round_trips_through_json() {
    let settings = StudySettings::quick();
    let mut t =
        run_trial(&settings, TrialSpec { links: 1, basis: 5, method: Method::EnacParams, seed: 0 }).unwrap();
    t.curve.push((t.curve.last().unwrap().0 + 1, f64::NEG_INFINITY));
    let back: Trial = serde_json::from_str(&serde_json::to_string(&t).unwrap()).unwrap();
    assert_eq!(back, t);
}

#[test]
fn quantiles_interpolate_and_keep_censored_values_infinite() {
    let v = [1.0, 2.0, 3.0, 4.0];
    assert_eq!(quantile(&v, 0.5), 2.5);
    assert_eq!(quantile(&v, 0.25), 1.75);
    assert_eq!(quantile(&v, 1.0), 4.0);
    let c = [1.0, 2.0, f64::INFINITY, f64::INFINITY];
    assert_eq!(quantile(&c, 0.25), 1.75);
    assert_eq!(quantile(&c, 0.5), f64::INFINITY);
    assert_eq!(quantile(&[f64::INFINITY; 3], 0.5), f64::INFINITY);
}

#[test]
fn bad_settings_are_errors_naming_the_field() {
    let name = |s: StudySettings| match s.validate() {
        Err(StudyError::InvalidSetting { name, .. }) => name,
        other => panic!("expected an invalid setting, got {other:?}"),
    };
    let base = StudySettings::quick();
    assert_eq!(name(StudySettings { seeds: 0, ..base.clone() }), "seeds");
    assert_eq!(name(StudySettings { links: vec![11], ..base.clone() }), "links");
    assert_eq!(name(StudySettings { links: vec![], ..base.clone() }), "links");
    assert_eq!(name(StudySettings { bases: vec![0], ..base.clone() }), "bases");
    assert_eq!(name(StudySettings { methods: vec![], ..base.clone() }), "methods");
    assert_eq!(name(StudySettings { min_episodes: 10, max_episodes: 5, ..base.clone() }), "min_episodes");
    let mut s = base.clone();
    s.vanilla.alpha = f64::NAN;
    assert_eq!(name(s), "vanilla.alpha");
    let mut s = base.clone();
    s.enac_actions.rollout_factor = 0.5;
    assert_eq!(name(s), "enac_actions.rollout_factor");
    let mut s = base.clone();
    s.target_fraction = 1.5;
    assert_eq!(name(s), "target_fraction");
    assert!(run_study(&StudySettings { seeds: 0, ..base }, |_| {}).is_err());
}
