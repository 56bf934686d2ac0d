//! The index page: the sessions, and the form that creates one.

use std::sync::Arc;

use askama::Template;
use axum::extract::{Extension, State};
use axum::response::Html;

use super::render;
use crate::web::listing::{Row, rows};
use crate::web::offers::Offers;
use crate::web::{ApiError, Caller, Shared, blocking};

#[derive(Template)]
#[template(path = "index.html")]
pub(in crate::web) struct IndexPage {
    /// A session, or why its directory could not be read.
    pub(in crate::web) rows: Vec<Result<Row, String>>,
    pub(in crate::web) default_world: String,
    /// The world and policy pickers' options.
    pub(in crate::web) offers: Offers,
    pub(in crate::web) message: Option<String>,
    pub(in crate::web) form: CreateForm,
    /// The reader may create sessions (an admin): else the form is not shown.
    pub(in crate::web) can_create: bool,
}

/// The creation form's fields, made from the engine's own tables: the session's settings
/// ([`crate::session::SESSION_SETTINGS`]) and the learner's marked for the form
/// ([`crate::learn::LEARNER_SETTINGS`]), with their choices, help and defaults, so a setting
/// added there appears here by itself.
pub(in crate::web) struct CreateForm {
    pub(in crate::web) session: Vec<FormField>,
    pub(in crate::web) learner: Vec<FormField>,
}

/// One setting on the form.
pub(in crate::web) struct FormField {
    pub(in crate::web) name: &'static str,
    pub(in crate::web) label: &'static str,
    pub(in crate::web) help: String,
    /// The choices of a select, its default first; empty for a text input.
    pub(in crate::web) options: Vec<&'static str>,
    /// The input's starting value (a number's default) ...
    pub(in crate::web) value: String,
    /// ... or, without one, what leaving it empty means.
    pub(in crate::web) placeholder: String,
    /// The keyboard a phone offers: `decimal`, `numeric`, or none for text.
    pub(in crate::web) inputmode: &'static str,
}

impl FormField {
    fn of(s: &crate::learn::Setting) -> FormField {
        use crate::learn::SettingKind;
        let value = s.form_value();
        FormField {
            name: s.name,
            label: s.label.unwrap_or(s.name),
            help: s.describe(),
            options: s.form_choices(),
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
    }
}

impl Default for CreateForm {
    fn default() -> Self {
        let fields = |table: &'static [crate::learn::Setting]| {
            table
                .iter()
                .filter(|s| s.on_form)
                .map(FormField::of)
                .collect()
        };
        CreateForm {
            session: fields(crate::session::SESSION_SETTINGS),
            learner: fields(crate::learn::LEARNER_SETTINGS),
        }
    }
}

impl IndexPage {
    /// Reads the folders the pickers list: call it off the async runtime.
    pub(in crate::web) fn new(
        state: &Shared,
        rows: Vec<Result<Row, String>>,
        message: Option<String>,
    ) -> IndexPage {
        IndexPage {
            rows,
            default_world: state.default_world.clone(),
            offers: Offers::of(
                &state.places,
                state.hub.root(),
                &crate::learn::base::cache_dir(),
                &state.default_world,
            ),
            message,
            form: CreateForm::default(),
            can_create: true,
        }
    }
}

pub async fn sessions_index(
    State(state): State<Shared>,
    Extension(caller): Extension<Caller>,
) -> Result<Html<String>, ApiError> {
    let s = Arc::clone(&state);
    let hide = caller.hides_truth(false);
    let can_create = caller.role >= crate::people::Role::Admin;
    let page = blocking(move || {
        let rows = rows(&s, hide);
        let mut page = IndexPage::new(&s, rows, None);
        page.can_create = can_create;
        Ok(page)
    })
    .await?;
    render(&page)
}
