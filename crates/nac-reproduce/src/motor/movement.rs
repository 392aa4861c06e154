//! The frame strip of a learned movement (`movement-N{N}-K{K}.svg`), drawn as plain SVG.

use nac_motor::study::{Trial, cell_episode};

/// An SVG frame strip of the best primitive any trial found in cell `(n, k)`: the arm every
/// 10 control steps, fading in, the end effector's path, the start pose and the target.
pub fn movement_svg(trials: &[Trial], n: usize, k: usize) -> Result<Option<String>, String> {
    let Some(best) = trials
        .iter()
        .filter(|t| (t.spec.links, t.spec.basis) == (n, k))
        .max_by(|a, b| a.best_return().total_cmp(&b.best_return()))
    else {
        return Ok(None);
    };
    let episode = cell_episode(n, k).map_err(|e| e.to_string())?;
    let frames = match episode.trajectory(&best.best_theta) {
        Ok(f) => f,
        Err(_) => return Ok(None),
    };
    let arm = episode.task().arm();
    let target = episode.task().params().target;
    let reach = arm.reach();
    let (w, h) = (560.0, 560.0);
    let scale = 0.45 * w / reach;
    let px = |p: [f64; 2]| (w / 2.0 + scale * p[0], h / 2.0 - scale * p[1]);
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{}\" viewBox=\"0 0 {w} {}\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"10\" y=\"20\" font-family=\"sans-serif\" font-size=\"14\">{} ({} links, K = {}): return {:.4}, \
         final distance {:.4} m</text>\n\
         <text x=\"10\" y=\"38\" font-family=\"sans-serif\" font-size=\"12\" fill=\"#555\">the arm every 100 ms \
         (fading in), the end effector's path (green), the target (red)</text>\n",
        h + 10.0,
        h + 10.0,
        best.spec.method.name(),
        n,
        k,
        best.best_return(),
        episode.evaluate(&best.best_theta).map(|e| e.final_distance).unwrap_or(f64::NAN),
    );
    let (cx, cy) = px([0.0, 0.0]);
    s.push_str(&format!(
        "<circle cx=\"{cx:.1}\" cy=\"{cy:.1}\" r=\"{:.1}\" fill=\"none\" stroke=\"#ddd\" stroke-dasharray=\"4 4\"/>\n",
        scale * reach
    ));
    let (tx, ty) = px(target);
    s.push_str(&format!("<circle cx=\"{tx:.1}\" cy=\"{ty:.1}\" r=\"7\" fill=\"none\" stroke=\"#d62728\" stroke-width=\"2\"/>\n"));
    if let Some(v) = episode.task().params().via_point {
        let (vx, vy) = px(v.point);
        s.push_str(&format!("<circle cx=\"{vx:.1}\" cy=\"{vy:.1}\" r=\"6\" fill=\"none\" stroke=\"#ff7f0e\" stroke-width=\"2\"/>\n"));
    }
    // end-effector path
    let path: Vec<String> = frames
        .iter()
        .map(|f| {
            let (x, y) = px(f.ee);
            format!("{x:.1},{y:.1}")
        })
        .collect();
    s.push_str(&format!(
        "<polyline points=\"{}\" fill=\"none\" stroke=\"#2ca02c\" stroke-width=\"1.5\"/>\n",
        path.join(" ")
    ));
    let mut joints = vec![[0.0; 2]; n + 1];
    let last = frames.len() - 1;
    for (i, f) in frames.iter().enumerate() {
        if i % 10 != 0 && i != last {
            continue;
        }
        arm.joint_positions(&f.q, &mut joints);
        let opacity = 0.15 + 0.85 * i as f64 / last.max(1) as f64;
        let pts: Vec<String> = joints
            .iter()
            .map(|&p| {
                let (x, y) = px(p);
                format!("{x:.1},{y:.1}")
            })
            .collect();
        s.push_str(&format!(
            "<polyline points=\"{}\" fill=\"none\" stroke=\"#1f77b4\" stroke-opacity=\"{opacity:.2}\" stroke-width=\"3\" stroke-linejoin=\"round\"/>\n",
            pts.join(" ")
        ));
    }
    s.push_str("</svg>\n");
    Ok(Some(s))
}
