//! The report's HTML sections built from `summary.json`'s content (a `serde_json`
//! value, so fields other parts of the crate add, such as uncertainties, show up
//! without this module knowing their type): the verdict, the feature table, the ISO
//! 25178 parameters, the warnings and the provenance. Every text is HTML-escaped.

use serde_json::Value;
use std::fmt::Write;

/// `s` with `& < > " '` escaped for HTML text and attributes.
pub fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            c => o.push(c),
        }
    }
    o
}

fn f64_of(v: &Value, key: &str) -> Option<f64> {
    v.get(key).and_then(Value::as_f64).filter(|x| x.is_finite())
}

/// The first finite value among `keys` (the names an uncertainty may have).
fn first(v: &Value, keys: &[&str]) -> Option<f64> {
    keys.iter().find_map(|k| f64_of(v, k))
}

/// `x` to `dec` decimals, with `± u` when an uncertainty is known.
fn with_u(x: Option<f64>, u: Option<f64>, dec: usize) -> String {
    match (x, u) {
        (Some(x), Some(u)) => format!("{x:.dec$} ± {u:.dec$}"),
        (Some(x), None) => format!("{x:.dec$}"),
        _ => "–".into(),
    }
}

/// The verdict banner and the image-level limits broken.
pub fn verdict(r: &Value) -> String {
    let Some(v) = r.get("verdict").filter(|v| !v.is_null()) else {
        return "<div class=\"verdict none\">no limits given (run with --limits limits.toml for a verdict)</div>".into();
    };
    let res = v.get("result").and_then(Value::as_str).unwrap_or("FAIL");
    let mut o = format!(
        "<div class=\"verdict {0}\" id=\"verdict\">{0}</div>",
        esc(res)
    );
    let limits = v.get("limits").and_then(Value::as_str).unwrap_or("");
    let _ = write!(o, " <span>limits: {}</span>", esc(limits));
    let failed = strings(v.get("failed"));
    let feats = v
        .get("features")
        .and_then(Value::as_array)
        .map_or(0, |a| a.iter().filter(|f| f["result"] == "FAIL").count());
    if !failed.is_empty() || feats > 0 {
        o.push_str("<ul class=\"failed\">");
        for f in failed {
            let _ = write!(o, "<li>{}</li>", esc(&f));
        }
        if feats > 0 {
            let _ = write!(o, "<li>{feats} feature(s) fail: see the table</li>");
        }
        o.push_str("</ul>");
    }
    o
}

fn strings(v: Option<&Value>) -> Vec<String> {
    v.and_then(Value::as_array)
        .map(|a| {
            a.iter()
                .filter_map(|s| s.as_str().map(String::from))
                .collect()
        })
        .unwrap_or_default()
}

