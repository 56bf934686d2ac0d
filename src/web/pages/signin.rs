//! The sign-in page: what a browser without a working key or token gets (issue 36).

use askama::Template;

#[derive(Template)]
#[template(path = "signin.html")]
pub struct SignInPage {
    /// A key or token came and failed (lapsed, revoked, wrong), rather than none.
    pub lapsed: bool,
    /// Where the form sends the key: the page that was asked for.
    pub action: String,
}
