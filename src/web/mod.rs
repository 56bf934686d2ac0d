//! The browser annotator: sessions served over HTTP (axum), pages rendered from askama
//! templates in `templates/`, CSS and JS from `static/` (embedded, so the server works from
//! any directory and offline), and a JSON API beside the pages.
//!
//! Every request needs the server's token (an admin's) or a person's key (`feedtta user add`,
//! [`crate::people`]): `Authorization: Bearer KEY` (API clients), a cookie (browsers;
//! `feedtta_token` or `feedtta_key`, HttpOnly, SameSite=Strict, lasting
//! [`SIGN_IN_SECONDS`], set when a page is opened with `?token=` or `?key=`, the sign-in
//! link), or that query itself on a page. Comparison is constant-time. A browser without a
//! working one gets a sign-in page. What each role may do is in [`caller`]; a handler asks
//! the request's [`Caller`]. Responses carry a strict Content-Security-Policy (no inline
//! script, nothing from another origin).
//!
//! Handlers never block the runtime: a session lives on its learner thread ([`hub`]) and a
//! handler only sends it a command and awaits the answer; opening, creating and rendering
//! run on blocking tasks.

mod api;
pub mod caller;
mod error;
mod form;
mod history;
pub mod hub;
pub mod listen;
mod listing;
mod offers;
mod pages;
pub mod places;
mod rewind;
mod svg;

use std::path::PathBuf;
use std::sync::Arc;

use axum::Router;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, Uri, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Redirect, Response};
use axum::routing::{get, post};

use crate::session::Worker;
pub use caller::Caller;
pub use error::{ApiError, DISK_FULL, SERVER_FAULT};
pub use hub::{Hub, HubError, ObserverFactory};

/// Largest request body accepted (a feedback is ~200 bytes; a creation form under 1 KB).
pub const MAX_BODY: usize = 16 * 1024;

const COOKIE: &str = "feedtta_token";

/// The cookie a person's key is kept in after their sign-in link is opened.
const KEY_COOKIE: &str = "feedtta_key";

/// Resolves the policy a new session starts from: the world's base policy when the request
/// names none. Given by the binary (which may train it once); blocking. The flag is set
/// once the request's client has gone, so a training nobody waits for any more can stop.
pub type PolicyResolver = dyn Fn(&str, Option<&str>, &Arc<std::sync::atomic::AtomicBool>) -> Result<PathBuf, Unresolved>
    + Send
    + Sync;

/// Why no policy was found for a new session.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Unresolved {
    /// The request cannot be met as asked (400): no cached policy and no training here.
    #[error("{0}")]
    Refused(String),
    /// Not now (503): the training queue is full, or it was stopped.
    #[error("{0}")]
    Busy(String),
}

impl From<crate::learn::base::TrainingRefused> for Unresolved {
    fn from(r: crate::learn::base::TrainingRefused) -> Unresolved {
        Unresolved::Busy(r.to_string())
    }
}

/// Sets its flag when dropped: with the request's future (the client left) or after it.
pub(crate) struct GoneOnDrop(pub(crate) Arc<std::sync::atomic::AtomicBool>);

impl Drop for GoneOnDrop {
    fn drop(&mut self) {
        self.0.store(true, std::sync::atomic::Ordering::SeqCst);
    }
}

/// How a server bounds what requests may make it do.
#[derive(Debug, Clone)]
pub struct ServeOptions {
    /// Where real-scan data (and further policies) may be read from.
    pub data_dir: Option<PathBuf>,
    /// Whether a request may start training a world's base policy (else only cached ones).
    pub allow_training: bool,
    /// Close a session after this long without a request (its lock is released; the next
    /// request opens it again). `None`: never.
    pub idle_close: Option<std::time::Duration>,
    /// Connections held at once, how many of them may be unproven, and their deadlines.
    pub limits: listen::Limits,
    /// Live-refresh streams open at once; more are answered 503.
    pub max_streams: usize,
    /// Sessions open at once (each holds 2 files); opening or creating one more is
    /// answered 503 "too many open sessions".
    pub max_open_sessions: usize,
    /// Sessions created per minute; more are answered 429.
    pub creates_per_minute: usize,
    /// Changes that re-make a session's later answers (relabel, retract, reapply) per
    /// session per minute; more are answered 429. Each re-executes every answer after the
    /// one it changes.
    pub relabels_per_minute: usize,
}

