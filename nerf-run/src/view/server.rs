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
//! Malformed JSON and renders past [`super::render_request::MAX_PIXELS`] get 400 with the
//! reason; bodies past their limit get 413. Renders are made one at a time (a mutex) so that
//! a burst of requests cannot take more than the CPU renders with, and each answer carries
//! `X-Step` (the weights' training step) and `X-Render-Ms`.

use std::io::Read;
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
use tiny_http::{Header, Method, Request, Response, Server};

use super::camera_path::CameraPath;
use super::events;
use super::model_slot::{ModelSlot, Snapshot};
use super::png::{grey_map, png_bytes};
use super::render_request::{RenderRequest, ViewKind};
use super::view_scene::ViewScene;

const INDEX: &str = include_str!("assets/index.html");
const SCRIPT: &str = include_str!("assets/viewer.js");
const STYLE: &str = include_str!("assets/viewer.css");

/// The default port (nerfstudio's viewer's); when it is taken, the OS picks a free one.
pub const DEFAULT_PORT: u16 = 7007;
/// The largest render request body.
const MAX_RENDER_BODY: usize = 64 * 1024;
/// The largest camera path a page may save.
const MAX_PATH_BODY: usize = 4 * 1024 * 1024;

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
}

/// A running viewer.
pub struct Viewer {
    url: String,
    slot: Arc<ModelSlot>,
    stop: Arc<AtomicBool>,
    server: Arc<Server>,
    accept: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for Viewer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Viewer").field("url", &self.url).finish_non_exhaustive()
    }
}

fn bind(options: &ViewerOptions) -> Result<Server> {
    let host = options.host.as_str();
    let try_bind = |port: u16| Server::http((host, port)).map_err(|e| anyhow::anyhow!("{e}"));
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
        let server = Arc::new(bind(options)?);
        let port = server.server_addr().to_ip().map(|a| a.port()).context("the viewer's socket has no port")?;
        let host = if options.host.contains(':') { format!("[{}]", options.host) } else { options.host.clone() };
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
        });
        let accept = {
            let server = server.clone();
            std::thread::Builder::new()
                .name("viewer".into())
                .spawn(move || {
                    for request in server.incoming_requests() {
                        if state.stop.load(Ordering::Acquire) {
                            break;
                        }
                        let state = state.clone();
                        let _ = std::thread::Builder::new()
                            .name("viewer-request".into())
                            .spawn(move || handle(&state, request));
                    }
                })
                .context("cannot start the viewer's thread")?
        };
        Ok(Self { url, slot, stop, server, accept: Some(accept) })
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
        self.server.unblock();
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
    let mut response = Response::from_data(answer.body).with_status_code(answer.status);
    let mut headers = vec![("Content-Type", answer.content_type.to_owned()), ("Cache-Control", "no-store".into())];
    headers.extend(answer.headers);
    for (name, value) in headers {
        if let Ok(h) = Header::from_bytes(name.as_bytes(), value.as_bytes()) {
            response.add_header(h);
        }
    }
    let _ = request.respond(response);
}

/// The body, unless it is longer than `limit` bytes (then `Err` with a 413 answer).
fn body(request: &mut Request, limit: usize) -> Result<Vec<u8>, Answer> {
    let mut body = Vec::new();
    if request.as_reader().take(limit as u64 + 1).read_to_end(&mut body).is_err() {
        return Err(Answer::error(400, "cannot read the request body"));
    }
    if body.len() > limit {
        return Err(Answer::error(413, format!("the body is over the limit of {limit} bytes")));
    }
    Ok(body)
}

const ROUTES: [&str; 8] =
    ["/", "/index.html", "/viewer.js", "/viewer.css", "/api/info", "/api/cameras", "/api/metrics", "/api/events"];

fn handle(state: &Arc<State>, mut request: Request) {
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
        let name = request["name"].as_str().unwrap_or("camera_path");
        let slug: String = name
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' })
            .take(64)
            .collect();
        let slug = if slug.trim_matches('_').is_empty() { "camera_path".to_owned() } else { slug };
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
