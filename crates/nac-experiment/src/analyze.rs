//! An LQR question answered by the exact oracle (`cargo xtask analyze FILE`).
//!
//! Input (JSON, unknown fields rejected): `A` (n×n), `B` (n×m), `Q` (n×n), `R` (m×m),
//! `gamma` ∈ [0, 1), optional `W`, `mu0`, `S0` (default zero), the policy `K` (m×n) and
//! `sigma` (length m, every entry > 0). Matrices are nested lists, row-major.
//!
//! Output: one JSON object with `stable`, `scaled_radius`, `J`, `J_norm`, `grad_J`
//! (∇ of the unnormalized `J` in `θ = [vec(K) row-major, σ]`, σ itself), `fisher` (Eq. 6,
//! same layout), `natural_gradient` (`F⁻¹∇J_norm`), `P`, `c`, `second_moment`, `H`, `q0` and
//! `optimal: {K, P, J}` (σ → 0). For an unstable policy `stable` is false and every
//! policy-dependent field is `null`; `optimal` is `null` (with `optimal_error`) when no
//! stabilizing Riccati solution exists, and `natural_gradient` is `null` (with
//! `natural_gradient_error`) when the Fisher matrix is singular. The format is documented in
//! `docs/environments-lqr.md`.

use nac_env::{EnvError, Lqr, LqrParams};
use nac_linalg::Matrix;
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Input {
    #[serde(rename = "A")]
    a: Vec<Vec<f64>>,
    #[serde(rename = "B")]
    b: Vec<Vec<f64>>,
    #[serde(rename = "Q")]
    q: Vec<Vec<f64>>,
    #[serde(rename = "R")]
    r: Vec<Vec<f64>>,
    gamma: f64,
    #[serde(rename = "W")]
    w: Option<Vec<Vec<f64>>>,
    mu0: Option<Vec<f64>>,
    #[serde(rename = "S0")]
    s0: Option<Vec<Vec<f64>>>,
    #[serde(rename = "K")]
    k: Vec<Vec<f64>>,
    sigma: Vec<f64>,
}

#[derive(Debug, Serialize)]
struct Optimal {
    #[serde(rename = "K")]
    k: Vec<Vec<f64>>,
    #[serde(rename = "P")]
    p: Vec<Vec<f64>>,
    #[serde(rename = "J")]
    j: f64,
}

#[derive(Debug, Serialize)]
struct Output {
    stable: bool,
    scaled_radius: f64,
    #[serde(rename = "J")]
    j: Option<f64>,
    #[serde(rename = "J_norm")]
    j_norm: Option<f64>,
    #[serde(rename = "grad_J")]
    grad_j: Option<Vec<f64>>,
    fisher: Option<Vec<Vec<f64>>>,
    natural_gradient: Option<Vec<f64>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    natural_gradient_error: Option<String>,
    #[serde(rename = "P")]
    p: Option<Vec<Vec<f64>>>,
    c: Option<f64>,
    second_moment: Option<Vec<Vec<f64>>>,
    #[serde(rename = "H")]
    h: Option<Vec<Vec<f64>>>,
    q0: Option<f64>,
    optimal: Option<Optimal>,
    #[serde(skip_serializing_if = "Option::is_none")]
    optimal_error: Option<String>,
}

fn matrix(rows: &[Vec<f64>], name: &str) -> Result<Matrix, String> {
    if rows.is_empty() || rows[0].is_empty() {
        return Err(format!("{name} must be a non-empty nested list of rows"));
    }
    if let Some((i, row)) = rows.iter().enumerate().find(|(_, r)| r.len() != rows[0].len()) {
        return Err(format!(
            "{name} has ragged rows: row {i} has {} entries, row 0 has {}",
            row.len(),
            rows[0].len()
        ));
    }
    Matrix::from_rows(rows).map_err(|e| format!("{name}: {e}"))
}

fn one_line(s: String) -> String {
    s.replace('\n', " ")
}

