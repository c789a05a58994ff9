//! `GET /`: a plain server-rendered page for whoever runs the service: open sessions,
//! models and versions, recent plans with their heatmaps and latency, and success rates per
//! model from the outcomes robots reported. No JavaScript; it refreshes every 10 s.

use super::app::App;
use std::fmt::Write;

/// Escapes text for HTML element content and attribute values.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            _ => out.push(c),
        }
    }
    out
}

const STYLE: &str = "body{font-family:system-ui,sans-serif;margin:2em;color:#222;background:#fafafa}\
table{border-collapse:collapse;margin-bottom:1.5em}td,th{border:1px solid #ccc;padding:4px 10px;text-align:left}\
th{background:#eee}h1{margin-bottom:0}.muted{color:#777}.plans{display:flex;flex-wrap:wrap;gap:1em}\
.plan{background:#fff;border:1px solid #ccc;padding:.5em}.plan img{width:320px;display:block}";

/// The page; the recent plans (with links to their artefacts) only when `show_plans`.
pub fn render(app: &App, show_plans: bool) -> String {
    let mut html = String::new();
    let _ = write!(
        html,
        "<!doctype html><html><head><meta charset=\"utf-8\"><meta http-equiv=\"refresh\" content=\"10\">\
         <title>keygrasp</title><style>{STYLE}</style></head><body><h1>keygrasp</h1>\
         <p class=\"muted\">version {} · up {:.0} s · {} · <a href=\"/metrics\">metrics</a> · <a href=\"/openapi.json\">API</a></p>",
        env!("CARGO_PKG_VERSION"),
        app.uptime().as_secs_f64(),
        if app.is_ready() { "ready" } else { "not ready" },
    );
    sessions_section(app, &mut html);
    models_section(app, &mut html);
    outcomes_section(app, &mut html);
    calibration_section(app, &mut html);
    plans_section(app, show_plans, &mut html);
    html.push_str("</body></html>");
    html
}

fn sessions_section(app: &App, html: &mut String) {
    let sessions = app.sessions.snapshot();
    let _ = write!(html, "<h2>Sessions ({})</h2>", sessions.len());
    if sessions.is_empty() {
        html.push_str("<p class=\"muted\">No open session.</p>");
    } else {
        html.push_str("<table><tr><th>id</th><th>class</th><th>frames</th><th>plans</th><th>outcomes</th><th>idle (s)</th></tr>");
        for (id, session, idle) in sessions {
            let short_id = escape(&id[..8.min(id.len())]);
            // A session busy fusing or planning is shown as such rather than waited for.
            let Ok(s) = session.try_lock() else {
                let _ = write!(
                    html,
                    "<tr><td><code>{short_id}…</code></td><td colspan=\"4\" class=\"muted\">busy</td><td>{:.1}</td></tr>",
                    idle.as_secs_f64()
                );
                continue;
            };
            let _ = write!(
                html,
                "<tr><td><code>{short_id}…</code></td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.1}</td></tr>",
                escape(&s.object.class().name),
                s.object.frames_fused(),
                s.plans.len(),
                s.outcomes.len(),
                idle.as_secs_f64()
            );
        }
        html.push_str("</table>");
    }
}

fn models_section(app: &App, html: &mut String) {
    html.push_str("<h2>Models</h2>");
    match app.list_models() {
        Ok(models) => {
            html.push_str("<table><tr><th>class</th><th>task</th><th>model</th><th>version</th><th>exemplars</th></tr>");
            for m in models {
                let _ = write!(
                    html,
                    "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                    escape(&m.class),
                    escape(&m.task),
                    escape(&m.model_id),
                    m.version,
                    m.exemplar_ids.len()
                );
            }
            html.push_str("</table>");
        }
        Err(err) => {
            let _ = write!(html, "<p class=\"muted\">{}</p>", escape(&err.to_string()));
        }
    }
}

fn outcomes_section(app: &App, html: &mut String) {
    html.push_str("<h2>Success rates (reported outcomes)</h2>");
    let outcomes = app.outcome_counts();
    if outcomes.is_empty() {
        html.push_str("<p class=\"muted\">No outcome reported yet.</p>");
    } else {
        html.push_str(
            "<table><tr><th>model@version</th><th>reported</th><th>held</th><th>task met</th><th>synthetic (not in the rates)</th></tr>",
        );
        for (model, c) in outcomes {
            let pct = |n: u64| 100.0 * n as f64 / c.reported.max(1) as f64;
            let _ = write!(
                html,
                "<tr><td>{}</td><td>{}</td><td>{} ({:.0} %)</td><td>{} ({:.0} %)</td><td>{}</td></tr>",
                escape(&model),
                c.reported,
                c.held,
                pct(c.held),
                c.task_met,
                pct(c.task_met),
                c.synthetic
            );
        }
        html.push_str("</table>");
    }
}

