//! The verdict of [`Limits`] on a [`ReconstructReport`]: each feature is matched to the
//! first class whose footprint range takes it (else the default `[feature]` limits) and
//! checked; the image fails when a field limit, a class count or any feature fails.
//! [`apply`] stores the verdict in the report (`summary.json`'s `verdict`).

use super::limits::{FeatureLimits, Limits, Range, feature_verdict, outcome};
use crate::reconstruct::height::FeatureSummary;
use crate::reconstruct::job::{ReconstructReport, Reconstruction};
use crate::reconstruct::record::Verdict;

/// Judges `rec` under `limits` (when given) and records the verdict in its report.
pub fn apply(rec: &mut Reconstruction, limits: Option<&Limits>) {
    if let Some(l) = limits {
        rec.report.verdict = Some(judge(l, &rec.report));
    }
}

/// The broken limits of one feature under `lim`.
fn feature_breaches(f: &FeatureSummary, lim: &FeatureLimits) -> Vec<String> {
    let mut failed = Vec::new();
    let values = [
        ("peak_height_um", lim.peak_height_um, f.peak_height_um, true),
        ("volume_um3", lim.volume_um3, f.volume_um3, true),
        ("footprint_mm2", lim.footprint_mm2, f.footprint_mm2, false),
        (
            "contact_angle_deg",
            lim.contact_angle_deg,
            f.contact_angle_deg,
            false,
        ),
        (
            "max_inclination_deg",
            lim.max_inclination_deg,
            f.max_inclination_deg,
            false,
        ),
    ];
    for (key, range, v, bounded_below) in values {
        let Some(r) = range else { continue };
        if f.aliased_px > 0 {
            failed.push(format!(
                "{key} = {v:.4} cannot be judged: the hue changes too fast to unwrap on {} of the feature's pixels, so it may be off by whole hue turns",
                f.aliased_px
            ));
        } else if let Some(why) = r.breach(key, v) {
            failed.push(why);
        } else if bounded_below && f.peak_is_lower_bound && r.max.is_some() {
            failed.push(format!(
                "{key} ≥ {v:.4} is only a lower bound (slopes beyond the calibrated range): cannot show ≤ max {}",
                r.max.unwrap_or(f64::NAN)
            ));
        }
    }
    failed
}

/// The index of the class that takes a feature of this footprint.
fn class_of(l: &Limits, footprint_mm2: f64) -> Option<usize> {
    l.class.iter().position(|c| {
        let r = c.match_footprint_mm2;
        r.min.is_none_or(|lo| footprint_mm2 >= lo) && r.max.is_none_or(|hi| footprint_mm2 <= hi)
    })
}

fn count_breach(key: &str, r: &Option<Range>, n: usize) -> Option<String> {
    r.as_ref().and_then(|r| r.breach(key, n as f64))
}

/// The verdict on `report`.
pub fn judge(l: &Limits, report: &ReconstructReport) -> Verdict {
    let mut class_counts = vec![0usize; l.class.len()];
    let features: Vec<_> = report
        .features
        .iter()
        .map(|f| {
            let class = class_of(l, f.footprint_mm2);
            let (name, lim) = match class {
                Some(i) => {
                    class_counts[i] += 1;
                    (Some(l.class[i].name.clone()), &l.class[i].limits)
                }
                None => (None, &l.feature),
            };
            let mut failed = feature_breaches(f, lim);
            if class.is_none() && l.require_class {
                failed.insert(
                    0,
                    format!("no class takes a footprint of {:.4} mm²", f.footprint_mm2),
                );
            }
            feature_verdict(f.label, name, failed)
        })
        .collect();
    let mut failed = Vec::new();
    failed.extend(count_breach(
        "features",
        &l.field.features,
        report.features.len(),
    ));
    for (c, n) in l.class.iter().zip(&class_counts) {
        if let Some(why) = count_breach(&format!("class {:?} count", c.name), &c.count, *n) {
            failed.push(why);
        }
    }
    let iso = report.iso.as_ref();
    let field = &l.field;
    let params = [
        ("Sa_um", field.Sa_um, iso.map(|i| i.Sa)),
        ("Sq_um", field.Sq_um, iso.map(|i| i.Sq)),
        ("Sp_um", field.Sp_um, iso.map(|i| i.Sp)),
        ("Sv_um", field.Sv_um, iso.map(|i| i.Sv)),
        ("Sz_um", field.Sz_um, iso.map(|i| i.Sz)),
        ("Ssk", field.Ssk, iso.map(|i| i.Ssk)),
        ("Sku", field.Sku, iso.map(|i| i.Sku)),
        (
            "invalid_share",
            field.invalid_share,
            Some(report.invalid_share),
        ),
    ];
    let aliased: usize = report.features.iter().map(|f| f.aliased_px).sum();
    for (key, range, v) in params {
        let Some(r) = range else { continue };
        if aliased > 0 && key != "invalid_share" {
            failed.push(format!(
                "{key} cannot be judged: the hue changes too fast to unwrap on {aliased} pixels, so the heights may be off by whole hue turns"
            ));
        } else if let Some(why) = r.breach(key, v.unwrap_or(f64::NAN)) {
            failed.push(why);
        }
    }
    let any_feature = features.iter().any(|f| !f.failed.is_empty());
    let result = if any_feature {
        crate::reconstruct::record::Outcome::Fail
    } else {
        outcome(&failed)
    };
    Verdict {
        result,
        limits: l.source.clone(),
        failed,
        features,
    }
}