/// Reads the JSON file at `path` and returns the answer as a JSON string, or a one-line error.
pub fn analyze_file(path: &Path) -> Result<String, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    analyze_str(&text).map_err(|e| one_line(format!("{}: {e}", path.display())))
}

/// The answer for a JSON document (see the module docs).
pub fn analyze_str(text: &str) -> Result<String, String> {
    let input: Input = serde_json::from_str(text).map_err(|e| format!("invalid input: {e}"))?;
    let mut params = LqrParams::new(
        matrix(&input.a, "A")?,
        matrix(&input.b, "B")?,
        matrix(&input.q, "Q")?,
        matrix(&input.r, "R")?,
        input.gamma,
    );
    params.w = input.w.as_deref().map(|w| matrix(w, "W")).transpose()?;
    params.s0 = input.s0.as_deref().map(|s| matrix(s, "S0")).transpose()?;
    params.mu0 = input.mu0;
    let lqr = Lqr::new(params).map_err(|e| e.to_string())?;
    let k = matrix(&input.k, "K")?;
    if input.sigma.len() != lqr.m() {
        return Err(format!(
            "sigma has length {}, expected m = {} (the columns of B)",
            input.sigma.len(),
            lqr.m()
        ));
    }
    if let Some((i, s)) = input.sigma.iter().enumerate().find(|(_, s)| **s <= 0.0) {
        return Err(format!("sigma[{i}] = {s} must be > 0 (the Fisher matrix needs a stochastic policy)"));
    }
    let scaled_radius = lqr.scaled_radius(&k).map_err(|e| e.to_string())?;
    let (optimal, optimal_error) = match lqr.optimal() {
        Ok(o) => (Some(Optimal { k: o.k.to_rows(), p: o.p.to_rows(), j: o.j }), None),
        Err(e) => (None, Some(e.to_string())),
    };
    let mut out = Output {
        stable: false,
        scaled_radius,
        j: None,
        j_norm: None,
        grad_j: None,
        fisher: None,
        natural_gradient: None,
        natural_gradient_error: None,
        p: None,
        c: None,
        second_moment: None,
        h: None,
        q0: None,
        optimal,
        optimal_error,
    };
    match lqr.evaluate(&k, &input.sigma) {
        Ok(ev) => {
            out.stable = true;
            out.j = Some(ev.j());
            out.j_norm = Some(ev.j_norm());
            out.grad_j = Some(ev.grad_j().to_vec());
            out.fisher = Some(ev.fisher().map_err(|e| e.to_string())?.to_rows());
            match ev.natural_gradient() {
                Ok(w) => out.natural_gradient = Some(w),
                Err(e) => out.natural_gradient_error = Some(e.to_string()),
            }
            out.p = Some(ev.p().to_rows());
            out.c = Some(ev.c());
            out.second_moment = Some(ev.second_moment().to_rows());
            out.h = Some(ev.h().to_rows());
            out.q0 = Some(ev.q0());
        }
        Err(EnvError::UnstablePolicy { .. }) => {}
        Err(e) => return Err(e.to_string()),
    }
    serde_json::to_string_pretty(&out).map_err(|e| format!("cannot write the answer: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::Value;

    /// The scalar example (the Fig. 1 system at k = −0.5, σ = 0.2), as in
    /// `docs/examples/analyze-scalar.json`; kept here so the packaged crate's tests need no
    /// file outside the crate.
    pub(super) const SCALAR: &str = r#"{
  "A": [[1.0]],
  "B": [[1.0]],
  "Q": [[0.5]],
  "R": [[0.05]],
  "gamma": 0.95,
  "mu0": [0.3],
  "S0": [[0.0001]],
  "K": [[-0.5]],
  "sigma": [0.2]
}
"#;

    fn with(field: &str, value: &str) -> String {
        let mut v: Value = serde_json::from_str(SCALAR).unwrap();
        v[field] = serde_json::from_str(value).unwrap();
        v.to_string()
    }

    fn err(text: &str) -> String {
        let e = analyze_str(text).unwrap_err();
        assert!(!e.contains('\n'), "multi-line error: {e}");
        e
    }

    #[test]
    fn scalar_example() {
        let out: Value = serde_json::from_str(&analyze_str(SCALAR).unwrap()).unwrap();
        assert_eq!(out["stable"], true);
        // x' = x + u, k = −0.5, σ = 0.2: P = (q + k²r)/(1 − γ(1+k)²)
        let (q, r, g, k, s) = (0.5, 0.05, 0.95, -0.5, 0.2);
        let p = (q + k * k * r) / (1.0 - g * (1.0 + k) * (1.0 + k));
        let c = (r * s * s + g * p * s * s) / (1.0 - g);
        let j = -(p * (0.09 + 1e-4) + c);
        assert!((out["J"].as_f64().unwrap() - j).abs() < 1e-12);
        assert!((out["J_norm"].as_f64().unwrap() - 0.05 * j).abs() < 1e-12);
        let huu = r + g * p;
        let w = out["natural_gradient"].as_array().unwrap();
        assert!((w[1].as_f64().unwrap() + s * s * s * huu).abs() < 1e-12);
        assert_eq!(out["grad_J"].as_array().unwrap().len(), 2);
        assert_eq!(out["fisher"].as_array().unwrap().len(), 2);
        assert!((out["optimal"]["K"][0][0].as_f64().unwrap() + 0.912).abs() < 5e-4);
        assert!(out.get("optimal_error").is_none());
    }

    #[test]
    fn unstable_policy_reports_null() {
        let out: Value = serde_json::from_str(&analyze_str(&with("K", "[[0.5]]")).unwrap()).unwrap();
        assert_eq!(out["stable"], false);
        assert!(out["scaled_radius"].as_f64().unwrap() >= 1.0);
        for f in ["J", "J_norm", "grad_J", "fisher", "natural_gradient", "P"] {
            assert!(out[f].is_null(), "{f}");
        }
        assert!(out["optimal"]["J"].is_number());
    }

    #[test]
    fn singular_fisher_is_reported_not_fatal() {
        let text = r#"{"A": [[0.5, 0], [0, 0.5]], "B": [[0], [0]], "Q": [[1, 0], [0, 1]], "R": [[1]],
            "gamma": 0.9, "mu0": [1, 0], "K": [[0, 0]], "sigma": [0.5]}"#;
        let out: Value = serde_json::from_str(&analyze_str(text).unwrap()).unwrap();
        assert_eq!(out["stable"], true);
        assert!(out["natural_gradient"].is_null());
        assert!(out["natural_gradient_error"].is_string());
        // B = 0 with a stable A is stabilizable: the optimum (K* = 0) exists.
        assert!(out["optimal"]["K"].is_array());
    }

    #[test]
    fn bad_input_is_named() {
        assert!(analyze_file(Path::new("/nonexistent/analyze.json")).unwrap_err().contains("cannot read"));
        assert!(err("{ not json").contains("invalid input"));
        assert!(err(r#"{"B": [[1]]}"#).contains("missing field"));
        assert!(err(&with("extra", "1")).contains("unknown field `extra`"));
        assert!(err(&with("gamma", "1.0")).contains("gamma"));
        assert!(err(&with("gamma", "-0.1")).contains("gamma"));
        assert!(err(&with("sigma", "[0.0]")).contains("sigma[0]"));
        assert!(err(&with("sigma", "[-1.0]")).contains("sigma[0]"));
        assert!(err(&with("sigma", "[0.1, 0.2]")).contains("sigma has length 2"));
        assert!(err(&with("R", "[[0.0]]")).contains("parameter R: must be positive definite"));
        assert!(err(&with("R", "[[-1.0]]")).contains("positive definite"));
        assert!(err(&with("B", "[[1.0], [2.0]]")).contains("dimension mismatch in B"));
        assert!(err(&with("K", "[[1.0, 2.0]]")).contains("dimension mismatch in K"));
        assert!(err(&with("Q", "[[-1.0]]")).contains("parameter Q: must be positive semidefinite"));
        assert!(err(&with("A", "[]")).contains("A must be a non-empty"));
        let ragged = r#"{"A": [[1, 0], [0]], "B": [[1], [1]], "Q": [[1, 0], [0, 1]], "R": [[1]],
            "gamma": 0.9, "K": [[0, 0]], "sigma": [0.5]}"#;
        assert!(err(ragged).contains("ragged"));
        assert!(err(&with("mu0", "[1.0, 2.0]")).contains("mu0"));
        assert!(err(&with("S0", "[[-1.0]]")).contains("S0"));
        assert!(err(&with("W", "[[1.0, 0.0]]")).contains("dimension mismatch in W"));
        assert!(err(&SCALAR.replace("0.95", "1e400")).contains("out of range"));
        assert!(err(&with("gamma", "\"high\"")).contains("invalid type"));
        // finite input whose answer overflows
        let e = err(&with("A", "[[1e200]]").replace("[[-0.5]]", "[[-1e200]]"));
        assert!(e.contains("non-finite value"), "{e}");
    }
}

/// Property tests: no input makes the analysis panic (moved from `xtask` with the analysis).
#[cfg(test)]
mod properties {
    use super::*;
    use crate::tests::HOSTILE_NUMBERS;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

        #[test]
        fn analyze_never_panics_on_random_or_mutated_json(
            s in "\\PC{0,200}",
            cut in 0usize..400,
            len in 0usize..20,
            insert in "[-0-9.e\\[\\],:{}\"a-zA-Z ]{0,12}",
            value in proptest::sample::select(HOSTILE_NUMBERS),
            which in 0usize..12,
        ) {
            let _ = analyze_str(&s);
            let base = super::tests::SCALAR;
            let mut chars: Vec<char> = base.chars().collect();
            let at = cut % (chars.len() + 1);
            let end = (at + len).min(chars.len());
            chars.splice(at..end, insert.chars());
            let _ = analyze_str(&chars.into_iter().collect::<String>());
            // hostile values in each field
            let lines: Vec<&str> = base.lines().collect();
            let fields: Vec<usize> = (0..lines.len()).filter(|&i| lines[i].contains(':')).collect();
            let i = fields[which % fields.len()];
            let key = lines[i].split(':').next().unwrap();
            let comma = if lines[i].trim_end().ends_with(',') { "," } else { "" };
            let v = match value { "nan" | "inf" | "-inf" => "1e999", v => v };
            let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
            out[i] = format!("{key}: {v}{comma}");
            let _ = analyze_str(&out.join("\n"));
            // a hostile value in place of one number inside a matrix or vector
            let numbers: Vec<(usize, usize)> = number_spans(base);
            prop_assert!(numbers.len() >= 10, "found only {} numbers", numbers.len());
            let (a, b) = numbers[which % numbers.len()];
            let _ = analyze_str(&format!("{}{v}{}", &base[..a], &base[b..]));
        }
    }

    /// Byte spans of the numeric literals in `text`.
    fn number_spans(text: &str) -> Vec<(usize, usize)> {
        let bytes = text.as_bytes();
        let mut spans = Vec::new();
        let mut i = 0;
        while i < bytes.len() {
            let starts = bytes[i].is_ascii_digit()
                || (bytes[i] == b'-' && bytes.get(i + 1).is_some_and(u8::is_ascii_digit));
            if starts {
                let j = (i + 1..bytes.len())
                    .find(|&j| !matches!(bytes[j], b'0'..=b'9' | b'.' | b'e' | b'E' | b'-' | b'+'))
                    .unwrap_or(bytes.len());
                spans.push((i, j));
                i = j;
            } else {
                i += 1;
            }
        }
        spans
    }
}
