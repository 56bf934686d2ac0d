//! The HTML pages: the index of sessions, the annotation page, the summary, and what they
//! load (panorama PNGs, the live-refresh event stream). Pages render from a session's
//! published [`crate::session::View`] snapshot; every change goes through [`crate::session::Worker::submit`].

use askama::Template;
use axum::http::StatusCode;
use axum::response::Html;

use super::ApiError;
use crate::session::SessionCurves;

mod index;
mod session;
mod signin;
mod stream;
mod summary;

pub(super) use index::IndexPage;
pub use index::sessions_index;
pub use session::{panorama_show, session_show};
pub(super) use signin::SignInPage;
pub use stream::events_stream;
pub use summary::summary_show;

pub(super) fn render(t: &impl Template) -> Result<Html<String>, ApiError> {
    t.render()
        .map(Html)
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e))
}

/// What a page says where ground truth is withheld.
pub(super) const TRUTH_LATER: &str = "shown once every episode is answered (the session was \
     created without show-truth, so no chart tells an answer was wrong)";

/// The charts; without the truth and base series while ground truth is withheld.
fn charts(c: &SessionCurves, truth_hidden: bool) -> (String, String) {
    // Each legend entry carries the latest value, so the chart's reading is in words too.
    let named = |what: &str, v: &[Option<f64>]| match v.iter().rev().flatten().next() {
        Some(x) => format!("{what} {x:.1}"),
        None => what.to_string(),
    };
    let some = |v: &[f64]| v.iter().map(|&x| Some(x)).collect::<Vec<_>>();
    let mut raw: Vec<(&str, &str, Vec<Option<f64>>)> =
        vec![("s-fb", "labels", c.curves.cumulative_feedback_sr.clone())];
    if !truth_hidden {
        raw.push(("s-gt", "truth", some(&c.curves.cumulative_sr)));
        raw.push(("s-base", "base", some(&c.curves.cumulative_base_sr)));
    }
    if c.cumulative_predictor_sr.iter().any(Option::is_some) {
        raw.push(("s-pred", "predictor", c.cumulative_predictor_sr.clone()));
    }
    // The plasticity signals (with gold episodes): gold SR over the alarm's window beside
    // the base policy's on the same episodes, and how often the predictor disagreed.
    if !truth_hidden && c.gold_sr.iter().any(Option::is_some) {
        raw.push(("s-gold", "gold", c.gold_sr.clone()));
        raw.push(("s-goldbase", "gold base", c.gold_base_sr.clone()));
    }
    if c.predictor_disagreement.iter().any(Option::is_some) {
        raw.push((
            "s-dis",
            "predictor disagrees",
            c.predictor_disagreement.clone(),
        ));
    }
    let labels: Vec<String> = raw.iter().map(|(_, what, v)| named(what, v)).collect();
    let series: Vec<(&str, &str, Vec<Option<f64>>)> = raw
        .into_iter()
        .zip(&labels)
        .map(|((class, _, v), label)| (class, label.as_str(), v))
        .collect();
    let sr = crate::plot::inline("cumulative success rate (%)", &series, Some((0.0, 100.0)));
    let change = c.weight_change();
    let label = format!("{}: {}", change.title(), change.latest());
    let l1 = crate::plot::inline(
        change.title(),
        &[("s-l1", &label, some(&change.values))],
        Some(change.axis),
    );
    (sr, l1)
}

/// The annotator name the page's script keeps in the `feedtta_annotator` cookie.
pub(super) fn cookie_annotator(headers: &axum::http::HeaderMap) -> Option<String> {
    headers
        .get_all(axum::http::header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .find_map(|c| c.trim().strip_prefix("feedtta_annotator="))
        .and_then(|v| {
            form_urlencoded::parse(format!("n={v}").as_bytes())
                .next()
                .map(|(_, n)| n.trim().to_string())
        })
        .filter(|n| !n.is_empty() && crate::session::validate_label("annotator", n).is_ok())
}

#[cfg(test)]
mod tests {
    use super::index::CreateForm;
    use super::*;
    use crate::web::listing::Row;
    use crate::world::Split;

    #[test]
    fn text_from_data_is_escaped_in_pages() {
        let evil = "<script>alert(1)</script>\"'&";
        let page = IndexPage {
            rows: vec![
                Ok(Row {
                    name: "s1".into(),
                    world: evil.into(),
                    split: Split::ValUnseen,
                    learner: evil.into(),
                    answered: 1,
                    episodes: 2,
                    feedback_sr: None,
                    sr: None,
                    truth_hidden: false,
                    never: false,
                }),
                Err(evil.into()),
            ],
            default_world: evil.into(),
            offers: crate::web::offers::Offers {
                worlds: vec![crate::web::offers::Choice {
                    value: evil.into(),
                    label: evil.into(),
                }],
                policies: vec![crate::web::offers::Choice {
                    value: evil.into(),
                    label: evil.into(),
                }],
            },
            message: Some(evil.into()),
            form: CreateForm::default(),
            can_create: true,
        };
        let html = page.render().unwrap();
        // Issue 25: the form lists every method of the engine's one list, atena included,
        // and a field for each learner setting the table puts on the form.
        for (_, m) in crate::learn::Method::ALL {
            assert!(html.contains(&format!("<option>{m}</option>")), "{m}");
        }
        for s in crate::learn::LEARNER_SETTINGS.iter().filter(|s| s.on_form) {
            assert!(html.contains(&format!("name=\"{}\"", s.name)), "{}", s.name);
        }
        assert!(!html.contains("<script>alert"), "{html}");
        // askama writes `<` as `&#60;`; whichever entity, the text is there and inert.
        assert!(
            html.contains("script&#62;alert(1)&#60;/script")
                || html.contains("script&gt;alert(1)&lt;/script"),
            "{html}"
        );
    }
}
