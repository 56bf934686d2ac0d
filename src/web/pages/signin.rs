//! The sign-in page: what a browser without a working key or token gets (issue 36).

use askama::Template;

#[derive(Template)]
#[template(path = "signin.html")]
pub struct SignInPage {
    /// Why it is shown (a sign-in lapsed, a key unknown, signed out); empty: it was asked
    /// for without any.
    pub said: String,
    /// Where the browser goes once signed in: the page that was asked for.
    pub next: String,
}