impl Default for ServeOptions {
    fn default() -> Self {
        ServeOptions {
            data_dir: None,
            allow_training: true,
            idle_close: Some(std::time::Duration::from_secs(600)),
            limits: listen::Limits {
                max_connections: 512,
                max_unproven: listen::Limits::unproven_for(512),
                head_timeout: std::time::Duration::from_secs(10),
                idle_timeout: std::time::Duration::from_secs(60),
            },
            max_streams: 128,
            max_open_sessions: 256,
            creates_per_minute: 60,
            relabels_per_minute: 30,
        }
    }
}

pub struct AppState {
    pub hub: Hub,
    token: String,
    /// The people's keys, beside the sessions.
    keys: caller::Keys,
    pub resolver: Box<PolicyResolver>,
    /// Where requests may make the server read from.
    pub places: places::Places,
    pub options: ServeOptions,
    /// World offered by default in the creation form.
    pub default_world: String,
    /// Set when the server shuts down, so event streams end and connections drain.
    stopping: tokio::sync::watch::Sender<bool>,
    /// Live-refresh streams open now.
    streams: std::sync::atomic::AtomicUsize,
    /// When the sessions of the last minute were created (for `creates_per_minute`).
    creations: std::sync::Mutex<std::collections::VecDeque<std::time::Instant>>,
    /// Per session, when its answers were last re-made (for `relabels_per_minute`).
    remakes: std::sync::Mutex<
        std::collections::HashMap<String, std::collections::VecDeque<std::time::Instant>>,
    >,
    /// Per session, the sequence numbers of the last episodes whose goal a page of this
    /// server showed ([`AppState::revealed`]).
    reveals: std::sync::Mutex<std::collections::HashMap<String, std::collections::VecDeque<u64>>>,
}

/// Episodes per session whose reveal is remembered: more than tabs a person keeps open.
const REVEALS_KEPT: usize = 32;

/// One live-refresh stream counted against [`ServeOptions::max_streams`] while it lives.
pub(crate) struct StreamGuard(Shared);

impl StreamGuard {
    pub(crate) fn take(state: &Shared) -> Option<StreamGuard> {
        use std::sync::atomic::Ordering;
        let max = state.options.max_streams;
        state
            .streams
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| {
                (n < max).then_some(n + 1)
            })
            .ok()
            .map(|_| StreamGuard(Arc::clone(state)))
    }
}

impl Drop for StreamGuard {
    fn drop(&mut self) {
        self.0
            .streams
            .fetch_sub(1, std::sync::atomic::Ordering::SeqCst);
    }
}

impl AppState {
    /// `observer` is asked for an observer of each session the server opens (see
    /// [`ObserverFactory`]).
    pub fn new(
        root: PathBuf,
        token: String,
        default_world: String,
        resolver: Box<PolicyResolver>,
        observer: Option<Box<ObserverFactory>>,
    ) -> Arc<AppState> {
        AppState::with_options(
            root,
            token,
            default_world,
            resolver,
            observer,
            ServeOptions::default(),
        )
    }

    pub fn with_options(
        root: PathBuf,
        token: String,
        default_world: String,
        resolver: Box<PolicyResolver>,
        observer: Option<Box<ObserverFactory>>,
        options: ServeOptions,
    ) -> Arc<AppState> {
        let places = places::Places::new(
            &root,
            &crate::learn::base::cache_dir(),
            options.data_dir.as_deref(),
        );
        Arc::new(AppState {
            keys: caller::Keys::new(&root),
            hub: Hub::new(root, observer, options.max_open_sessions),
            token,
            resolver,
            places,
            options,
            default_world,
            stopping: tokio::sync::watch::channel(false).0,
            streams: std::sync::atomic::AtomicUsize::new(0),
            creations: std::sync::Mutex::new(std::collections::VecDeque::new()),
            reveals: std::sync::Mutex::new(std::collections::HashMap::new()),
            remakes: std::sync::Mutex::new(std::collections::HashMap::new()),
        })
    }

