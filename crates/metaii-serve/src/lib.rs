//! # metaii-serve
//!
//! `metaii serve`: the display explored live in a browser. An HTTP API over [`metaii_api::live::Explorer`]
//! (the system, the elemental image array, the retinal image, the focus-cue figures) and the page that drives
//! it, every asset compiled into the program: no CDN, no network, no files beside it.
//!
//! - `GET /`: the page (`assets/index.html`, `assets/app.js`).
//! - `GET|POST /api/system`, `/api/render`, `/api/view`, `/api/focus-cue`: the state as URL query keys
//!   ([`metaii_api::live::KEYS`]) or, for POST, a JSON object of the same keys. Images are PNG (`/api/view` is
//!   JSON with `format=json`), numbers JSON. `/api/stats` gives the cache and the process's memory;
//!   `/api/openapi.json` describes it all (docs/serve.md).
//! - Bad input is 400 with the CLI's one-line message as `{"error": ...}`; an internal error 500; a body over
//!   the limit 413; a request over the time limit 503; a request superseded by a newer one from the same
//!   `client` (a larger `seq`) 409, before any work is done. The server stays up through all of them.
//! - At most [`Options::workers`] computations run at once (each uses the rayon pool); the rest wait, and
//!   are dropped unstarted when their client has moved on.
//!
//! ```no_run
//! let opts = metaii_serve::Options::default();
//! metaii_serve::run(&opts, |addr| println!("listening on http://{addr}")).unwrap();
//! ```

use axum::Router;
use axum::body::Body;
use axum::extract::{Request, State as Shared};
use axum::http::{HeaderValue, Method, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use metaii_api::live::{Explorer, State};
use std::collections::HashMap;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::Semaphore;

const INDEX_HTML: &str = include_str!("../assets/index.html");
const APP_JS: &str = include_str!("../assets/app.js");
const OPENAPI_JSON: &str = include_str!("../assets/openapi.json");

/// Errors of the server.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The explorer refused its system or scene.
    #[error(transparent)]
    Api(#[from] metaii_api::Error),
    /// The address could not be bound.
    #[error("--host/--port {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// Why.
        source: std::io::Error,
    },
    /// The runtime or the connection loop failed.
    #[error("server: {0}")]
    Io(#[from] std::io::Error),
}

impl Error {
    /// Whether the caller's input is at fault (exit code 2).
    pub fn is_input(&self) -> bool {
        match self {
            Error::Api(e) => e.is_input(),
            Error::Bind { .. } => true,
            Error::Io(_) => false,
        }
    }
}

/// What `metaii serve` is given.
#[derive(Clone, Debug)]
pub struct Options {
    /// System file or built-in name; `None` is `paper-real`.
    pub system: Option<String>,
    /// The scene folder (or a scene file, whose folder is served); `None` serves the built-in scenes.
    pub scenes: Option<PathBuf>,
    /// Address to bind (loopback by default).
    pub host: IpAddr,
    /// Port (0: any free port).
    pub port: u16,
    /// The cache's limit, bytes.
    pub cache_bytes: u64,
    /// The longest a request may take.
    pub timeout: Duration,
    /// The largest request body, bytes.
    pub body_limit: usize,
    /// Computations at once.
    pub workers: usize,
    /// The longest a reference image may take by its estimate, seconds.
    pub max_time: f64,
    /// The most memory a request may need by its estimate, bytes (`None`: half the machine's).
    pub max_memory: Option<u64>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            system: None,
            scenes: None,
            host: IpAddr::V4(Ipv4Addr::LOCALHOST),
            port: 8000,
            cache_bytes: 1 << 30,
            timeout: Duration::from_secs(60),
            body_limit: 64 << 10,
            workers: 2,
            max_time: metaii_api::work::DEFAULT_MAX_TIME,
            max_memory: None,
        }
    }
}

/// The server's shared state.
pub struct App {
    explorer: Explorer,
    permits: Arc<Semaphore>,
    latest: Mutex<HashMap<(String, &'static str), u64>>,
    timeout: Duration,
    body_limit: usize,
    requests: AtomicU64,
    errors: AtomicU64,
    started: Instant,
}

impl App {
    /// The server's state for `opts` (the explorer loads the system and the default scene now).
    pub fn new(opts: &Options) -> Result<Arc<App>, Error> {
        let mut explorer = Explorer::new(opts.system.as_deref(), opts.scenes.as_deref(), opts.cache_bytes)?;
        explorer.max_time = opts.max_time;
        if let Some(m) = opts.max_memory {
            explorer.max_memory = m;
        }
        Ok(Arc::new(App {
            explorer,
            permits: Arc::new(Semaphore::new(opts.workers.max(1))),
            latest: Mutex::new(HashMap::new()),
            timeout: opts.timeout,
            body_limit: opts.body_limit,
            requests: AtomicU64::new(0),
            errors: AtomicU64::new(0),
            started: Instant::now(),
        }))
    }