/// The per-feature table: verdict, class, peak, volume, footprint, contact angle (with
/// uncertainties when the report has them), max α, polarity and flags.
pub fn features(r: &Value) -> String {
    let empty = vec![];
    let fs = r
        .get("features")
        .and_then(Value::as_array)
        .unwrap_or(&empty);
    if fs.is_empty() && r["solver"].is_null() {
        return "<p>No heights were computed (inclination only), so no features.</p>".into();
    }
    if fs.is_empty() {
        return "<p>No feature: the frame is level background.</p>".into();
    }
    let verdicts = r.pointer("/verdict/features").and_then(Value::as_array);
    let mut o = String::from(
        "<table id=\"features\"><tr><th>#</th><th>verdict</th><th class=\"l\">class</th><th>peak µm</th><th>volume mm³</th><th>footprint mm²</th><th>contact angle °</th><th>max α °</th><th class=\"l\">polarity</th><th class=\"l\">flags / limits broken</th></tr>",
    );
    for f in fs {
        let label = f.get("label").and_then(Value::as_u64).unwrap_or(0);
        let v = verdicts.and_then(|a| a.iter().find(|v| v["label"].as_u64() == Some(label)));
        let res = v.and_then(|v| v["result"].as_str()).unwrap_or("");
        let class = v.and_then(|v| v["class"].as_str()).unwrap_or("");
        let lower = f["peak_is_lower_bound"].as_bool() == Some(true);
        let peak = with_u(
            first(f, &["peak_height_um", "peak_um"]),
            first(f, &["peak_u_um", "peak_height_u_um", "peak_height_um_u"]),
            3,
        );
        let mm3 = |x: Option<f64>| x.map(|x| x * 1e-9);
        let vol = with_u(
            first(f, &["volume_mm3"]).or(mm3(f64_of(f, "volume_um3"))),
            first(f, &["volume_u_mm3", "volume_mm3_u"])
                .or(mm3(first(f, &["volume_u_um3", "volume_um3_u"]))),
            6,
        );
        let foot = with_u(
            f64_of(f, "footprint_mm2"),
            first(f, &["footprint_u_mm2", "footprint_mm2_u"]),
            4,
        );
        let ca = with_u(
            f64_of(f, "contact_angle_deg"),
            first(f, &["contact_angle_u_deg", "contact_angle_deg_u"]),
            3,
        );
        let mut flags: Vec<String> = Vec::new();
        if lower {
            flags.push("peak and volume are lower bounds (over range)".into());
        }
        if f["touches_frame"].as_bool() == Some(true) {
            flags.push("touches the frame".into());
        }
        if f["aliased_px"].as_u64().is_some_and(|n| n > 0) {
            flags.push("hue aliased: may be off by whole hue turns".into());
        }
        flags.extend(v.map(|v| strings(v.get("failed"))).unwrap_or_default());
        let _ = write!(
            o,
            "<tr><td>{label}</td><td class=\"{r}\">{r}</td><td class=\"l\">{}</td><td>{}{peak}</td><td>{vol}</td><td>{foot}</td><td>{ca}</td><td>{}</td><td class=\"l\">{}</td><td class=\"l\">{}</td></tr>",
            esc(class),
            if lower { "≥ " } else { "" },
            with_u(f64_of(f, "max_inclination_deg"), None, 3),
            esc(f["polarity"].as_str().unwrap_or("")),
            esc(&flags.join("; ")),
            r = esc(res),
        );
    }
    o.push_str("</table><p class=\"note\">± : expanded uncertainty U (k = 2) where the report has one.</p>");
    o
}

/// ISO 25178-2 parameters of the field and of each feature's box.
pub fn iso(r: &Value) -> String {
    const KEYS: [&str; 7] = ["Sa", "Sq", "Sp", "Sv", "Sz", "Ssk", "Sku"];
    let mut o = String::from("<table id=\"iso\"><tr><th class=\"l\">area</th>");
    for k in KEYS {
        let unit = if k.starts_with("Ss") || k == "Sku" {
            ""
        } else {
            " µm"
        };
        let _ = write!(o, "<th>{k}{unit}</th>");
    }
    o.push_str("</tr>");
    let mut row = |name: String, v: &Value| {
        let _ = write!(o, "<tr><td class=\"l\">{}</td>", esc(&name));
        for k in KEYS {
            let u = first(
                v,
                &[&format!("{k}_u_um"), &format!("{k}_u"), &format!("U_{k}")],
            );
            let _ = write!(o, "<td>{}</td>", with_u(f64_of(v, k), u, 4));
        }
        o.push_str("</tr>");
    };
    if let Some(v) = r.get("iso").filter(|v| !v.is_null()) {
        row("field (plane-levelled)".into(), v);
    }
    for f in r
        .get("features")
        .and_then(Value::as_array)
        .into_iter()
        .flatten()
    {
        if let Some(v) = f.get("iso").filter(|v| !v.is_null()) {
            row(format!("feature {} (its box)", f["label"]), v);
        }
    }
    o.push_str("</table>");
    o
}

/// The warnings, or a line saying there are none.
pub fn warnings(r: &Value) -> String {
    let w = strings(r.get("warnings"));
    if w.is_empty() {
        return "<p>None: status ok.</p>".into();
    }
    let mut o = String::from("<ul class=\"warnings\">");
    for s in w {
        let _ = write!(o, "<li>{}</li>", esc(&s));
    }
    o.push_str("</ul>");
    o
}