    /// A page showed the goal of session `name`'s episode answered as event `seq`: the
    /// answer records it whatever its client says (issue 36).
    pub(crate) fn revealed(&self, name: &str, seq: u64) {
        let mut r = self.reveals.lock().unwrap_or_else(|p| p.into_inner());
        let seqs = r.entry(name.to_string()).or_default();
        if !seqs.contains(&seq) {
            if seqs.len() == REVEALS_KEPT {
                seqs.pop_front();
            }
            seqs.push_back(seq);
        }
    }

    pub(crate) fn was_revealed(&self, name: &str, seq: u64) -> bool {
        let r = self.reveals.lock().unwrap_or_else(|p| p.into_inner());
        r.get(name).is_some_and(|s| s.contains(&seq))
    }

    /// Counts one session creation against `creates_per_minute`, or says how many seconds
    /// until one is allowed again.
    pub(crate) fn take_creation(&self) -> Result<(), u64> {
        let mut q = self.creations.lock().unwrap_or_else(|p| p.into_inner());
        take_one(&mut q, self.options.creates_per_minute)
    }

    /// Counts one change that re-makes session `name`'s answers against
    /// `relabels_per_minute`, or says how many seconds until one is allowed again.
    pub(crate) fn take_remake(&self, name: &str) -> Result<(), u64> {
        let mut m = self.remakes.lock().unwrap_or_else(|p| p.into_inner());
        // Sessions nobody changed in the last minute are forgotten, so the map stays small.
        let minute = std::time::Duration::from_secs(60);
        m.retain(|_, q| q.back().is_some_and(|t| t.elapsed() < minute));
        take_one(
            m.entry(name.to_string()).or_default(),
            self.options.relabels_per_minute,
        )
    }

    /// Ends every event stream (call on shutdown, before waiting for connections to close).
    pub fn stop(&self) {
        self.stopping.send_replace(true);
    }

    pub fn stopping(&self) -> tokio::sync::watch::Receiver<bool> {
        self.stopping.subscribe()
    }
}

pub type Shared = Arc<AppState>;

/// One more in a sliding minute holding at most `per_minute` (`q`: when each was taken), or
/// the seconds until there is room.
fn take_one(
    q: &mut std::collections::VecDeque<std::time::Instant>,
    per_minute: usize,
) -> Result<(), u64> {
    let now = std::time::Instant::now();
    let minute = std::time::Duration::from_secs(60);
    while q.front().is_some_and(|t| now.duration_since(*t) >= minute) {
        q.pop_front();
    }
    if q.len() >= per_minute.max(1) {
        let wait = q
            .front()
            .map_or(minute, |t| minute - now.duration_since(*t));
        return Err(wait.as_secs().max(1));
    }
    q.push_back(now);
    Ok(())
}

pub use crate::people::token_eq;

/// The value of `name=` in the query, if any.
fn query_value(uri: &Uri, name: &str) -> Option<String> {
    uri.query()?
        .split('&')
        .find_map(|kv| kv.strip_prefix(name)?.strip_prefix('='))
        .map(|t| t.to_string())
}

fn bearer_token(headers: &HeaderMap) -> Option<String> {
    headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(|v| v.trim().to_string())
}

/// The values of the cookie `name` (a browser may send one per path).
fn cookie_values(headers: &HeaderMap, name: &str) -> Vec<String> {
    let mut out = Vec::new();
    for c in headers.get_all(header::COOKIE) {
        if let Ok(c) = c.to_str() {
            for part in c.split(';') {
                if let Some(v) = part
                    .trim()
                    .strip_prefix(name)
                    .and_then(|v| v.strip_prefix('='))
                {
                    out.push(v.to_string());
                }
            }
        }
    }
    out
}