    fn latest(&self, key: &(String, &'static str)) -> u64 {
        self.latest.lock().unwrap_or_else(|p| p.into_inner()).get(key).copied().unwrap_or(0)
    }
}

/// The API's routes and the page.
pub fn router(app: Arc<App>) -> Router {
    Router::new()
        .route("/", get(|| async { page(INDEX_HTML, "text/html; charset=utf-8") }))
        .route("/app.js", get(|| async { page(APP_JS, "text/javascript; charset=utf-8") }))
        .route("/api/openapi.json", get(|| async { page(OPENAPI_JSON, "application/json") }))
        .route("/api/stats", get(stats))
        .route("/api/system", get(system).post(system))
        .route("/api/render", get(render).post(render))
        .route("/api/view", get(view).post(view))
        .route("/api/focus-cue", get(focus).post(focus))
        .method_not_allowed_fallback(|Shared(app): Shared<Arc<App>>, req: Request| async move {
            app.errors.fetch_add(1, Ordering::Relaxed);
            error(
                StatusCode::METHOD_NOT_ALLOWED,
                format!("{} {}: not allowed (GET, or POST for /api/system, render, view and focus-cue)", req.method(), req.uri().path()),
            )
        })
        .fallback(|Shared(app): Shared<Arc<App>>, req: Request| async move {
            app.errors.fetch_add(1, Ordering::Relaxed);
            error(StatusCode::NOT_FOUND, format!("{}: no such page or endpoint", req.uri().path()))
        })
        .with_state(app)
}

/// Serve `opts` until the process is stopped; `ready` is told the bound address first.
pub fn run(opts: &Options, ready: impl FnOnce(SocketAddr)) -> Result<(), Error> {
    let app = App::new(opts)?;
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    rt.block_on(async move {
        let addr = SocketAddr::new(opts.host, opts.port);
        let listener = tokio::net::TcpListener::bind(addr).await.map_err(|source| Error::Bind { addr, source })?;
        ready(listener.local_addr()?);
        axum::serve(listener, router(app)).await?;
        Ok(())
    })
}

fn page(body: &'static str, kind: &'static str) -> Response {
    ([(header::CONTENT_TYPE, kind), (header::CACHE_CONTROL, "no-cache")], body).into_response()
}

/// A one-line error as `{"error": message}`.
fn error(status: StatusCode, message: impl Into<String>) -> Response {
    let body = serde_json::json!({ "error": message.into() }).to_string();
    (status, [(header::CONTENT_TYPE, "application/json")], body).into_response()
}

fn json(value: &impl serde::Serialize, seconds: f64) -> Response {
    match serde_json::to_vec(value) {
        Ok(b) => with_timing((StatusCode::OK, [(header::CONTENT_TYPE, "application/json")], b).into_response(), seconds),
        Err(e) => error(StatusCode::INTERNAL_SERVER_ERROR, format!("internal error: {e}")),
    }
}

fn png(bytes: Vec<u8>, seconds: f64) -> Response {
    with_timing((StatusCode::OK, [(header::CONTENT_TYPE, "image/png")], bytes).into_response(), seconds)
}

/// `Server-Timing: compute;dur=MS` (the browser's devtools and the page read it) and no caching: a state's
/// answer is cached by the server, where its memory is counted.
fn with_timing(mut r: Response, seconds: f64) -> Response {
    if let Ok(v) = HeaderValue::from_str(&format!("compute;dur={:.2}", seconds * 1e3)) {
        r.headers_mut().insert("server-timing", v);
    }
    r.headers_mut().insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    r
}

/// The request's key-value pairs: the URL query, and for POST a JSON object's members.
async fn pairs_of(req: Request, limit: usize) -> Result<Vec<(String, String)>, Response> {
    let mut pairs: Vec<(String, String)> =
        req.uri().query().map(|q| form_urlencoded::parse(q.as_bytes()).into_owned().collect()).unwrap_or_default();
    if req.method() == Method::POST {
        let bytes = axum::body::to_bytes(req.into_body(), limit).await.map_err(|e| {
            if e.into_inner().downcast_ref::<http_body_util::LengthLimitError>().is_some() {
                error(StatusCode::PAYLOAD_TOO_LARGE, format!("body: larger than the limit of {limit} bytes"))
            } else {
                error(StatusCode::BAD_REQUEST, "body: could not be read to its end")
            }
        })?;
        if !bytes.is_empty() {
            let bad =
                || error(StatusCode::BAD_REQUEST, "body: expected a JSON object of the query keys (strings, numbers or lists of numbers)");
            let serde_json::Value::Object(map) = serde_json::from_slice(&bytes).map_err(|_| bad())? else { return Err(bad()) };
            for (k, v) in map {
                let text = match v {
                    serde_json::Value::String(s) => s,
                    serde_json::Value::Number(n) => n.to_string(),
                    serde_json::Value::Array(a) if a.iter().all(|x| x.is_number()) => {
                        a.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(",")
                    }
                    _ => return Err(bad()),
                };
                pairs.push((k, text));
            }
        }
    }
    Ok(pairs)
}

/// One endpoint's answer from the explorer.
enum Answer {
    Json(serde_json::Value),
    Png(Vec<u8>),
}

#[derive(Clone, Copy, PartialEq)]
enum Endpoint {
    System,
    Render,
    View,
    ViewJson,
    Focus,
    /// A computation that panics, for the test that a panic is a 500 and the server stays up.
    #[cfg(test)]
    Panic,
}

impl Endpoint {
    fn name(self) -> &'static str {
        match self {
            Endpoint::System => "system",
            Endpoint::Render => "render",
            Endpoint::View => "view",
            Endpoint::ViewJson => "view.json",
            Endpoint::Focus => "focus-cue",
            #[cfg(test)]
            Endpoint::Panic => "panic",
        }
    }
}

async fn system(Shared(app): Shared<Arc<App>>, req: Request) -> Response {
    endpoint(app, req, Endpoint::System).await
}
async fn render(Shared(app): Shared<Arc<App>>, req: Request) -> Response {
    endpoint(app, req, Endpoint::Render).await
}
async fn view(Shared(app): Shared<Arc<App>>, req: Request) -> Response {
    endpoint(app, req, Endpoint::View).await
}
async fn focus(Shared(app): Shared<Arc<App>>, req: Request) -> Response {
    endpoint(app, req, Endpoint::Focus).await
}

async fn stats(Shared(app): Shared<Arc<App>>) -> Response {
    let body = serde_json::json!({
        "cache": app.explorer.stats(),
        "rss_bytes": rss_bytes(),
        "requests": app.requests.load(Ordering::Relaxed),
        "errors": app.errors.load(Ordering::Relaxed), // answers >= 400 but the 409s of superseded requests
        "uptime_s": app.started.elapsed().as_secs_f64(),
        "cpu": metaii_api::timing::cpu_model(),
    });
    json(&body, 0.0)
}

/// The process's resident memory (Linux; `None` elsewhere).
fn rss_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = text.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse::<u64>().ok().map(|kb| kb * 1024)
}

