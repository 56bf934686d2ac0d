//! The index page: the sessions, and the form that creates one.

use std::sync::Arc;

use askama::Template;
use axum::extract::State;
use axum::response::Html;

use super::render;
use crate::web::listing::{Row, rows};
use crate::web::{ApiError, Shared, blocking};

#[derive(Template)]
#[template(path = "index.html")]
pub(in crate::web) struct IndexPage {
    /// A session, or why its directory could not be read.
    pub(in crate::web) rows: Vec<Result<Row, String>>,
    pub(in crate::web) default_world: String,
    pub(in crate::web) message: Option<String>,
    pub(in crate::web) form: CreateForm,
}

/// The creation form's choices and defaults, made from the engine's own lists: the splits
/// ([`crate::world::Split::ALL`]) and the learner settings marked for the form in
/// [`crate::learn::LEARNER_SETTINGS`] (their choices, help and defaults), so a method or a
/// setting added there appears here by itself.
pub(in crate::web) struct CreateForm {
    pub(in crate::web) splits: Vec<&'static str>,
    pub(in crate::web) learner: Vec<FormField>,
}

/// One learner setting on the form.
pub(in crate::web) struct FormField {
    pub(in crate::web) name: &'static str,
    pub(in crate::web) label: &'static str,
    pub(in crate::web) help: String,
    /// The choices of a select; empty for a text input.
    pub(in crate::web) options: Vec<&'static str>,
    /// The input's starting value (a number's default) ...
    pub(in crate::web) value: String,
    /// ... or, without one, what leaving it empty means.
    pub(in crate::web) placeholder: String,
    /// The keyboard a phone offers: `decimal`, `numeric`, or none for text.
    pub(in crate::web) inputmode: &'static str,
}

impl Default for CreateForm {
    fn default() -> Self {
        use crate::learn::SettingKind;
        // val-unseen (what a session gets when none is chosen) first, then val-seen, train.
        let splits = crate::world::Split::ALL
            .iter()
            .rev()
            .map(|s| s.name())
            .collect();
        let learner = crate::learn::LEARNER_SETTINGS
            .iter()
            .filter(|s| s.on_form)
            .map(|s| {
                let value = s.form_value();
                FormField {
                    name: s.name,
                    label: s.label.unwrap_or(s.name),
                    help: s.describe(),
                    options: match s.kind {
                        SettingKind::Choice(list) => list.to_vec(),
                        _ => Vec::new(),
                    },
                    placeholder: match value {
                        Some(_) => String::new(),
                        None => format!("({})", s.default_text()),
                    },
                    value: value.unwrap_or_default(),
                    inputmode: match s.kind {
                        SettingKind::Number => "decimal",
                        SettingKind::Count => "numeric",
                        _ => "",
                    },
                }
            })
            .collect();
        CreateForm { splits, learner }
    }
}

impl IndexPage {
    pub(in crate::web) fn new(
        rows: Vec<Result<Row, String>>,
        default_world: String,
        message: Option<String>,
    ) -> IndexPage {
        IndexPage {
            rows,
            default_world,
            message,
            form: CreateForm::default(),
        }
    }
}

pub async fn sessions_index(State(state): State<Shared>) -> Result<Html<String>, ApiError> {
    let s = Arc::clone(&state);
    let rows = blocking(move || Ok(rows(&s))).await?;
    render(&IndexPage::new(rows, state.default_world.clone(), None))
}