/// A path on this server for a redirect: the request's path with any run of leading `/`
/// or `\\` made one `/`, so `//evil.example/` cannot become a redirect to another host.
fn local_path(path: &str) -> String {
    format!("/{}", path.trim_start_matches(['/', '\\']))
}

/// Whether a state-changing request carrying only the cookie comes from a page of this
/// server (as Jupyter checks): `Sec-Fetch-Site: same-origin`, else an `Origin` whose host
/// and port are the request's `Host`. A browser sends at least one of them with every
/// cross-site POST; SameSite alone does not help, since other ports of the host are
/// same-site.
fn same_origin(headers: &HeaderMap) -> bool {
    let header = |name| {
        headers
            .get(name)
            .and_then(|v: &HeaderValue| v.to_str().ok())
    };
    if let Some(site) = header("sec-fetch-site") {
        return site == "same-origin" || site == "none";
    }
    match (header("origin"), header("host")) {
        (Some(origin), Some(host)) => origin
            .split_once("://")
            .is_some_and(|(_, rest)| rest.trim_end_matches('/') == host),
        _ => false,
    }
}

fn forbidden(why: &str) -> Response {
    (StatusCode::FORBIDDEN, format!("403: {why}\n")).into_response()
}

/// How long a sign-in lasts in a browser: the cookie's `Max-Age`. A working day, so a
/// shared machine left signed in does not stay so, and a person signs in once a day from
/// their link.
pub const SIGN_IN_SECONDS: u64 = 12 * 3600;

/// Whose credential this is: the server's token, or a person's key.
fn caller_of(state: &AppState, credential: &str) -> Option<Caller> {
    if token_eq(credential, &state.token) {
        return Some(Caller::token());
    }
    state.keys.find(credential)
}

async fn auth(State(state): State<Shared>, mut request: Request, next: Next) -> Response {
    let peer = request
        .extensions()
        .get::<axum::extract::ConnectInfo<listen::Peer>>()
        .map(|c| c.0.clone());
    let caller = match check_credentials(&state, &request) {
        Ok(c) => c,
        Err(response) => {
            let mut response = *response;
            if response.status() == StatusCode::UNAUTHORIZED {
                // A client without a credential gets one answer per connection: it cannot
                // hold a connection open by asking again.
                response
                    .headers_mut()
                    .insert(header::CONNECTION, HeaderValue::from_static("close"));
            }
            return response;
        }
    };
    // Proven from the first authorised request head on, not from its response: a request
    // in flight (a relabel, a training create) is never evicted for strangers.
    if let Some(p) = peer {
        p.prove();
    }
    request.extensions_mut().insert(caller);
    next.run(request).await
}

/// The caller a request's credential names, or the response that refuses it (or, for a
/// sign-in link, sets the cookie and sends the browser on).
fn check_credentials(state: &Shared, request: &Request) -> Result<Caller, Box<Response>> {
    let reading = matches!(
        *request.method(),
        axum::http::Method::GET | axum::http::Method::HEAD
    );
    let headers = request.headers();
    if let Some(t) = bearer_token(headers) {
        return caller_of(state, &t).ok_or_else(|| Box::new(unauthorised(request, None)));
    }
    // A sign-in link (`?token=`, `?key=`) signs in whoever is signed in already, so a
    // shared browser can change person; it only opens pages, since on anything else a link
    // could change state.
    if reading {
        for field in ["token", "key"] {
            if let Some(t) = query_value(request.uri(), field) {
                return Err(Box::new(match caller_of(state, &t) {
                    Some(caller) => signed_in(request, &caller, &t),
                    None => unauthorised(request, Some(WRONG_KEY)),
                }));
            }
        }
    }
    let cookies: Vec<String> = [COOKIE, KEY_COOKIE]
        .iter()
        .flat_map(|name| cookie_values(headers, name))
        .collect();
    if let Some(caller) = cookies.iter().find_map(|c| caller_of(state, c)) {
        // A cookie goes with every request the browser makes, a forged one from another
        // site included: state changes need proof that the page is ours.
        if !reading && !same_origin(headers) {
            return Err(Box::new(forbidden(
                "cross-site request refused (Origin / Sec-Fetch-Site)",
            )));
        }
        return Ok(caller);
    }
    let said = (!cookies.is_empty()).then_some(LAPSED);
    Err(Box::new(unauthorised(request, said)))
}