async fn endpoint(app: Arc<App>, req: Request, ep: Endpoint) -> Response {
    app.requests.fetch_add(1, Ordering::Relaxed);
    let limit = app.timeout;
    let r = match tokio::time::timeout(limit, answer(app.clone(), req, ep)).await {
        Ok(r) => r,
        Err(_) => error(
            StatusCode::SERVICE_UNAVAILABLE,
            format!(
                "request: took longer than the server's limit of {} s (--timeout); its work goes on and is cached",
                limit.as_secs_f64()
            ),
        ),
    };
    if r.status().is_server_error() || (r.status().is_client_error() && r.status() != StatusCode::CONFLICT) {
        app.errors.fetch_add(1, Ordering::Relaxed);
    }
    r
}

async fn answer(app: Arc<App>, req: Request, ep: Endpoint) -> Response {
    let pairs = match pairs_of(req, app.body_limit).await {
        Ok(p) => p,
        Err(r) => return r,
    };
    let state = match State::from_pairs(&pairs) {
        Ok(s) => s,
        Err(e) => return error(StatusCode::BAD_REQUEST, e.to_string()),
    };
    let get = |k: &str| pairs.iter().find(|(x, _)| x == k).map(|(_, v)| v.clone());
    let ep = match (ep, get("format").as_deref()) {
        (Endpoint::View, Some("json")) => Endpoint::ViewJson,
        (_, None) | (Endpoint::View, Some("png")) => ep,
        (Endpoint::View, Some(f)) => return error(StatusCode::BAD_REQUEST, format!("format: expected png or json, got `{f}`")),
        (_, Some(_)) => return error(StatusCode::BAD_REQUEST, "format: only /api/view takes a format (png or json)"),
    };
    let seq = match get("seq").map(|s| s.parse::<u64>()) {
        None => 0,
        Some(Ok(n)) => n,
        Some(Err(_)) => return error(StatusCode::BAD_REQUEST, "seq: expected a whole number"),
    };
    // A client's newer request supersedes its older ones to the same endpoint: those still waiting are dropped.
    let key = get("client").map(|c| (c, ep.name()));
    if let Some(k) = &key {
        let mut latest = app.latest.lock().unwrap_or_else(|p| p.into_inner());
        let e = latest.entry(k.clone()).or_insert(0);
        *e = (*e).max(seq);
        if latest.len() > 10_000 {
            latest.clear(); // bounded: forgetting a client only means its stale requests run
        }
    }
    let superseded = {
        let (app, key) = (app.clone(), key.clone());
        move || key.as_ref().is_some_and(|k| app.latest(k) > seq)
    };
    let Ok(permit) = app.permits.clone().acquire_owned().await else {
        return error(StatusCode::INTERNAL_SERVER_ERROR, "internal error: the server is shutting down");
    };
    if superseded() {
        return error(StatusCode::CONFLICT, "superseded by a newer request from this client");
    }
    let t = Instant::now();
    let work = {
        let (app, superseded) = (app.clone(), superseded.clone());
        tokio::task::spawn_blocking(move || {
            let _permit = permit;
            let ex = &app.explorer;
            match ep {
                Endpoint::System => ex.system(&state).and_then(|r| to_json(&r)),
                Endpoint::Render => ex.eia(&state).map(|e| Answer::Png(e.png.clone())),
                Endpoint::View => ex.view(&state, &superseded).map(|v| Answer::Png(v.png.clone())),
                Endpoint::ViewJson => ex.view(&state, &superseded).and_then(|v| to_json(&v.info)),
                Endpoint::Focus => ex.focus(&state, &superseded).and_then(|r| to_json(&r)),
                #[cfg(test)]
                Endpoint::Panic => panic!("a deliberate panic"),
            }
        })
    };
    let seconds = || t.elapsed().as_secs_f64();
    match work.await {
        Ok(Ok(Answer::Json(v))) => json(&v, seconds()),
        Ok(Ok(Answer::Png(b))) => png(b, seconds()),
        Ok(Err(e)) if e.to_string() == metaii_api::live::SUPERSEDED => {
            error(StatusCode::CONFLICT, "superseded by a newer request from this client")
        }
        Ok(Err(e)) if e.is_input() => error(StatusCode::BAD_REQUEST, e.to_string()),
        Ok(Err(e)) => {
            tracing::error!("{} failed: {e}", ep.name());
            error(StatusCode::INTERNAL_SERVER_ERROR, format!("internal error: {e}"))
        }
        Err(e) => {
            tracing::error!("{} panicked: {e}", ep.name());
            error(StatusCode::INTERNAL_SERVER_ERROR, format!("internal error: {}", panic_text(e)))
        }
    }
}

fn panic_text(e: tokio::task::JoinError) -> String {
    match e.try_into_panic() {
        Ok(p) => p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned()).unwrap_or_default(),
        Err(e) => e.to_string(),
    }
}

fn to_json<T: serde::Serialize>(v: &T) -> metaii_api::Result<Answer> {
    serde_json::to_value(v).map(Answer::Json).map_err(metaii_api::failed)
}

#[cfg(test)]
mod tests;

/// The body bytes of a response (for tests and tools that drive the router in process).
pub async fn body_bytes(r: Response) -> Vec<u8> {
    axum::body::to_bytes(r.into_body(), usize::MAX).await.map(|b| b.to_vec()).unwrap_or_default()
}

/// A GET request for `uri` (for tests and tools that drive the router in process).
pub fn get_request(uri: &str) -> Request {
    Request::builder().uri(uri).body(Body::empty()).expect("a valid URI")
}