/// Provenance: input, tool, calibration (path, SHA-256, sweep date, range, held-out
/// residual), system, solver, pixel size and the stage times.
pub fn provenance(r: &Value, date: &str) -> String {
    let mut rows: Vec<(String, String)> = vec![
        ("input".into(), r["input"].as_str().unwrap_or("").into()),
        ("report written".into(), date.into()),
        (
            "tool".into(),
            r.pointer("/provenance/tool")
                .and_then(Value::as_str)
                .unwrap_or("")
                .into(),
        ),
        (
            "system".into(),
            r.pointer("/provenance/system")
                .and_then(Value::as_str)
                .unwrap_or("–")
                .into(),
        ),
        (
            "solver".into(),
            r["solver"]
                .as_str()
                .unwrap_or("– (inclination only)")
                .into(),
        ),
        (
            "pixel size".into(),
            format!(
                "{} µm ({})",
                r["pixel_um"],
                r["pixel_size_source"].as_str().unwrap_or("")
            ),
        ),
        (
            "frame".into(),
            format!("{} × {} px", r["size_px"][0], r["size_px"][1]),
        ),
    ];
    if let Some(c) = r
        .pointer("/provenance/calibration")
        .filter(|c| !c.is_null())
    {
        let s = |k: &str| c[k].as_str().unwrap_or("").to_string();
        rows.push(("calibration".into(), s("path")));
        rows.push(("calibration SHA-256".into(), s("sha256")));
        rows.push((
            "calibrated".into(),
            format!(
                "{} by {} (sweep SHA-256 {})",
                s("date"),
                s("tool"),
                s("sweep_sha256")
            ),
        ));
        rows.push((
            "calibrated θ range".into(),
            format!(
                "{}° – {}°",
                c["theta_range_deg"][0], c["theta_range_deg"][1]
            ),
        ));
        if let Some(h) = f64_of(c, "heldout_rms_deg") {
            rows.push(("held-out residual RMS".into(), format!("{h:.5}°")));
        }
    }
    if let Some(t) = r.get("timings") {
        let g = |k: &str| f64_of(t, k).unwrap_or(0.0);
        rows.push((
            "times".into(),
            format!(
                "decode {:.3} s, angle {:.3} s, height {:.3} s",
                g("decode_s"),
                g("angle_s"),
                g("height_s")
            ),
        ));
    }
    let mut o = String::from("<dl class=\"prov\" id=\"provenance\">");
    for (k, v) in rows {
        let _ = write!(o, "<dt>{}</dt><dd>{}</dd>", esc(&k), esc(&v));
    }
    o.push_str("</dl>");
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uncertainties_show_when_the_report_has_them_and_text_is_escaped() {
        let mut r = serde_json::json!({
            "features": [{"label": 1, "peak_height_um": 12.3456, "volume_um3": 2.0e6,
                          "footprint_mm2": 0.25, "contact_angle_deg": 2.5,
                          "max_inclination_deg": 2.9, "polarity": "bump"}],
            "warnings": ["a <b> & c"],
        });
        let t = features(&r);
        assert!(t.contains("12.346</td>") && !t.contains(" ± "), "{t}");
        r["features"][0]["peak_u_um"] = 0.05.into();
        r["features"][0]["contact_angle_u_deg"] = 0.01.into();
        let t = features(&r);
        assert!(
            t.contains("12.346 ± 0.050") && t.contains("2.500 ± 0.010"),
            "{t}"
        );
        assert_eq!(
            warnings(&r),
            "<ul class=\"warnings\"><li>a &lt;b&gt; &amp; c</li></ul>"
        );
        assert!(verdict(&r).contains("no limits given"));
        assert!(!t.contains("hue aliased"), "{t}");
        r["features"][0]["aliased_px"] = 7.into();
        assert!(features(&r).contains("hue aliased"));
    }
}
