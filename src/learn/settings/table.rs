//! What a table of settings is made of, ripgrep's way (its `flags/defs.rs`: one item per
//! flag): each setting is one row carrying its name, flag, help, the form of its value, its
//! bounds and default in words, and how it is applied. [`settings_table!`] turns the rows
//! into the struct of given values, the table every front end reads, and the code that
//! sets, reads back and applies them, so a setting is added in one place. The learner's
//! table is [`super::learner`]; the session's is `session/settings.rs`.

use crate::learn::core::LearnError;

/// The form of a setting's value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// One of these words.
    Choice(&'static [&'static str]),
    /// A number (it may be negative: alpha).
    Number,
    /// A whole number.
    Count,
    /// Free text with a grammar of its own (`ema:0.9`, `predictor:0.8`, `sample:0.5`).
    Text,
}

/// One setting, as a front end shows it.
#[derive(Debug, Clone, Copy)]
pub struct Setting {
    /// Its name in the JSON API and the form (`self_label`).
    pub name: &'static str,
    /// Its command-line flag, without `--` (`self-label`).
    pub flag: &'static str,
    /// What it does.
    pub help: &'static str,
    pub kind: Kind,
    /// What `--help` calls its value (`<N>`, `<METHOD>`).
    pub value_name: &'static str,
    /// On the browser's creation form (the rest are in the JSON API and the CLI).
    pub on_form: bool,
    /// The form's label when it is not the name.
    pub label: Option<&'static str>,
    /// Where a value must lie, in words, from the bounds the checks apply (`None` where the
    /// choices or the grammar say it).
    pub bounds: Option<fn() -> String>,
    /// Its default in words, read from the defaults the engine applies.
    pub default: fn() -> String,
}

impl Setting {
    pub fn bounds_text(&self) -> Option<String> {
        self.bounds.map(|b| b())
    }

    pub fn default_text(&self) -> String {
        (self.default)()
    }

    /// What `--help` and the form's tooltip say: the help, the bounds and the default.
    pub fn describe(&self) -> String {
        match self.bounds_text() {
            Some(b) => format!("{}, {b} [default: {}]", self.help, self.default_text()),
            None => format!("{} [default: {}]", self.help, self.default_text()),
        }
    }

    /// The default a form field starts with: the number itself for a number with one.
    pub fn form_value(&self) -> Option<String> {
        match self.kind {
            Kind::Number => Some(self.default_text()),
            _ => None,
        }
    }

    /// A select's choices, the default first (a select starts on its first option).
    pub fn form_choices(&self) -> Vec<&'static str> {
        let Kind::Choice(list) = self.kind else {
            return Vec::new();
        };
        let default = self.default_text();
        let mut choices: Vec<&'static str> =
            list.iter().copied().filter(|c| *c == default).collect();
        choices.extend(list.iter().copied().filter(|c| *c != default));
        choices
    }
}

/// A value a setting holds, read from the text a flag, a form field or a JSON value gives,
/// and written back the way it reads.
pub trait SettingValue: Sized {
    /// The value of `text` (already trimmed), for a setting of form `kind`; the reason if
    /// it is not one.
    fn read(text: &str, kind: Kind) -> Result<Self, String>;
    fn write(&self) -> String;
}

/// Whether `text` names `choice`, which it does spelled with `_` for `-` too (as R2R's files
/// spell splits: `val_unseen`).
pub fn names_choice(text: &str, choice: &str) -> bool {
    text == choice || (choice.contains('-') && text == choice.replace('-', "_"))
}

/// A choice reads as the listed word it names, so it is stored and spelled back as listed.
impl SettingValue for String {
    fn read(text: &str, kind: Kind) -> Result<Self, String> {
        match kind {
            Kind::Choice(list) => list
                .iter()
                .find(|c| names_choice(text, c))
                .map(|c| c.to_string())
                .ok_or_else(|| format!("expected one of {}", list.join(", "))),
            _ => Ok(text.to_string()),
        }
    }

    fn write(&self) -> String {
        self.clone()
    }
}

/// Numbers read as Rust parses them; the parser's complaint is the reason.
macro_rules! parsed_values {
    ($($t:ty),*) => {$(
        impl SettingValue for $t {
            fn read(text: &str, _: Kind) -> Result<Self, String> {
                text.parse().map_err(|e: <$t as std::str::FromStr>::Err| e.to_string())
            }

            fn write(&self) -> String {
                self.to_string()
            }
        }
    )*};
}
parsed_values!(f32, usize, u64);