/// What the sign-in page says when a cookie came and no longer works.
const LAPSED: &str = "Your sign-in has lapsed, or its key was revoked.";

/// ... and when the key given is none the server knows.
const WRONG_KEY: &str = "That key is not one this server knows: mistyped, or revoked.";

/// The key in what a person pasted into the sign-in page: the key itself, or their whole
/// sign-in link, with the spaces a terminal's copy brings.
fn pasted_key(text: &str) -> &str {
    let text = text.trim();
    match text
        .rsplit_once("key=")
        .or_else(|| text.rsplit_once("token="))
    {
        Some((_, k)) => k.split('&').next().unwrap_or(k).trim(),
        None => text,
    }
}

#[derive(Debug, serde::Deserialize)]
pub struct SignInForm {
    key: String,
    /// The page to go on to.
    #[serde(default)]
    next: Option<String>,
}

/// The sign-in page's form: the key in the body (out of the address bar and history), a
/// cookie set and the browser sent on, or the page again saying why not.
async fn signin_create(
    State(state): State<Shared>,
    headers: HeaderMap,
    axum::extract::Form(f): axum::extract::Form<SignInForm>,
) -> Response {
    if !same_origin(&headers) {
        return forbidden("cross-site request refused (Origin / Sec-Fetch-Site)");
    }
    let next = local_path(f.next.as_deref().unwrap_or("/"));
    // As pasted (a token may hold `key=`), else the key found in it.
    let found = [f.key.trim(), pasted_key(&f.key)]
        .into_iter()
        .find_map(|k| caller_of(&state, k).map(|c| (c, k)));
    match found {
        Some((caller, key)) => with_cookie(Redirect::to(&next).into_response(), &caller, key),
        None => {
            // As any refused credential: one answer per connection.
            let mut r = sign_in_page(&next, Some(WRONG_KEY));
            r.headers_mut()
                .insert(header::CONNECTION, HeaderValue::from_static("close"));
            r
        }
    }
}

/// Forgets the browser's sign-in (both cookies) and shows the sign-in page.
async fn signout_show() -> Response {
    let mut r = sign_in_page("/", Some("Signed out."));
    for c in [COOKIE, KEY_COOKIE] {
        let gone = format!("{c}=; HttpOnly; SameSite=Strict; Path=/; Max-Age=0");
        if let Ok(v) = HeaderValue::from_str(&gone) {
            r.headers_mut().append(header::SET_COOKIE, v);
        }
    }
    r
}

/// A sign-in link opened: the credential goes into a cookie with an expiry, and the browser
/// is sent to the same address without it (out of the address bar and history).
fn signed_in(request: &Request, caller: &Caller, credential: &str) -> Response {
    let rest: Vec<&str> = request
        .uri()
        .query()
        .unwrap_or("")
        .split('&')
        .filter(|kv| !kv.is_empty() && !kv.starts_with("token=") && !kv.starts_with("key="))
        .collect();
    let path = local_path(request.uri().path());
    let path = match rest.is_empty() {
        true => path,
        false => format!("{path}?{}", rest.join("&")),
    };
    with_cookie(Redirect::to(&path).into_response(), caller, credential)
}

/// `response` setting the cookie of `caller`'s credential (the token's, or a person's key's)
/// and clearing the other's, so one browser is one person.
fn with_cookie(mut response: Response, caller: &Caller, credential: &str) -> Response {
    let (set, clear) = match caller.name {
        None => (COOKIE, KEY_COOKIE),
        Some(_) => (KEY_COOKIE, COOKIE),
    };
    for cookie in [
        format!("{set}={credential}; HttpOnly; SameSite=Strict; Path=/; Max-Age={SIGN_IN_SECONDS}"),
        format!("{clear}=; HttpOnly; SameSite=Strict; Path=/; Max-Age=0"),
    ] {
        if let Ok(v) = HeaderValue::from_str(&cookie) {
            response.headers_mut().append(header::SET_COOKIE, v);
        }
    }
    response
}

