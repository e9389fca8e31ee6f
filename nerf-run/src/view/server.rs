//! The viewer's HTTP server and routes.
//!
//! | route | answer |
//! |---|---|
//! | `GET /`, `/viewer.js`, `/viewer.css` | the page (embedded in the binary: no internet needed) |
//! | `GET /api/info` | the run, its first camera, scene box, limits, the step being shown |
//! | `GET /api/cameras` | the training cameras (pose rows and intrinsics), drawn as frusta |
//! | `GET /api/metrics` | `metrics.jsonl` as a JSON array |
//! | `GET /api/events` | server-sent events: new metrics lines, new snapshots ([`super::events`]) |
//! | `POST /api/render` | a PNG of the camera in the body ([`super::render_request`]) |
//! | `GET /api/val/<i>.png`, `/api/val/<i>/target.png` | validation frame `i` rendered, and its target |
//! | `POST /api/camera_path` | `{"name": …, "path": {…}}` saved as `RUN_DIR/camera_paths/<name>.json` |
//!
//! Anything else is 404 (405 for a known route with the wrong method). No route maps a URL to a
//! file, so nothing outside the run directory (nor inside it, beyond the above) is served.
//!
//! The threat model (docs/reliability.md): the viewer listens on 127.0.0.1, where any web page
//! the user opens can send it requests. A request whose `Host` is not the bound address or a
//! loopback name gets 403 (a DNS-rebinding page cannot read `/api/info` or renders); a `POST`
//! whose `Origin` is another site's gets 403, and one whose `Content-Type` is not JSON gets 415
//! (a JSON body makes a cross-site request preflighted, and this server grants no CORS). A
//! camera path's name is checked by the path rule of every name that becomes a file
//! (`run/slug.rs`): a name that is not a plain file name is refused, never rewritten into
//! another one. At most [`MAX_CONNECTIONS`] connections are served at once, more get 503, and one
//! that sends no request within seconds is closed with 408 (`http.rs`). Bound to
//! a non-loopback address (`--host 0.0.0.0`) the viewer answers any `Host`, and the commands
//! warn that the model is then served to the network.
//! Malformed JSON and renders past [`super::render_request::MAX_PIXELS`] get 400 with the
//! reason; bodies past their limit get 413. Renders are made one at a time (a mutex) so that
//! a burst of requests cannot take more than the CPU renders with, and each answer carries
//! `X-Step` (the weights' training step) and `X-Render-Ms`.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Instant, SystemTime};

use anyhow::{Context, Result};
use nerf_core::eval::render_batch;
use nerf_core::models::SceneModel;
use nerf_core::models::nerfw::Appearance;
use nerf_data::{Camera, camera_rays};
use serde_json::{Value, json};

use super::camera_path::CameraPath;
use super::events;
use super::http::{Listener, Method, Request, wake};
use super::model_slot::{ModelSlot, Snapshot};
use super::png::{grey_map, png_bytes};
use super::render_request::{RenderRequest, ViewKind};
use super::view_scene::ViewScene;
use crate::run::slug::checked_name;

const INDEX: &str = include_str!("assets/index.html");
const SCRIPT: &str = include_str!("assets/viewer.js");
const STYLE: &str = include_str!("assets/viewer.css");

/// The default port (nerfstudio's viewer's); when it is taken, the OS picks a free one.
pub const DEFAULT_PORT: u16 = 7007;
/// The largest render request body.
const MAX_RENDER_BODY: usize = 64 * 1024;
/// The largest camera path a page may save.
const MAX_PATH_BODY: usize = 4 * 1024 * 1024;
/// Connections served at once (each holds a thread; an event stream holds one for its life).
pub const MAX_CONNECTIONS: usize = 64;

/// Where the viewer listens.
#[derive(Debug, Clone)]
pub struct ViewerOptions {
    /// `127.0.0.1` unless the user asks for another host.
    pub host: String,
    /// `None`: [`DEFAULT_PORT`], or any free port if it is taken; `Some(0)`: any free port.
    pub port: Option<u16>,
}

impl Default for ViewerOptions {
    fn default() -> Self {
        Self { host: "127.0.0.1".into(), port: None }
    }
}