/// The setting `name` of `table`, or the error that names it unknown.
pub fn find(table: &'static [Setting], name: &str) -> Result<&'static Setting, LearnError> {
    table
        .iter()
        .find(|s| s.name == name)
        .ok_or_else(|| LearnError::UnknownSetting(name.to_string()))
}

/// Declares a table of settings from one row per setting:
///
/// ```text
/// field: Type {
///     flag: "flag-name", value: "N", kind: Kind::Count, form: true, label: None,
///     help: "What it does",
///     bounds: Some(|| "in [1, 10]".into()),   // or None
///     default: || "1".into(),
///     apply: |given, target| { ...; Ok(()) },
/// }
/// ```
///
/// It makes `pub struct $Settings` (each field `Option<Type>`: given or not), the table
/// `pub const $TABLE: &[Setting]` in the rows' order, and on the struct `set(name, text)`,
/// `get(name)`, `flags()` and `apply(target)`, which runs every row's `apply` in the
/// table's order (a row may read what earlier rows applied).
macro_rules! settings_table {
    (
        $(#[$meta:meta])*
        pub struct $Settings:ident, applied to $Target:ty;
        $(#[$tmeta:meta])*
        pub const $TABLE:ident;
        $(
            $field:ident: $ty:ty {
                flag: $flag:literal,
                value: $value_name:literal,
                kind: $kind:expr,
                form: $form:expr,
                label: $label:expr,
                help: $help:literal,
                bounds: $bounds:expr,
                default: $default:expr,
                apply: $apply:expr $(,)?
            }
        )*
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Default, PartialEq)]
        pub struct $Settings {
            $( #[doc = $help] pub $field: Option<$ty>, )*
        }

        $(#[$tmeta])*
        pub const $TABLE: &[$crate::learn::settings::Setting] = &[
            $(
                $crate::learn::settings::Setting {
                    name: stringify!($field),
                    flag: $flag,
                    help: $help,
                    kind: $kind,
                    value_name: $value_name,
                    on_form: $form,
                    label: $label,
                    bounds: $bounds,
                    default: $default,
                },
            )*
        ];

        impl $Settings {
            /// The setting `name` from its text, as a flag, a form field or a JSON value
            /// gives it. Only the text's form is checked here (a number, a listed choice);
            /// applying checks the values together.
            pub fn set(
                &mut self,
                name: &str,
                text: &str,
            ) -> Result<(), $crate::learn::LearnError> {
                use $crate::learn::settings::SettingValue;
                let text = text.trim();
                let spec = $crate::learn::settings::table::find($TABLE, name)?;
                let bad = |reason: String| $crate::learn::LearnError::BadSetting {
                    name: name.to_string(),
                    value: text.to_string(),
                    reason,
                };
                match name {
                    $( stringify!($field) => {
                        self.$field = Some(<$ty>::read(text, spec.kind).map_err(bad)?)
                    } )*
                    _ => return Err($crate::learn::LearnError::UnknownSetting(name.to_string())),
                }
                Ok(())
            }

            /// The setting `name` as text, if it was given.
            pub fn get(&self, name: &str) -> Option<String> {
                use $crate::learn::settings::SettingValue;
                match name {
                    $( stringify!($field) => self.$field.as_ref().map(SettingValue::write), )*
                    _ => None,
                }
            }

            /// The flags that give these settings (`--budget 200 --query uncertain ...`), in
            /// the table's order.
            pub fn flags(&self) -> String {
                $TABLE
                    .iter()
                    .filter_map(|s| Some(format!("--{} {}", s.flag, self.get(s.name)?)))
                    .collect::<Vec<_>>()
                    .join(" ")
            }

            /// Every row's `apply`, in the table's order.
            fn apply(&self, target: &mut $Target) -> Result<(), $crate::learn::LearnError> {
                $({
                    let apply: fn(&Self, &mut $Target) -> Result<(), $crate::learn::LearnError> =
                        $apply;
                    apply(self, target)?;
                })*
                Ok(())
            }
        }
    };
}
pub(crate) use settings_table;
