//! `summary.csv` of a batch: one row per image and feature ([`CSV_HEADER`]), written by
//! the CLI batch ([`crate::station::batch::run_batch`]) and by any other engine that
//! runs the images one by one ([`crate::station::batch::run_image`] on each, e.g. the
//! Python package under Dask), so both write the same file value for value.
//!
//! Numbers are formatted with six decimals, booleans as `true`/`false`; an image without
//! features has one row with feature `0`, a failed image one row with its error in
//! `message`; the warnings of an image are joined with ` | `.

use crate::io::outdir::{OutDir, OutDirError};
use crate::station::batch::ImageResult;
use serde_json::Value;
use std::path::PathBuf;

/// The columns of `summary.csv`. Those from `peak_height_um` to `aliased_px` are the
/// feature's keys in `summary.json` (the `_u_` ones its expanded uncertainties, k = 2,
/// empty where unknown or not computed).
pub const CSV_HEADER: [&str; 26] = [
    "image",
    "status",
    "feature",
    "peak_height_um",
    "peak_u_um",
    "peak_is_lower_bound",
    "touches_frame",
    "volume_um3",
    "volume_u_um3",
    "footprint_mm2",
    "max_inclination_deg",
    "contact_angle_deg",
    "contact_angle_u_deg",
    "contact_angle_method",
    "polarity",
    "invalid_px",
    "over_range_px",
    "aliased_px",
    "Sa_um",
    "Sq_um",
    "Sz_um",
    "message",
    "verdict",
    "image_failed_limits",
    "feature_verdict",
    "feature_failed_limits",
];

/// The column named `name` of [`CSV_HEADER`].
fn col(name: &str) -> usize {
    CSV_HEADER
        .iter()
        .position(|c| *c == name)
        .expect("a column of CSV_HEADER")
}

/// The file name of the summary in a batch's root folder.
pub const SUMMARY_CSV: &str = "summary.csv";

/// A summary value as a CSV cell: numbers with six decimals, booleans and strings as
/// they are, anything else (absent, null, NaN) empty.
pub(crate) fn cell(v: &Value, key: &str) -> String {
    match v.get(key) {
        Some(Value::Number(n)) => n.as_f64().map_or(String::new(), |x| format!("{x:.6}")),
        Some(Value::Bool(b)) => b.to_string(),
        Some(Value::String(s)) => s.clone(),
        _ => String::new(),
    }
}

/// The strings of a JSON array joined by ` | `.
fn joined(v: Option<&Value>) -> String {
    v.and_then(Value::as_array)
        .map(|w| {
            w.iter()
                .filter_map(Value::as_str)
                .collect::<Vec<_>>()
                .join(" | ")
        })
        .unwrap_or_default()
}

/// The CSV rows of one image (one per feature, or one for the image), in
/// [`CSV_HEADER`]'s order; with limits, the image's and each feature's verdict and the
/// limits broken in the last four columns.
pub fn csv_rows(r: &ImageResult) -> Vec<Vec<String>> {
    let name = r.image.display().to_string();
    let mut base = vec![String::new(); CSV_HEADER.len()];
    base[0] = name;
    base[1] = r.status.clone();
    let Some(s) = &r.summary else {
        base[col("message")] = r.error.clone().unwrap_or_default();
        return vec![base];
    };
    base[col("message")] = joined(s.get("warnings"));
    let features = s
        .get("features")
        .and_then(Value::as_array)
        .cloned()
        .unwrap_or_default();
    let verdict = s.get("verdict").filter(|v| !v.is_null());
    if let Some(v) = verdict {
        base[col("verdict")] = cell(v, "result");
        base[col("image_failed_limits")] = joined(v.get("failed"));
    }
    if features.is_empty() {
        base[2] = "0".into();
        return vec![base];
    }
    let feature_verdicts = verdict
        .and_then(|v| v.get("features"))
        .and_then(Value::as_array);
    features
        .iter()
        .enumerate()
        .map(|(k, f)| {
            let mut row = base.clone();
            if let Some(fv) = feature_verdicts.and_then(|a| a.get(k)) {
                row[col("feature_verdict")] = cell(fv, "result");
                row[col("feature_failed_limits")] = joined(fv.get("failed"));
            }
            row[2] = f.get("label").map_or(String::new(), |l| l.to_string());
            // The columns up to the ISO ones are named as the feature's keys.
            let sa = col("Sa_um");
            for (i, k) in CSV_HEADER.iter().enumerate().take(sa).skip(3) {
                row[i] = cell(f, k);
            }
            let iso = f.get("iso").cloned().unwrap_or(Value::Null);
            for (i, k) in ["Sa", "Sq", "Sz"].iter().enumerate() {
                row[sa + i] = cell(&iso, k);
            }
            row
        })
        .collect()
}