impl ViewerOptions {
    /// Whether the host is a loopback address or name (only this machine can connect).
    pub fn is_loopback(&self) -> bool {
        let h = self.host.trim_matches(['[', ']']);
        h.eq_ignore_ascii_case("localhost") || h.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback())
    }

    /// The warning a command prints before serving on a non-loopback host.
    pub fn exposure_warning(&self) -> Option<String> {
        (!self.is_loopback()).then(|| {
            format!(
                "warning: the viewer listens on {}: anyone who can reach this machine on the network can see the \
                 model and its training images, and save camera paths into the run directory",
                self.host
            )
        })
    }
}

/// Which `Host` (and `Origin`) names a request may carry.
#[derive(Debug, Clone)]
struct HostRule {
    /// Bound to an unspecified address (`0.0.0.0`, `::`): any name reaches it.
    any: bool,
    /// Lower-case host names without the port.
    names: Vec<String>,
}

impl HostRule {
    fn new(host: &str) -> Self {
        let bare = host.trim_matches(['[', ']']).to_ascii_lowercase();
        let any = bare.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_unspecified());
        let mut names: Vec<String> = ["localhost", "127.0.0.1", "::1"].map(String::from).to_vec();
        names.push(bare);
        Self { any, names }
    }

    /// Whether an authority `host[:port]` (a `Host` header, or an `Origin` without its scheme)
    /// names this server.
    fn allows(&self, authority: &str) -> bool {
        if self.any {
            return true;
        }
        let a = authority.trim().to_ascii_lowercase();
        let host = match a.strip_prefix('[') {
            Some(rest) => rest.split(']').next().unwrap_or(""),
            None => a
                .rsplit_once(':')
                .map_or(a.as_str(), |(h, port)| if port.chars().all(|c| c.is_ascii_digit()) { h } else { a.as_str() }),
        };
        self.names.iter().any(|n| n == host)
    }
}

/// Reloads the weights from a checkpoint: the step and the model (for `nerf-cli view`).
pub type Reloader = Box<dyn Fn() -> Result<(usize, SceneModel)> + Send + Sync>;

/// Where the weights come from.
pub enum WeightSource {
    /// A training loop hands snapshots over ([`ModelSlot::offer`]).
    Live,
    /// The run's checkpoint, read again when `checkpoint.json` changes: `read_at` is its
    /// modification time when the weights already in the slot (if any) were read.
    Checkpoint { reload: Reloader, read_at: Option<SystemTime> },
}

struct State {
    scene: ViewScene,
    slot: Arc<ModelSlot>,
    source: WeightSource,
    /// `checkpoint.json`'s modification time when the weights were last read.
    loaded: Mutex<Option<SystemTime>>,
    render_lock: Mutex<()>,
    stop: Arc<AtomicBool>,
    renders: AtomicUsize,
    hosts: HostRule,
}

/// A running viewer.
pub struct Viewer {
    url: String,
    slot: Arc<ModelSlot>,
    stop: Arc<AtomicBool>,
    /// Where the accept loop listens (to wake it when stopping).
    addr: std::net::SocketAddr,
    accept: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for Viewer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Viewer").field("url", &self.url).finish_non_exhaustive()
    }
}

fn bind(options: &ViewerOptions) -> Result<Listener> {
    let host = options.host.trim_matches(['[', ']']);
    let try_bind = |port: u16| Listener::bind(host, port).map_err(|e| anyhow::anyhow!("{e}"));
    match options.port {
        Some(port) => try_bind(port).with_context(|| format!("the viewer cannot listen on {host}:{port}")),
        None => try_bind(DEFAULT_PORT)
            .or_else(|_| try_bind(0))
            .with_context(|| format!("the viewer cannot listen on {host}")),
    }
}