/// The sign-in page (401), saying `said` above the form, which goes on to `next`.
fn sign_in_page(next: &str, said: Option<&str>) -> Response {
    let page = pages::SignInPage {
        said: said.unwrap_or_default().to_string(),
        next: local_path(next),
    };
    match askama::Template::render(&page) {
        Ok(html) => (
            StatusCode::UNAUTHORIZED,
            [(header::WWW_AUTHENTICATE, "Bearer")],
            axum::response::Html(html),
        )
            .into_response(),
        Err(e) => ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e).into_response(),
    }
}

/// 401: a browser asking for a page gets the sign-in page (saying `said`: its sign-in
/// lapsed, or the key given is unknown); anything else the API's JSON error.
fn unauthorised(request: &Request, said: Option<&str>) -> Response {
    let wants_page = request
        .headers()
        .get(header::ACCEPT)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|a| a.contains("text/html"));
    if wants_page && matches!(*request.method(), axum::http::Method::GET) {
        let next = match request.uri().query() {
            Some(q) if !q.contains("key=") && !q.contains("token=") => {
                format!("{}?{q}", request.uri().path())
            }
            _ => request.uri().path().to_string(),
        };
        return sign_in_page(&next, said);
    }
    let mut r = ApiError::new(
        StatusCode::UNAUTHORIZED,
        "missing, wrong or revoked key or token (open your sign-in link, or send Authorization: Bearer KEY)",
    )
    .into_response();
    r.headers_mut()
        .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
    r
}

async fn security_headers(request: Request, next: Next) -> Response {
    let mut response = next.run(request).await;
    let h = response.headers_mut();
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(
            "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; \
             connect-src 'self'; form-action 'self'; base-uri 'none'; frame-ancestors 'none'",
        ),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    h.entry(header::CACHE_CONTROL)
        .or_insert(HeaderValue::from_static("no-store"));
    response
}

/// Runs blocking work (opening a session, rendering a picture) off the runtime.
pub async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, ApiError> + Send + 'static,
) -> Result<T, ApiError> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e))?
}

/// The session `name`, opened if needed.
/// The session `name`, opened if needed. An open session is found without leaving the
/// runtime; only opening one (which may re-execute its log) goes to a blocking task.
pub async fn live(state: &Shared, name: &str) -> Result<Arc<Worker>, ApiError> {
    if let Some(w) = state.hub.get_open(name) {
        return Ok(w);
    }
    let (state, name) = (Arc::clone(state), name.to_string());
    blocking(move || state.hub.get(&name).map_err(ApiError::from)).await
}

async fn static_show(uri: Uri) -> Response {
    // Only these files, compiled in: nothing else on disk is reachable.
    let (body, kind) = match uri.path() {
        "/static/app.js" => (include_str!("../../static/app.js"), "text/javascript"),
        "/static/app.css" => (include_str!("../../static/app.css"), "text/css"),
        _ => return (StatusCode::NOT_FOUND, "not found\n").into_response(),
    };
    (
        [
            (header::CONTENT_TYPE, kind),
            (header::CACHE_CONTROL, "max-age=300"),
        ],
        body,
    )
        .into_response()
}

/// A rate as the pages print it (`62.5 %`, `–` when there is none yet).
pub(super) fn pct(x: Option<f64>) -> String {
    crate::session::percent(x, "–", " %")
}

/// A ground-truth figure, or when it shows while it is withheld (a page and the listing);
/// to an annotator (`never`), that it is not shown to them.
pub(super) fn truth_text(hidden: bool, never: bool, v: Option<f64>) -> String {
    match (never, hidden) {
        (true, _) => NOT_FOR_ANNOTATORS.to_string(),
        (false, true) => "at the end".to_string(),
        (false, false) => pct(v),
    }
}

