//! Replays a script of resets and actions on one of the environments and prints the
//! trajectory as JSON: the Rust side of the Python package's "same trajectory as the Rust
//! environment seeded alike" test (`crates/nac-py/tests/test_envs.py`).
//!
//! Input on stdin, one JSON object: `env` (`"cartpole"`, `"cartpole_nonlinear"`, `"lqr"`,
//! `"two_state"`, `"chain"`, `"riverswim"`, `"garnet"`) with its parameters (`dt`,
//! `noise_sd`; `A, B, Q, R, gamma, W, mu0, S0`; `gamma`, `n_states`, `n_actions`,
//! `branching`, `mdp_seed`), the generator's `seed`, and `ops`: a list of `["reset"]` and
//! `["step", [u…]]`. The generator is `Pcg64::new(seed, 0)`, created once; every reset and
//! step draws from it. Output: one row per op, `{"x": […]}` for a reset and `{"x": […],
//! "reward": r, "terminated": b, "truncated": b}` for a step.
//!
//! ```sh
//! echo '{"env":"cartpole","seed":7,"ops":[["reset"],["step",[0.5]]]}' | cargo run -q -p nac-env --example trajectory
//! ```

use nac_env::prelude::*;
use serde_json::{Value, json};
use std::io::Read;

fn num(v: &Value, key: &str, default: Option<f64>) -> f64 {
    match v.get(key) {
        Some(x) if !x.is_null() => x.as_f64().unwrap_or_else(|| panic!("{key}: not a number")),
        _ => default.unwrap_or_else(|| panic!("{key}: missing")),
    }
}

fn matrix(v: &Value, key: &str) -> Option<Matrix> {
    let rows = v.get(key).filter(|x| !x.is_null())?;
    let rows: Vec<Vec<f64>> = serde_json::from_value(rows.clone()).unwrap_or_else(|e| panic!("{key}: {e}"));
    Some(Matrix::from_rows(&rows).unwrap_or_else(|e| panic!("{key}: {e}")))
}

fn lqr(v: &Value) -> Lqr {
    let req = |k| matrix(v, k).unwrap_or_else(|| panic!("{k}: missing"));
    let mut p = LqrParams::new(req("A"), req("B"), req("Q"), req("R"), num(v, "gamma", None));
    p.w = matrix(v, "W");
    p.s0 = matrix(v, "S0");
    p.mu0 = v.get("mu0").filter(|x| !x.is_null()).map(|x| serde_json::from_value(x.clone()).expect("mu0"));
    Lqr::new(p).expect("a valid LQR")
}

fn replay<E: Environment>(env: &E, seed: u64, ops: &[Value]) -> Vec<Value> {
    let mut rng = Pcg64::new(u128::from(seed), 0);
    let mut x = vec![0.0; env.state_dim()];
    let mut x_next = x.clone();
    let mut out = Vec::new();
    for op in ops {
        match op[0].as_str() {
            Some("reset") => {
                env.reset(&mut rng, &mut x);
                out.push(json!({ "x": x }));
            }
            Some("step") => {
                let u: Vec<f64> = serde_json::from_value(op[1].clone()).expect("an action list");
                let st = env.step(&x, &u, &mut rng, &mut x_next);
                std::mem::swap(&mut x, &mut x_next);
                out.push(json!({ "x": x, "reward": st.reward, "terminated": st.terminated, "truncated": st.truncated }));
            }
            _ => panic!("unknown op {op}"),
        }
    }
    out
}

fn main() {
    let mut text = String::new();
    std::io::stdin().read_to_string(&mut text).expect("stdin");
    let v: Value = serde_json::from_str(&text).expect("one JSON object on stdin");
    let seed = v["seed"].as_u64().expect("seed: a whole number");
    let ops = v["ops"].as_array().expect("ops: a list").clone();
    let dt = v.get("dt").and_then(Value::as_f64);
    let noise = num(&v, "noise_sd", Some(0.0));
    let gamma = |d| num(&v, "gamma", Some(d));
    let rows = match v["env"].as_str().expect("env: a name") {
        "cartpole" => {
            let mut cp = CartPoleLinear::peters2003();
            if let Some(dt) = dt {
                cp = cp.with_dt(dt).expect("dt");
            }
            replay(&cp.with_noise_sd(noise).expect("noise_sd"), seed, &ops)
        }
        "cartpole_nonlinear" => {
            let mut cp = CartPoleNonlinear::peters2003();
            if let Some(dt) = dt {
                cp = cp.with_dt(dt).expect("dt");
            }
            replay(&cp.with_noise_sd(noise).expect("noise_sd"), seed, &ops)
        }
        "lqr" => replay(&lqr(&v), seed, &ops),
        "two_state" => replay(&DiscreteMdp::two_state(gamma(0.9)).expect("mdp"), seed, &ops),
        "chain" => {
            let n = num(&v, "n_states", Some(5.0)) as usize;
            replay(&DiscreteMdp::chain(n, gamma(0.9)).expect("mdp"), seed, &ops)
        }
        "riverswim" => replay(&DiscreteMdp::riverswim(gamma(0.95)).expect("mdp"), seed, &ops),
        "garnet" => {
            let size = |k, d| num(&v, k, Some(d)) as usize;
            let mut g = Pcg64::new(u128::from(v["mdp_seed"].as_u64().unwrap_or(0)), 0);
            let (n, m, b) = (size("n_states", 10.0), size("n_actions", 3.0), size("branching", 2.0));
            replay(&DiscreteMdp::garnet(n, m, b, gamma(0.9), &mut g).expect("mdp"), seed, &ops)
        }
        other => panic!("unknown env {other}"),
    };
    println!("{}", Value::Array(rows));
}