impl Viewer {
    /// Starts serving `scene` on its own threads; `slot` holds (or will hold) the weights.
    pub fn start(
        scene: ViewScene,
        slot: Arc<ModelSlot>,
        source: WeightSource,
        options: &ViewerOptions,
    ) -> Result<Self> {
        let listener = bind(options)?;
        let addr = listener.local_addr().context("the viewer's socket has no address")?;
        let port = addr.port();
        let bare = options.host.trim_matches(['[', ']']);
        let host = if bare.contains(':') { format!("[{bare}]") } else { bare.to_owned() };
        let url = format!("http://{host}:{port}/");
        let stop = Arc::new(AtomicBool::new(false));
        let read_at = match &source {
            WeightSource::Checkpoint { read_at, .. } => *read_at,
            WeightSource::Live => None,
        };
        let state = Arc::new(State {
            scene,
            slot: slot.clone(),
            source,
            loaded: Mutex::new(read_at),
            render_lock: Mutex::new(()),
            stop: stop.clone(),
            renders: AtomicUsize::new(0),
            hosts: HostRule::new(&options.host),
        });
        let accept = {
            let stop = stop.clone();
            let handler: Arc<dyn Fn(Request) + Send + Sync> = Arc::new(move |request| handle(&state, request));
            std::thread::Builder::new()
                .name("viewer".into())
                .spawn(move || listener.serve(MAX_CONNECTIONS, stop, handler))
                .context("cannot start the viewer's thread")?
        };
        Ok(Self { url, slot, stop, addr, accept: Some(accept) })
    }

    /// The page's address.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// The weights the viewer renders.
    pub fn slot(&self) -> &Arc<ModelSlot> {
        &self.slot
    }

    /// Serves until the process is stopped (Ctrl-C).
    pub fn wait(mut self) {
        if let Some(t) = self.accept.take() {
            let _ = t.join();
        }
    }

