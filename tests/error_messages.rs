//! The public API's error messages: each names the argument the user passed and stays short
//! (issue 23: `QuadraticBasis::new(2, 0.0)` used to print a 640-character decimal and name
//! `scales`; an 11-link arm was refused naming `masses` when the user passed a link count).

use nac::algo::prelude::*;
use nac::env::prelude::*;
use nac::policy::prelude::*;

/// The longest message allowed: a line a user reads at once.
const MAX_LEN: usize = 200;

fn check(cases: Vec<(&str, String)>) {
    let mut bad = Vec::new();
    for (arg, msg) in &cases {
        if msg.len() > MAX_LEN || !msg.contains(arg) {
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
fn every_error_message_names_the_argument_and_is_short() {
    let m = |v: f64| Matrix::from_diag(&[v]);
    let lqr = |gamma: f64| Lqr::new(LqrParams::new(m(1.0), m(1.0), m(1.0), m(1.0), gamma));
    let lg = |k: &[f64], s: &[f64]| LinearGaussian::new(1, 1, k, s, SigmaParam::Direct);
    let env = CartPoleLinear::peters2003();
    let pol = || LinearGaussian::new(4, 1, &[0.0; 4], &[1.0], SigmaParam::nc2008()).unwrap();
    let basis = || QuadraticBasis::new(4, 0.1).unwrap();
    let nac = |p: NacParams| e(Nac::new(p, &env, pol(), basis()));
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
    ];
    check(cases);
}
