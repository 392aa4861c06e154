//! The public API's error messages: each names the argument the user passed and stays short
//! (issue 23: `QuadraticBasis::new(2, 0.0)` used to print a 640-character decimal and name
//! `scales`; an 11-link arm was refused naming `masses` when the user passed a link count).

use nac::algo::prelude::*;
use nac::env::prelude::*;
use nac::policy::prelude::*;

/// The longest message allowed: a line a user reads at once.
const MAX_LEN: usize = 200;

/// Whether `msg` names `arg` as a word of its own: `scales[0]` does not name `scale`, and
/// `n_links_max` would not name `n_links` (the message must say what the user wrote).
fn names(msg: &str, arg: &str) -> bool {
    let ident = |c: Option<char>| c.is_some_and(|c| c.is_alphanumeric() || c == '_');
    msg.match_indices(arg).any(|(i, _)| {
        let before = msg[..i].chars().next_back();
        let after = msg[i + arg.len()..].chars().next();
        // an argument that ends in an index (`masses[1]`) is a word by its bracket
        !ident(before) && (arg.ends_with(']') || !ident(after))
    })
}

fn check(cases: Vec<(&str, String)>) {
    let mut bad = Vec::new();
    for (arg, msg) in &cases {
        if msg.len() > MAX_LEN || !names(msg, arg) {
            bad.push(format!("{arg:?} ({} chars): {msg}", msg.len()));
        }
    }
    assert!(
        bad.is_empty(),
        "{} of {} messages are too long or do not name the argument:\n{}",
        bad.len(),
        cases.len(),
        bad.join("\n")
    );
    eprintln!("{} messages checked", cases.len());
}

fn e<T, E: std::fmt::Display>(r: Result<T, E>) -> String {
    match r {
        Ok(_) => "accepted (expected an error)".into(),
        Err(e) => e.to_string(),
    }
}

#[test]
fn a_name_counts_only_as_a_word_of_its_own() {
    assert!(names("invalid argument `scale`: must be positive", "scale"));
    assert!(!names("scales[0] = 0 is outside (0, ∞)", "scale"));
    assert!(names("masses[1] = -1e300 is outside (0, ∞)", "masses[1]"));
    assert!(!names("invalid parameter masses: an arm has 1..=10 links", "n_links"));
    assert!(names("invalid parameter n_links: an arm has 1..=10 links", "n_links"));
    assert!(!names("invalid hyperparameter alpha2: NaN", "alpha"));
}

#[test]
fn every_error_message_names_the_argument_and_is_short() {
    let m = |v: f64| Matrix::from_diag(&[v]);
    let lqr = |gamma: f64| Lqr::new(LqrParams::new(m(1.0), m(1.0), m(1.0), m(1.0), gamma));
    let lg = |k: &[f64], s: &[f64]| LinearGaussian::new(1, 1, k, s, SigmaParam::Direct);
    let env = CartPoleLinear::peters2003();
    let pol = || LinearGaussian::new(4, 1, &[0.0; 4], &[1.0], SigmaParam::nc2008()).unwrap();
    let basis = || QuadraticBasis::new(4, 0.1).unwrap();
    let nac = |p: NacParams| e(Nac::new(p, &env, pol(), basis()));
    let mdp = DiscreteMdp::chain(2, 0.9).unwrap();
    let cases: Vec<(&str, String)> = vec![
        // bases
        ("scale", e(QuadraticBasis::new(2, 0.0))),
        ("scale", e(QuadraticBasis::new(2, f64::MIN_POSITIVE / 4.0))),
        ("scale", e(QuadraticBasis::new(2, f64::INFINITY))),
        ("scales", e(QuadraticBasis::with_scales(&[1.0, -2.0]))),
        ("input_dim", e(QuadraticBasis::new(0, 1.0))),
        ("scale", e(PolynomialBasis::new(2, 2, -1.0))),
        // policies
        ("sigma", e(lg(&[0.0], &[0.0]))),
        ("sigma", e(lg(&[0.0], &[-f64::MAX]))),
        ("theta", e(lg(&[0.0], &[1.0]).and_then(|mut p| p.set_params(&[0.0, f64::NAN])))),
        // environments
        ("gamma", e(lqr(1.5))),
        ("gamma", e(lqr(f64::NAN))),
        ("dt", e(CartPoleLinear::peters2003().with_dt(0.0))),
        ("dt", e(CartPoleLinear::peters2003().with_dt(f64::MAX))),
        ("n_links", e(ReachingTask::new(ReachParams::reaching(11)))),
        ("n_links", e(ReachingTask::new(ReachParams::reaching(0)))),
        ("masses[1]", e(PlanarArm::new(ArmParams { masses: vec![1.0, -1e300], ..ArmParams::uniform(2) }))),
        // learners
        ("beta", nac(NacParams { beta: 2.0, ..NacParams::default() })),
        ("lambda", nac(NacParams { lambda: -1.0, ..NacParams::default() })),
        (
            "epsilon",
            nac(NacParams { step: StepRule::KlBounded { epsilon: -1e-300 }, ..NacParams::default() }),
        ),
        ("alpha", nac(NacParams::fixed(f64::NAN))),
        (
            "alpha",
            e(PolicyGradientAscent::new(
                PolicyGradientParams { alpha: -1.0, ..PolicyGradientParams::default() },
                &env,
                pol(),
            )),
        ),
        (
            "rollouts_per_update",
            e(EpisodicNac::new(
                EpisodicNacParams { rollouts_per_update: Some(0), ..EpisodicNacParams::default() },
                &env,
                pol(),
            )),
        ),
        (
            "sigma_explore",
            e(BradtkeLearner::new(
                BradtkeParams { sigma_explore: 0.0, ..BradtkeParams::default() },
                &env,
                &[0.0; 4],
            )),
        ),
        (
            "samples_per_iteration",
            e(BradtkeLearner::new(
                BradtkeParams { samples_per_iteration: 3, ..BradtkeParams::default() },
                &env,
                &[0.0; 4],
            )),
        ),
        (
            "restart_probability",
            e(ActorCritic::new(
                ActorCriticParams { restart_probability: 2.0, ..ActorCriticParams::default() },
                &mdp,
                GibbsTabular::uniform(2, 2).unwrap(),
            )),
        ),
        ("gamma", e(DiscreteMdp::chain(5, 1.5))),
        ("epsilon", e(EpsilonSoft::new(2, 2, &[0.0; 4], -1.0))),
        ("theta", e(GibbsTabular::new(2, 2, &[0.0; 3]))),
        ("widths", e(GaussianRbfBasis::new(1, &[0.0], &[-1.0], false))),
        // `with_noise_sd(sd)`: the message names the setting, noise_sd
        ("noise_sd", e(CartPoleLinear::peters2003().with_noise_sd(-1.0))),
        ("p", e(Restarting::new(CartPoleLinear::peters2003(), 1.5))),
    ];
    check(cases);
}
