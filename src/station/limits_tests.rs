//! Tests of the limits file and its verdicts on the two-bump fixture (feature 1: 5 µm
//! high, feature 2: 2 µm).

use super::*;
use crate::station::fixture::two_bumps;

fn refused(text: &str) -> String {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("limits.toml");
    std::fs::write(&p, text).unwrap();
    Limits::load(&p).unwrap_err().to_string()
}

#[test]
fn bad_limits_are_refused_in_one_line_naming_the_key() {
    let e = refused("[feature]\npeak_height_um = { min = 50.0, max = 40.0 }\n");
    assert!(e.contains("feature.peak_height_um: min 50 > max 40"), "{e}");
    let e = refused("[feature]\npeak_height_um = { max = nan }\n");
    assert!(
        e.contains("feature.peak_height_um") && e.contains("not a number"),
        "{e}"
    );
    let e = refused("[feature]\npeak_heigth_um = { max = 4.0 }\n");
    assert!(e.contains("line 2") && e.contains("peak_heigth_um"), "{e}");
    let e = refused("[field]\nSa_um = { max = 1.0, typo = 2 }\n");
    assert!(e.contains("typo"), "{e}");
    let e = refused("[[class]]\nname = \"s\"\nmatch_footprint_mm2 = {}\n");
    assert!(
        e.contains("class[0] (\"s\").match_footprint_mm2: an empty range"),
        "{e}"
    );
    for e in [
        refused("[feature]\npeak_height_um = { min = 50.0, max = 40.0 }\n"),
        refused("[feature]\nvolume = 3\n"),
    ] {
        assert_eq!(e.lines().count(), 1, "{e}");
    }
}

#[test]
fn each_feature_and_the_image_get_a_verdict_with_the_limits_broken() {
    let rec = two_bumps();
    let f = &rec.report.features;
    assert_eq!(f.len(), 2);
    assert!((f[0].peak_height_um - 4.85).abs() < 0.2 && (f[1].peak_height_um - 2.0).abs() < 0.2);
    let l = Limits::parse("[feature]\npeak_height_um = { min = 1.0, max = 4.0 }\n").unwrap();
    let v = l.judge(&rec.report);
    assert_eq!(v.result, Outcome::Fail);
    assert_eq!(v.features[0].result, Outcome::Fail);
    assert!(
        v.features[0].failed[0].starts_with("peak_height_um 4.8"),
        "{v:?}"
    );
    assert!(v.features[0].failed[0].ends_with("> max 4"), "{v:?}");
    assert_eq!(
        (v.features[1].result, v.features[1].label),
        (Outcome::Pass, 2)
    );
    assert!(v.failed.is_empty());
    let pass = Limits::parse(
        "[feature]\npeak_height_um = { max = 6.0 }\n[field]\nfeatures = { max = 2 }\n",
    )
    .unwrap();
    assert_eq!(pass.judge(&rec.report).result, Outcome::Pass);
    let l = Limits::parse("[field]\nfeatures = { max = 1 }\nSz_um = { max = 1.0 }\n").unwrap();
    let v = l.judge(&rec.report);
    assert_eq!(v.result, Outcome::Fail);
    assert_eq!(v.failed[0], "features 2 > max 1");
    assert!(v.failed[1].starts_with("Sz_um "), "{v:?}");
    assert!(v.features.iter().all(|f| f.result == Outcome::Pass));
}

#[test]
fn features_are_matched_to_classes_by_footprint() {
    let rec = two_bumps();
    let (a0, a1) = (
        rec.report.features[0].footprint_mm2,
        rec.report.features[1].footprint_mm2,
    );
    assert!(a0 > a1, "{a0} {a1}");
    let cut = 0.5 * (a0 + a1);
    let text = format!(
        "require_class = true\n[[class]]\nname = \"small\"\nmatch_footprint_mm2 = {{ max = {cut} }}\npeak_height_um = {{ max = 1.5 }}\ncount = {{ max = 0 }}\n"
    );
    let v = Limits::parse(&text).unwrap().judge(&rec.report);
    assert_eq!(v.features[1].class.as_deref(), Some("small"));
    assert!(v.features[1].failed[0].contains("> max 1.5"), "{v:?}");
    assert_eq!(v.features[0].class, None);
    assert!(
        v.features[0].failed[0].starts_with("no class takes"),
        "{v:?}"
    );
    assert_eq!(
        v.failed,
        vec!["class \"small\" count 1 > max 0".to_string()]
    );
}

#[test]
fn an_aliased_feature_cannot_pass() {
    let mut rec = two_bumps();
    rec.report.features[1].aliased_px = 3;
    let v = Limits::parse("[feature]\npeak_height_um = { max = 60.0 }\n")
        .unwrap()
        .judge(&rec.report);
    assert_eq!(v.features[0].result, Outcome::Pass);
    assert_ne!(v.features[1].result, Outcome::Pass);
    assert!(
        v.features[1].failed[0].contains("cannot be judged"),
        "{v:?}"
    );
    // Nor can the field's height parameters.
    let v = Limits::parse("[field]\nSa_um = { max = 60.0 }\n")
        .unwrap()
        .judge(&rec.report);
    assert_eq!(v.result, Outcome::Fail);
    assert!(
        v.failed
            .iter()
            .any(|f| f.contains("Sa_um cannot be judged")),
        "{v:?}"
    );
}

#[test]
fn a_lower_bound_peak_cannot_pass_a_maximum() {
    let mut rec = two_bumps();
    rec.report.features[1].peak_is_lower_bound = true;
    let v = Limits::parse("[feature]\npeak_height_um = { max = 6.0 }\n")
        .unwrap()
        .judge(&rec.report);
    assert_eq!(v.features[0].result, Outcome::Pass);
    assert!(
        v.features[1].failed[0].contains("only a lower bound"),
        "{v:?}"
    );
}