    /// Stops serving: open event streams end within a poll.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::Release);
        if self.accept.is_some() {
            wake(self.addr);
        }
        if let Some(t) = self.accept.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Viewer {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// An answer: status, content type, body.
struct Answer {
    status: u16,
    content_type: &'static str,
    body: Vec<u8>,
    headers: Vec<(&'static str, String)>,
}

impl Answer {
    fn bytes(content_type: &'static str, body: Vec<u8>) -> Self {
        Self { status: 200, content_type, body, headers: Vec::new() }
    }

    fn json(value: &Value) -> Self {
        Self::bytes("application/json", value.to_string().into_bytes())
    }

    fn error(status: u16, message: impl Into<String>) -> Self {
        Self { status, ..Self::json(&json!({ "error": message.into() })) }
    }
}

fn send(request: Request, answer: Answer) {
    let mut headers = vec![("Content-Type", answer.content_type.to_owned()), ("Cache-Control", "no-store".into())];
    headers.extend(answer.headers);
    request.respond(answer.status, &headers, &answer.body);
}

/// The body, unless it is longer than `limit` bytes (then `Err` with a 413 answer).
fn body(request: &mut Request, limit: usize) -> Result<Vec<u8>, Answer> {
    request.body(limit).map_err(|(status, message)| Answer::error(status, message))
}

const ROUTES: [&str; 8] =
    ["/", "/index.html", "/viewer.js", "/viewer.css", "/api/info", "/api/cameras", "/api/metrics", "/api/events"];

/// The refusal of a request from where the viewer does not answer (see the module doc).
fn refusal(hosts: &HostRule, request: &Request) -> Option<Answer> {
    if let Some(host) = request.header("Host")
        && !hosts.allows(host)
    {
        return Some(Answer::error(403, format!("the viewer does not answer for host {host:?}")));
    }
    if *request.method() == Method::Post {
        if let Some(origin) = request.header("Origin") {
            let authority = origin.strip_prefix("http://").or_else(|| origin.strip_prefix("https://"));
            if !authority.is_some_and(|a| hosts.allows(a)) {
                return Some(Answer::error(403, format!("requests from {origin} are not answered")));
            }
        }
        if !request
            .header("Content-Type")
            .is_some_and(|t| t.trim().to_ascii_lowercase().starts_with("application/json"))
        {
            return Some(Answer::error(415, "the body must be sent as Content-Type: application/json"));
        }
    }
    None
}

fn handle(state: &Arc<State>, mut request: Request) {
    if let Some(answer) = refusal(&state.hosts, &request) {
        send(request, answer);
        return;
    }
    let url = request.url().to_owned();
    let path = url.split_once('?').map_or(url.as_str(), |(p, _)| p);
    let method = request.method().clone();
    let answer = match (&method, path) {
        (Method::Get, "/" | "/index.html") => Answer::bytes("text/html; charset=utf-8", INDEX.into()),
        (Method::Get, "/viewer.js") => Answer::bytes("text/javascript; charset=utf-8", SCRIPT.into()),
        (Method::Get, "/viewer.css") => Answer::bytes("text/css; charset=utf-8", STYLE.into()),
        (Method::Get, "/api/info") => Answer::json(&state.info()),
        (Method::Get, "/api/cameras") => Answer::json(&state.scene.cameras_json()),
        (Method::Get, "/api/metrics") => Answer::json(&state.metrics()),
        (Method::Get, "/api/events") => {
            let metrics = state.scene.run_dir.join("metrics.jsonl");
            events::stream(request.into_writer(), &metrics, &state.slot, &state.stop);
            return;
        }
        (Method::Post, "/api/render") => match body(&mut request, MAX_RENDER_BODY) {
            Ok(b) => match RenderRequest::parse(&b) {
                Ok(r) => state.render(&r.camera(), r.view),
                Err(e) => Answer::error(400, e),
            },
            Err(a) => a,
        },
        (Method::Post, "/api/camera_path") => match body(&mut request, MAX_PATH_BODY) {
            Ok(b) => state.save_camera_path(&b),
            Err(a) => a,
        },
        (Method::Get, p) if p.starts_with("/api/val/") => state.val(&p["/api/val/".len()..]),
        (_, p) if ROUTES.contains(&p) || p == "/api/render" || p == "/api/camera_path" => {
            Answer::error(405, format!("{method} is not allowed on {p}"))
        }
        _ => Answer::error(404, "not found"),
    };
    send(request, answer);
}

impl State {
    fn info(&self) -> Value {
        let mut info = self.scene.info();
        info["live"] = json!(matches!(self.source, WeightSource::Live));
        info["step"] = json!(self.slot.latest().map(|s| s.step));
        info["renders"] = json!(self.renders.load(Ordering::Relaxed));
        info
    }

    fn metrics(&self) -> Value {
        let mut offset = 0;
        let lines = events::new_lines(&self.scene.run_dir.join("metrics.jsonl"), &mut offset);
        Value::Array(lines.iter().filter_map(|l| serde_json::from_str(l).ok()).collect())
    }

    /// The weights to render: a live snapshot (asking the trainer for a fresher one), or the
    /// checkpoint, read again if it changed.
    fn weights(&self) -> Result<Arc<Snapshot>, Answer> {
        match &self.source {
            WeightSource::Live => self.slot.want_fresh(),
            WeightSource::Checkpoint { reload, .. } => {
                let file = self.scene.run_dir.join("checkpoint.json");
                let modified = std::fs::metadata(&file).and_then(|m| m.modified()).ok();
                let mut loaded = self.loaded.lock().unwrap_or_else(|p| p.into_inner());
                if self.slot.latest().is_none() || (modified.is_some() && modified != *loaded) {
                    match reload() {
                        Ok((step, model)) => {
                            self.slot.set(step, model);
                            *loaded = modified;
                        }
                        // A checkpoint being replaced: keep rendering the weights we have.
                        Err(e) if self.slot.latest().is_none() => {
                            return Err(Answer::error(503, format!("cannot read the checkpoint: {e:#}")));
                        }
                        Err(_) => {}
                    }
                }
            }
        }
        self.slot.latest().ok_or_else(|| Answer::error(503, "no weights yet: training has not finished a step"))
    }

    fn render(&self, camera: &Camera, view: ViewKind) -> Answer {
        let snapshot = match self.weights() {
            Ok(s) => s,
            Err(a) => return a,
        };
        let _one_at_a_time = self.render_lock.lock().unwrap_or_else(|p| p.into_inner());
        let started = Instant::now();
        let s = &self.scene;
        let (near, far) = s.sampling_range(camera.centre());
        let rays = camera_rays(camera, near, far, s.ndc.as_ref(), s.background);
        let r =
            render_batch(&snapshot.model, &rays, camera.width, camera.height, s.chunk, &s.device, &Appearance::Mean);
        let (w, h) = (camera.width, camera.height);
        let image = match view {
            ViewKind::Rgb => r.rgb,
            ViewKind::Depth => grey_map(&r.depth, near, far, w, h, true),
            ViewKind::Opacity => grey_map(&r.opacity, 0.0, 1.0, w, h, false),
        };
        self.renders.fetch_add(1, Ordering::Relaxed);
        let ms = started.elapsed().as_secs_f64() * 1e3;
        match png_bytes(&image) {
            Ok(png) => Answer {
                headers: vec![("X-Step", snapshot.step.to_string()), ("X-Render-Ms", format!("{ms:.1}"))],
                ..Answer::bytes("image/png", png)
            },
            Err(e) => Answer::error(500, e),
        }
    }

    /// `<i>.png` (a render of validation frame `i`) or `<i>/target.png` (its image).
    fn val(&self, rest: &str) -> Answer {
        let (index, target) = match (rest.strip_suffix("/target.png"), rest.strip_suffix(".png")) {
            (Some(i), _) => (i, true),
            (None, Some(i)) => (i, false),
            _ => return Answer::error(404, "not found"),
        };
        let Some(frame) = index.parse::<usize>().ok().and_then(|i| self.scene.val.get(i)) else {
            return Answer::error(
                404,
                format!("no validation frame {index:?} (the viewer keeps {})", self.scene.val.len()),
            );
        };
        if target {
            return match png_bytes(&frame.image) {
                Ok(png) => Answer::bytes("image/png", png),
                Err(e) => Answer::error(500, e),
            };
        }
        self.render(&frame.camera, ViewKind::Rgb)
    }

    fn save_camera_path(&self, body: &[u8]) -> Answer {
        let request: Value = match serde_json::from_slice(body) {
            Ok(v) => v,
            Err(e) => return Answer::error(400, format!("malformed JSON: {e}")),
        };
        // The one rule of names that become files: refused, never rewritten into another name.
        let Some(name) = request["name"].as_str() else {
            return Answer::error(400, "the camera path has no name");
        };
        let slug = match checked_name("camera path name", name) {
            Ok(n) => n.to_owned(),
            Err(e) => return Answer::error(400, format!("{e:#}")),
        };
        let path = &request["path"];
        let text = path.to_string();
        if let Err(e) = CameraPath::parse(text.as_bytes(), "the page's camera path") {
            return Answer::error(400, e);
        }
        let dir: PathBuf = self.scene.run_dir.join("camera_paths");
        let file = dir.join(format!("{slug}.json"));
        let pretty = serde_json::to_string_pretty(path).unwrap_or(text);
        let written = std::fs::create_dir_all(&dir)
            .map_err(anyhow::Error::from)
            .and_then(|()| nerf_data::atomic_write(&file, pretty.as_bytes()).map_err(anyhow::Error::from));
        match written {
            Ok(()) => Answer::json(&json!({ "file": file.display().to_string() })),
            Err(e) => Answer::error(500, format!("cannot write {}: {e:#}", file.display())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_bound_address_and_loopback_names_are_answered() {
        let local = HostRule::new("127.0.0.1");
        for ok in ["127.0.0.1:7007", "localhost", "LOCALHOST:80", "[::1]:7007", "127.0.0.1"] {
            assert!(local.allows(ok), "{ok}");
        }
        for bad in ["evil.example", "evil.example:7007", "127.0.0.1.evil.example", "10.0.0.5:7007", ""] {
            assert!(!local.allows(bad), "{bad}");
        }
        let lan = HostRule::new("192.168.1.20");
        assert!(lan.allows("192.168.1.20:7007") && lan.allows("localhost") && !lan.allows("evil.example"));
        assert!(HostRule::new("0.0.0.0").allows("any.name:7007"), "bound to every address: any name");
    }

    #[test]
    fn a_host_beyond_this_machine_is_warned_about() {
        let at = |host: &str| ViewerOptions { host: host.into(), port: None };
        for local in ["127.0.0.1", "localhost", "::1", "[::1]", "127.0.0.2"] {
            assert!(at(local).exposure_warning().is_none(), "{local}");
        }
        for open in ["0.0.0.0", "::", "192.168.1.20"] {
            let w = at(open).exposure_warning().expect(open);
            assert!(w.contains(open) && w.contains("network"), "{w}");
        }
    }
}