fn calibration_section(app: &App, html: &mut String) {
    html.push_str("<h2>Success calibration (isotonic, per model)</h2>");
    html.push_str("<p class=\"muted\">Reliability on a held-out half of each model's samples (simulated prior plus real reports): bars are the observed success rate per bin of predicted probability, red ticks the mean prediction, grey the diagonal of perfect calibration.</p>");
    match app.calibration_views() {
        Ok(views) => {
            html.push_str("<div class=\"plans\">");
            for v in views {
                let ece = v
                    .held_out_ece
                    .map_or("–".to_string(), |e| format!("{e:.3}"));
                let (class, task) = v.key.split_once('/').unwrap_or((&v.key, ""));
                let _ = write!(
                    html,
                    "<div class=\"plan\"><b>{}</b> v{}<br>{} sim · {} reported · ECE {}<br>",
                    escape(&v.key),
                    v.model_version,
                    v.sim_samples,
                    v.reported_samples,
                    ece
                );
                if v.sim_samples + v.reported_samples >= 2 {
                    let _ = write!(
                        html,
                        "<img src=\"/v1/calibration/{}/{}/reliability.png\" alt=\"reliability of {}\">",
                        escape(class),
                        escape(task),
                        escape(&v.key)
                    );
                }
                html.push_str("</div>");
            }
            html.push_str("</div>");
        }
        Err(err) => {
            let _ = write!(html, "<p class=\"muted\">{}</p>", escape(&err.to_string()));
        }
    }
    hold_calibration_section(app, html);
}

/// Per class: the hold calibration (stability score → held) that a grasp offered as not
/// task-suitable carries instead of a success probability.
fn hold_calibration_section(app: &App, html: &mut String) {
    html.push_str("<h3>Hold calibration (isotonic, per class)</h3>");
    html.push_str("<p class=\"muted\">The probability that a grasp holds, whatever the task: what the grasp offered as not task-suitable carries (outcome <code>held</code>). Fitted on the stability score (P1, P2, P4) of every judged grasp of the evaluation, plus every real report of the class. A task sequence's probability is the product of its tasks' calibrations.</p>");
    match app.hold_calibration_views() {
        Ok(views) => {
            html.push_str("<div class=\"plans\">");
            for v in views {
                let ece = v
                    .held_out_ece
                    .map_or("–".to_string(), |e| format!("{e:.3}"));
                let _ = write!(
                    html,
                    "<div class=\"plan\"><b>{}</b> (held)<br>{} sim · {} reported · ECE {}<br>",
                    escape(&v.class),
                    v.sim_samples,
                    v.reported_samples,
                    ece
                );
                if v.sim_samples + v.reported_samples >= 2 {
                    let _ = write!(
                        html,
                        "<img src=\"/v1/hold-calibration/{}/reliability.png\" alt=\"hold reliability of {}\">",
                        escape(&v.class),
                        escape(&v.class)
                    );
                }
                html.push_str("</div>");
            }
            html.push_str("</div>");
        }
        Err(err) => {
            let _ = write!(html, "<p class=\"muted\">{}</p>", escape(&err.to_string()));
        }
    }
}

fn plans_section(app: &App, show_plans: bool, html: &mut String) {
    let plans = app.recent_plans();
    let _ = write!(html, "<h2>Recent plans ({})</h2>", plans.len());
    if !show_plans {
        html.push_str("<p class=\"muted\">The plan list is shown to admins only (see <code>plan_artefacts</code>).</p>");
    } else if plans.is_empty() {
        html.push_str("<p class=\"muted\">No plan yet.</p>");
    } else {
        html.push_str("<div class=\"plans\">");
        for p in plans {
            let _ = write!(
                html,
                "<div class=\"plan\"><b>{} / {}</b><br>model {} v{} · {} grasps · best {} ({}) · {:.0} ms",
                escape(&p.object_class),
                escape(&p.task),
                escape(&p.model_id),
                p.model_version,
                p.grasps,
                p.best_score
                    .map(|s| format!("{s:.3}"))
                    .unwrap_or_else(|| "–".into()),
                escape(&p.breakdown),
                p.latency_ms
            );
            if p.heatmap_png.is_some() {
                let _ = write!(
                    html,
                    "<img src=\"/plans/{}/heatmap.png\" alt=\"task heatmap\">",
                    escape(&p.plan_id)
                );
            }
            html.push_str("</div>");
        }
        html.push_str("</div>");
    }
}

#[cfg(test)]
mod tests {
    use super::escape;

    #[test]
    fn escapes_markup() {
        assert_eq!(
            escape("<a href=\"x\">&'"),
            "&lt;a href=&quot;x&quot;&gt;&amp;&#39;"
        );
    }
}