/// Writes `summary.csv` (header, then `rows` in order) whole into the claimed batch
/// folder `root`, and records it there; returns its path.
pub fn write_summary_csv(
    root: &mut OutDir,
    rows: impl IntoIterator<Item = Vec<String>>,
) -> Result<PathBuf, OutDirError> {
    root.commit(SUMMARY_CSV, |p| -> Result<(), csv::Error> {
        let mut w = csv::Writer::from_path(p)?;
        w.write_record(CSV_HEADER)?;
        for row in rows {
            w.write_record(&row)?;
        }
        w.flush()?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn result(summary: Option<Value>, error: Option<&str>) -> ImageResult {
        ImageResult {
            image: "imgs/a.png".into(),
            status: if error.is_some() { "error" } else { "ok" }.into(),
            out_dir: None,
            summary,
            error: error.map(str::to_string),
            resumed: false,
        }
    }

    #[test]
    fn rows_are_one_per_feature_with_six_decimals_and_joined_warnings() {
        let s = json!({
            "warnings": ["w1", "w2"],
            "features": [
                {"label": 1, "peak_height_um": 37.0512345678, "touches_frame": false,
                 "peak_u_um": 0.0412, "aliased_px": 0,
                 "polarity": "Bump", "contact_angle_deg": null, "iso": {"Sa": 1.5, "Sq": 2.0, "Sz": 3.25}},
                {"label": 2, "peak_height_um": 1.0, "iso": null},
            ]
        });
        let rows = csv_rows(&result(Some(s), None));
        assert_eq!(rows.len(), 2);
        let r = &rows[0];
        assert_eq!(r.len(), CSV_HEADER.len());
        assert_eq!(
            (r[0].as_str(), r[1].as_str(), r[2].as_str()),
            ("imgs/a.png", "ok", "1")
        );
        assert_eq!(r[col("peak_height_um")], "37.051235");
        assert_eq!(r[col("peak_u_um")], "0.041200");
        assert_eq!(r[col("aliased_px")], "0.000000");
        assert_eq!(r[col("touches_frame")], "false");
        assert_eq!(r[col("contact_angle_deg")], "", "null is an empty cell");
        assert_eq!(r[col("volume_u_um3")], "", "absent is an empty cell");
        assert_eq!(r[col("polarity")], "Bump");
        assert_eq!(
            (r[col("Sa_um")].as_str(), r[col("Sz_um")].as_str()),
            ("1.500000", "3.250000")
        );
        assert_eq!(r[col("message")], "w1 | w2");
        assert_eq!(rows[1][col("Sa_um")], "");
        assert_eq!(rows[1][col("peak_u_um")], "", "no U: empty, never 0");
    }

    #[test]
    fn an_image_without_features_or_with_an_error_has_one_row() {
        let rows = csv_rows(&result(Some(json!({"features": []})), None));
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0][2], "0");
        let rows = csv_rows(&result(None, Some("imgs/a.png: broken")));
        assert_eq!(rows.len(), 1);
        assert_eq!(
            (rows[0][1].as_str(), rows[0][col("message")].as_str()),
            ("error", "imgs/a.png: broken")
        );
        assert_eq!(rows[0][2], "");
    }

    #[test]
    fn the_summary_is_written_whole_with_its_header_and_recorded() {
        let dir = tempfile::tempdir().unwrap();
        let mut root = OutDir::claim(dir.path(), "test", false).unwrap();
        let rows = csv_rows(&result(None, Some("a, \"quoted\" error")));
        let p = write_summary_csv(&mut root, rows).unwrap();
        root.finish().unwrap();
        let text = std::fs::read_to_string(p).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next().unwrap(), CSV_HEADER.join(","));
        assert!(
            lines
                .next()
                .unwrap()
                .ends_with(",\"a, \"\"quoted\"\" error\",,,,"),
            "{text}"
        );
        let manifest = std::fs::read_to_string(dir.path().join(".oneshot-brdf.json")).unwrap();
        assert!(manifest.contains(SUMMARY_CSV), "{manifest}");
    }
}