/// Where a ground-truth figure would be, for an annotator.
pub(super) const NOT_FOR_ANNOTATORS: &str = "not shown to annotators";

/// Serves [`router`] on `listener` under `state`'s connection limits (see [`listen`]) until
/// `shutdown` resolves; then event streams end and connections in flight finish. The binary
/// and the load tests both serve through this.
pub async fn serve(
    listener: tokio::net::TcpListener,
    state: Shared,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let listener = listen::CappedListener::new(listener, state.options.limits);
    let app = router(Arc::clone(&state)).into_make_service_with_connect_info::<listen::Peer>();
    axum::serve(listener, app)
        .with_graceful_shutdown(async move {
            shutdown.await;
            state.stop();
        })
        .await
}

/// The whole application.
pub fn router(state: Shared) -> Router {
    Router::new()
        .route("/", get(pages::sessions_index))
        .route("/sessions", post(form::sessions_create_form))
        .route("/s/{name}", get(pages::session_show))
        .route("/s/{name}/summary", get(pages::summary_show))
        .route("/s/{name}/history", get(history::history_show))
        .route("/s/{name}/pano/{seq}/{step}", get(pages::panorama_show))
        .route("/s/{name}/events", get(pages::events_stream))
        .route("/static/{file}", get(static_show))
        .route(
            "/api/sessions",
            get(api::api_sessions_list).post(api::api_sessions_create),
        )
        .route("/api/sessions/{name}", get(api::api_session_show))
        .route(
            "/api/sessions/{name}/feedback",
            post(api::api_feedback_create),
        )
        .route("/api/sessions/{name}/skip", post(api::api_skip_create))
        .route("/api/sessions/{name}/undo", post(api::api_undo_create))
        .route(
            "/api/sessions/{name}/relabel",
            post(api::api_relabel_create),
        )
        .route(
            "/api/sessions/{name}/revert",
            post(rewind::api_revert_create),
        )
        .route(
            "/api/sessions/{name}/branch",
            post(rewind::api_branch_create),
        )
        .route("/s/{name}/revert", post(rewind::revert_form))
        .route("/s/{name}/branch", post(rewind::branch_form))
        .route(
            "/api/sessions/{name}/resume",
            post(rewind::api_resume_create),
        )
        .route(
            "/api/sessions/{name}/retract",
            post(rewind::api_retract_create),
        )
        .route(
            "/api/sessions/{name}/reapply",
            post(rewind::api_reapply_create),
        )
        .route("/s/{name}/retract", post(rewind::retract_form))
        .route("/s/{name}/resume", post(rewind::resume_form))
        .route("/api/sessions/{name}/metrics", get(api::api_metrics_show))
        .route("/api/sessions/{name}/curves", get(api::api_curves_show))
        .route("/api/sessions/{name}/export", get(api::api_export_show))
        .layer(middleware::from_fn_with_state(Arc::clone(&state), auth))
        // Signing in and out needs no credential (it is how one gets or drops one).
        .route("/signin", post(signin_create))
        .route("/signout", get(signout_show))
        .layer(DefaultBodyLimit::max(MAX_BODY))
        .layer(middleware::from_fn(security_headers))
        .with_state(state)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::Refusal;

    #[test]
    fn token_comparison() {
        assert!(token_eq("abc", "abc"));
        assert!(!token_eq("abc", "abd"));
        assert!(!token_eq("abc", "abcd"));
        assert!(!token_eq("", "a"));
    }

    #[test]
    fn tokens_are_read_from_bearer_and_cookie() {
        let mut h = HeaderMap::new();
        h.insert(header::AUTHORIZATION, HeaderValue::from_static("Bearer t1"));
        h.insert(
            header::COOKIE,
            HeaderValue::from_static("a=b; feedtta_token=t2"),
        );
        assert_eq!(bearer_token(&h).as_deref(), Some("t1"));
        assert_eq!(cookie_values(&h, COOKIE), ["t2"]);
        assert!(cookie_values(&h, KEY_COOKIE).is_empty());
        let uri: Uri = "/s/x?step=2&token=t3&key=k4&keys=no".parse().unwrap();
        assert_eq!(query_value(&uri, "token").as_deref(), Some("t3"));
        assert_eq!(query_value(&uri, "key").as_deref(), Some("k4"));
    }

    /// Issue 36, item 4: relabels per session are bounded as creations are.
    #[test]
    fn a_sliding_minute_holds_at_most_its_count() {
        let mut q = std::collections::VecDeque::new();
        for _ in 0..3 {
            assert!(take_one(&mut q, 3).is_ok());
        }
        let wait = take_one(&mut q, 3).unwrap_err();
        assert!((1..=60).contains(&wait), "{wait}");
        assert_eq!(q.len(), 3, "a refusal takes no place");
    }

    #[test]
    fn a_pasted_key_is_found_in_a_link_or_among_spaces() {
        assert_eq!(pasted_key("  ab12  "), "ab12");
        assert_eq!(pasted_key("http://h:1/?key=ab12 "), "ab12");
        assert_eq!(pasted_key("http://h:1/s/x?step=2&key=ab12&x=1"), "ab12");
        assert_eq!(pasted_key("http://h:1/?token=tok"), "tok");
    }

    /// Issue 14, item 7.
    #[test]
    fn redirects_stay_on_this_server() {
        assert_eq!(local_path("//evil.example/"), "/evil.example/");
        assert_eq!(local_path("/\\\\evil.example"), "/evil.example");
        assert_eq!(local_path("/s/a"), "/s/a");
    }

    /// Issue 14, item 4: a full disk is a 507 that says so, other faults a generic 500.
    #[test]
    fn a_full_disk_is_a_507() {
        use crate::session::SessionError;
        let io = |code| SessionError::Io {
            path: "/srv/sessions/a/policy.safetensors".into(),
            source: std::io::Error::from_raw_os_error(code),
        };
        let full = ApiError::from(HubError::Session(io(28)));
        assert_eq!(full.status, StatusCode::INSUFFICIENT_STORAGE);
        assert_eq!(full.body["error"], DISK_FULL);
        let other = ApiError::from(HubError::Session(io(5)));
        assert_eq!(other.status, StatusCode::INTERNAL_SERVER_ERROR);
        assert_eq!(
            other.body["error"], SERVER_FAULT,
            "no path goes to the client"
        );
    }

    /// Issue 34: a learner that failed and was reopened is a 500 the page recognises (it
    /// reloads and keeps the message on screen); the panic stays on the console.
    #[test]
    fn a_recovered_learner_is_a_500_that_says_so() {
        let said = "Learner error: the session was reopened from its log.";
        let panic = "panicked at /srv/secret/file.rs:1:1: boom".to_string();
        let e = ApiError::from(Refusal::Recovered {
            said: said.into(),
            panic,
        });
        assert_eq!(e.status, StatusCode::INTERNAL_SERVER_ERROR);
        assert_eq!(e.body["error"], format!("{said} {SERVER_FAULT}"));
        assert_eq!(e.body["recovered"], true);
    }

    /// Issue 14, item 6.
    #[test]
    fn same_origin_needs_fetch_metadata_or_a_matching_origin() {
        let h = |pairs: &[(&'static str, &'static str)]| {
            let mut h = HeaderMap::new();
            for (k, v) in pairs {
                h.insert(*k, HeaderValue::from_static(v));
            }
            h
        };
        assert!(same_origin(&h(&[("sec-fetch-site", "same-origin")])));
        assert!(!same_origin(&h(&[("sec-fetch-site", "same-site")])));
        assert!(!same_origin(&h(&[("sec-fetch-site", "cross-site")])));
        assert!(same_origin(&h(&[
            ("origin", "http://127.0.0.1:8080"),
            ("host", "127.0.0.1:8080")
        ])));
        assert!(!same_origin(&h(&[
            ("origin", "http://127.0.0.1:9999"),
            ("host", "127.0.0.1:8080")
        ])));
        assert!(!same_origin(&h(&[("host", "127.0.0.1:8080")])));
    }
}
