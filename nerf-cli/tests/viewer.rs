//! The viewer end to end: `nerf-cli view` against a tiny trained run (routes, refusals, the
//! camera a page asks for rendered exactly as `render` renders a training camera, camera paths
//! saved and rendered), `fit --view` training bit for bit as a fit without it, and the page in
//! a real browser (headless Chromium over the DevTools protocol: it renders, a drag orbits the
//! camera, the depth view differs from RGB, the training cameras are drawn).

mod common;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use common::browser::{Browser, http, http_with};
use common::{assert_one_line_error, cli, ok, s};
use serde_json::{Value, json};

fn scratch(name: &str) -> PathBuf {
    common::scratch("viewer", name)
}

/// The quickstart, tiny: 40 steps on 24² views, checkpoints and validation every 20.
const TINY: &[&str] = &[
    "--set",
    "train.steps=40",
    "--set",
    "data.image_size=24",
    "--set",
    "data.views=12",
    "--set",
    "data.val_views=2",
    "--set",
    "train.checkpoint_every=20",
    "--set",
    "eval.every=20",
    "--set",
    "train.log_every=5",
];

fn tiny_run() -> &'static Path {
    static RUN: OnceLock<PathBuf> = OnceLock::new();
    RUN.get_or_init(|| {
        let run = scratch("shared").join("run");
        let cfg = common::configs().join("quickstart.toml");
        let mut args = vec!["fit", "--config", s(&cfg), "--out", s(&run), "--quiet"];
        args.extend(TINY);
        ok(&cli(&args));
        run
    })
}

/// A `nerf-cli view` process serving `run` on a free port; killed when dropped.
struct Served {
    child: Child,
    url: String,
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn serve(run: &Path) -> Served {
    let mut child = Command::new(env!("CARGO_BIN_EXE_nerf-cli"))
        .args(["view", "--run", s(run), "--port", "0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("nerf-cli view starts");
    let mut line = String::new();
    BufReader::new(child.stdout.take().expect("stdout")).read_line(&mut line).expect("the view line");
    let start = line.find("http://").unwrap_or_else(|| panic!("no URL in {line:?}"));
    let url = line[start..].split_whitespace().next().expect("url").trim_end_matches('/').to_owned();
    assert!(url.starts_with("http://127.0.0.1:"), "the default host is this machine only: {url}");
    Served { child, url }
}

fn render_body(eye: [f32; 3], target: [f32; 3], up: Value, fov: f64, w: usize, h: usize, view: &str) -> Vec<u8> {
    json!({ "eye": eye, "target": target, "up": up, "fov_y": fov, "width": w, "height": h, "view": view })
        .to_string()
        .into_bytes()
}

fn decode(png: &[u8]) -> image::RgbImage {
    image::load_from_memory(png).expect("a PNG").to_rgb8()
}

fn first_camera(info: &Value) -> ([f32; 3], [f32; 3], Value, f64) {
    let c = &info["camera"];
    let v = |k: &str| -> [f32; 3] { serde_json::from_value(c[k].clone()).expect("vector") };
    (v("eye"), v("target"), c["up"].clone(), c["fov_y"].as_f64().expect("fov"))
}

#[test]
fn the_server_renders_the_camera_a_page_asks_for_and_refuses_bad_requests() {
    let run = tiny_run();
    let served = serve(run);
    let base = served.url.as_str();
    let get = |path: &str| http(base, "GET", path, b"");
    let post = |path: &str, body: &[u8]| http(base, "POST", path, body);

    let page = get("/");
    assert_eq!(page.status, 200);
    assert!(page.text().contains("/viewer.js"), "{}", page.text());
    let script = get("/viewer.js");
    assert_eq!((script.status, script.header("Content-Type")), (200, Some("text/javascript; charset=utf-8")));
    let info: Value = serde_json::from_slice(&get("/api/info").body).expect("info JSON");
    assert_eq!((info["live"].clone(), info["model"].clone()), (json!(false), json!("nerf")));
    assert_eq!((info["image"]["width"].clone(), info["val_frames"].as_array().map(Vec::len)), (json!(24), Some(2)));
    let cameras: Value = serde_json::from_slice(&get("/api/cameras").body).expect("cameras JSON");
    assert_eq!(cameras.as_array().map(Vec::len), Some(12));
    let metrics: Value = serde_json::from_slice(&get("/api/metrics").body).expect("metrics JSON");
    assert_eq!(metrics.as_array().and_then(|m| m.last()).map(|l| l["step"].clone()), Some(json!(40)));

    // Oracle: the page's first camera is the first training camera, so the viewer's render of
    // it is `nerf-cli render --path split:train`'s first frame (same rays up to the rounding of
    // a pose rebuilt from eye, target and up).
    let (eye, target, _, fov) = first_camera(&info);
    // The first training camera's own up vector (the page's is the mean over the cameras).
    let up = json!([cameras[0]["c2w"][0][1], cameras[0]["c2w"][1][1], cameras[0]["c2w"][2][1]]);
    let rgb = post("/api/render", &render_body(eye, target, up.clone(), fov, 24, 24, "rgb"));
    assert_eq!((rgb.status, rgb.header("Content-Type"), rgb.header("X-Step")), (200, Some("image/png"), Some("40")));
    let frames = scratch("frames");
    ok(&cli(&["render", "--run", s(run), "--path", "split:train", "--out", s(&frames), "--frames", "2"]));
    assert!(frames.join("rgb_001.png").is_file() && !frames.join("rgb_002.png").exists(), "--frames 2 on a split");
    let (ours, theirs) = (decode(&rgb.body), image::open(frames.join("rgb_000.png")).expect("rgb_000").to_rgb8());
    assert_eq!(ours.dimensions(), (24, 24));
    let worst = ours.as_raw().iter().zip(theirs.as_raw()).map(|(a, b)| a.abs_diff(*b)).max();
    assert!(worst <= Some(1), "the viewer's render differs from render's by {worst:?}/255");

    let depth = post("/api/render", &render_body(eye, target, up.clone(), fov, 24, 24, "depth"));
    let opacity = post("/api/render", &render_body(eye, target, up.clone(), fov, 24, 24, "opacity"));
    assert_eq!((depth.status, opacity.status), (200, 200));
    assert!(decode(&depth.body) != ours && decode(&opacity.body) != decode(&depth.body));
    let small = post("/api/render", &render_body(eye, target, up.clone(), fov, 20, 12, "rgb"));
    assert_eq!(decode(&small.body).dimensions(), (20, 12));

    let refused = [
        (post("/api/render", b"{\"eye\": [0, 0"), 400, "malformed camera JSON"),
        (
            post("/api/render", &render_body(eye, target, up.clone(), fov, 100_000, 24, "rgb")),
            400,
            "past the viewer's limit",
        ),
        (post("/api/render", &render_body(eye, eye, up.clone(), fov, 24, 24, "rgb")), 400, "same point"),
        (post("/api/render", &vec![b' '; 70 * 1024]), 413, "over the limit"),
        (get("/api/val/7.png"), 404, "no validation frame"),
        (http(base, "DELETE", "/api/info", b""), 405, "not allowed"),
        (get("/api/render"), 405, "not allowed"),
    ];
    for (answer, status, needle) in refused {
        assert_eq!(answer.status, status, "{}", answer.text());
        assert!(answer.text().contains(needle), "{needle}: {}", answer.text());
    }
    // No URL reaches a file, in the run directory or outside it.
    for path in [
        "/config.toml",
        "/../config.toml",
        "/%2e%2e/config.toml",
        "/viewer.js/../config.toml",
        "/api/val/../../config.toml",
        "/api/val/0/../../../config.toml",
        "//etc/passwd",
        "/metrics.jsonl",
        "/checkpoint.json",
    ] {
        let a = get(path);
        assert_eq!(a.status, 404, "{path}: {}", a.text());
        assert!(!a.text().contains("[train]") && !a.text().contains("root:"), "{path} leaked a file");
    }
    let val = get("/api/val/1.png");
    let target_png = get("/api/val/1/target.png");
    assert_eq!((val.status, target_png.status), (200, 200));
    assert_eq!(decode(&val.body).dimensions(), decode(&target_png.body).dimensions());

    // The event stream replays the metrics and says which step is shown.
    let events = read_events(base, Duration::from_secs(20));
    assert!(
        events.contains("event: metrics\ndata: {") && events.contains("event: snapshot\ndata: {\"step\": 40}"),
        "{events}"
    );

    // A camera path saved by the page is a file `render --path` renders.
    let cam = |z: f32| json!({ "camera_to_world": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, z, 0, 0, 0, 1], "fov": 50 });
    let path = json!({ "camera_type": "perspective", "render_width": 16, "render_height": 12, "fps": 10,
                       "camera_path": [cam(3.0), cam(2.5), cam(2.0)] });
    let saved = post("/api/camera_path", json!({ "name": "dolly-in", "path": path }).to_string().as_bytes());
    assert_eq!(saved.status, 200, "{}", saved.text());
    let file = run.join("camera_paths/dolly-in.json");
    // A name that is not a plain file name is refused, never rewritten into another file's.
    for name in [json!("dolly in/../x"), json!(".."), json!("ü名前"), json!("")] {
        let refused = post("/api/camera_path", json!({ "name": name, "path": path }).to_string().as_bytes());
        assert_eq!(refused.status, 400, "{name}: {}", refused.text());
        assert!(refused.text().contains("cannot name a file"), "{}", refused.text());
    }
    let unnamed = post("/api/camera_path", json!({ "path": path }).to_string().as_bytes());
    assert_eq!((unnamed.status, unnamed.text().contains("has no name")), (400, true), "{}", unnamed.text());
    let saved_paths = std::fs::read_dir(run.join("camera_paths")).expect("camera_paths").count();
    assert_eq!(saved_paths, 1, "only dolly-in.json was written");
    // Another site's page: a foreign Host (DNS rebinding) is refused for reads too; a POST
    // from a foreign Origin, or without a JSON content type (no preflight), is refused.
    let body = json!({ "name": "evil", "path": path }).to_string();
    let rebound = http_with(base, "GET", "/api/info", b"", &[("Host", "evil.example:7007")]);
    assert_eq!(rebound.status, 403, "{}", rebound.text());
    let json_type = ("Content-Type", "application/json");
    let foreign =
        http_with(base, "POST", "/api/camera_path", body.as_bytes(), &[json_type, ("Origin", "http://evil.example")]);
    assert_eq!(foreign.status, 403, "{}", foreign.text());
    let plain = http_with(base, "POST", "/api/camera_path", body.as_bytes(), &[("Content-Type", "text/plain")]);
    assert_eq!(plain.status, 415, "{}", plain.text());
    let own = format!("http://{}", base.trim_start_matches("http://"));
    let same = http_with(base, "GET", "/api/info", b"", &[("Host", "localhost"), ("Origin", own.as_str())]);
    assert_eq!(same.status, 200, "localhost is this machine");
    assert!(!run.join("camera_paths/evil.json").exists(), "nothing was written for another site");
    assert_eq!(serde_json::from_slice::<Value>(&saved.body).expect("json")["file"], json!(file.display().to_string()));
    let mut bad = path.clone();
    bad["camera_path"][1]["fov"] = json!(0);
    let refused = post("/api/camera_path", json!({ "name": "bad", "path": bad }).to_string().as_bytes());
    assert_eq!(refused.status, 400);
    assert!(refused.text().contains("camera_path[1]: fov = 0"), "{}", refused.text());
    let out = scratch("path");
    let said = ok(&cli(&["render", "--run", s(run), "--path", s(&file), "--out", s(&out)]));
    assert!(said.contains("render: 3 cameras"), "{said}");
    for i in 0..3 {
        assert_eq!(image::open(out.join(format!("rgb_{i:03}.png"))).expect("frame").to_rgb8().dimensions(), (16, 12));
    }
    assert!(out.join("video.gif").is_file());
    let broken = scratch("broken").join("path.json");
    std::fs::write(&broken, "{\"render_width\": 16}").expect("write");
    assert_one_line_error(&cli(&["render", "--run", s(run), "--path", s(&broken)]), "path.json: not a camera path");
}

/// The event stream's text for up to `limit` (until a snapshot event has come).
fn read_events(base: &str, limit: Duration) -> String {
    let host = base.trim_start_matches("http://");
    let mut stream = TcpStream::connect(host).expect("connect");
    stream.set_read_timeout(Some(Duration::from_millis(500))).expect("timeout");
    write!(stream, "GET /api/events HTTP/1.1\r\nHost: {host}\r\n\r\n").expect("request");
    let (mut text, start) = (String::new(), Instant::now());
    let mut buf = [0u8; 4096];
    while start.elapsed() < limit && !text.contains("event: snapshot") {
        if let Ok(n) = stream.read(&mut buf) {
            text.push_str(&String::from_utf8_lossy(&buf[..n]));
        }
    }
    text
}

/// The weights of a finished run, with each parameter's `param_id` (a random id a process
/// gives each parameter, the record's only bytes that are not the weights) zeroed, and its
/// logged losses and PSNRs (timings left out).
fn trained_state(run: &Path) -> (Vec<u8>, usize, Vec<String>) {
    let info: Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("checkpoint.json")).expect("info")).expect("json");
    let mut weights = std::fs::read(run.join(info["weights"].as_str().expect("file name"))).expect("weights");
    let key = b"param_id";
    let mut ids = 0;
    let mut i = 0;
    while i + key.len() + 9 <= weights.len() {
        if &weights[i..i + key.len()] == key {
            // CBOR: 0x1b, then the id as 8 bytes.
            assert_eq!(weights[i + key.len()], 0x1b, "a param_id is a 64-bit CBOR integer");
            weights[i + key.len() + 1..i + key.len() + 9].fill(0);
            ids += 1;
        }
        i += 1;
    }
    let losses = std::fs::read_to_string(run.join("metrics.jsonl"))
        .expect("metrics")
        .lines()
        .map(|l| {
            let v: Value = serde_json::from_str(l).expect("line");
            format!("{} {} {} {}", v["step"], v["loss"], v["psnr"], v["val_psnr"])
        })
        .collect();
    (weights, ids, losses)
}

#[test]
fn a_fit_with_the_viewer_attached_trains_bit_for_bit_as_one_without() {
    let dir = scratch("bit-identical");
    let cfg = common::configs().join("quickstart.toml");
    let (plain, viewed) = (dir.join("plain"), dir.join("viewed"));
    let mut args = vec!["fit", "--config", s(&cfg), "--quiet", "--set", "backend=\"ndarray\""];
    args.extend(TINY);
    args.extend(["--set", "train.steps=16", "--set", "train.batch_size=256", "--set", "eval.every=8"]);
    ok(&cli(&[&args[..], &["--out", s(&plain)]].concat()));

    let mut child = Command::new(env!("CARGO_BIN_EXE_nerf-cli"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([&args[..], &["--out", s(&viewed), "--view", "--view-port", "0", "--view-exit"]].concat())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("fit --view starts");
    let mut stderr = BufReader::new(child.stderr.take().expect("stderr"));
    let mut line = String::new();
    while !line.contains("viewer: http://") {
        line.clear();
        assert!(stderr.read_line(&mut line).expect("stderr") > 0, "fit --view printed no viewer line");
    }
    let base = line[line.find("http://").expect("url")..]
        .split_whitespace()
        .next()
        .expect("url")
        .trim_end_matches('/')
        .to_owned();
    let info: Value = serde_json::from_slice(&http(&base, "GET", "/api/info", b"").body).expect("info");
    assert_eq!(info["live"], json!(true));
    let (eye, target, up, fov) = first_camera(&info);
    // Renders as fast as the server answers, until training ends and the viewer stops.
    let mut steps = Vec::new();
    while child.try_wait().expect("wait").is_none() {
        let Ok(mut stream) = TcpStream::connect(base.trim_start_matches("http://")) else { break };
        let body = render_body(eye, target, up.clone(), fov, 16, 16, "rgb");
        let head = format!(
            "POST /api/render HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\n\
             Connection: close\r\nContent-Length: {}\r\n\r\n",
            body.len()
        );
        let mut answer = Vec::new();
        if stream.write_all(head.as_bytes()).and_then(|()| stream.write_all(&body)).is_err()
            || stream.read_to_end(&mut answer).is_err()
        {
            break;
        }
        let text = String::from_utf8_lossy(&answer);
        if let Some(step) = text.lines().find_map(|l| l.strip_prefix("X-Step: ")) {
            steps.push(step.trim().parse::<usize>().expect("step"));
        }
    }
    let mut rest = String::new();
    let _ = stderr.read_to_string(&mut rest);
    assert!(child.wait().expect("exit").success(), "fit --view failed: {rest}");
    steps.dedup();
    assert!(
        steps.len() >= 2 && steps.iter().all(|s| (1..=16).contains(s)),
        "renders during training came from steps {steps:?}"
    );
    let (a, b) = (trained_state(&plain), trained_state(&viewed));
    assert_eq!(a.2, b.2, "losses differ");
    assert!(a.1 >= 10 && a.1 == b.1, "{} and {} parameters", a.1, b.1);
    assert!(a.0 == b.0, "the weights differ with a viewer attached");
}

/// Pixels the overlay (the frusta) has drawn on.
const DRAWN_PIXELS: &str = "(() => { const c = document.getElementById('overlay'); \
    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; \
    let n = 0; for (let i = 3; i < d.length; i += 4) n += d[i] > 0; return n; })()";

#[test]
#[cfg_attr(nerf_no_browser, ignore = "no headless Chromium (apt-get install chromium-headless-shell)")]
fn the_page_in_a_real_browser_renders_orbits_and_shows_depth() {
    // NERF_VIEWER_RUN shows another run (for the docs' screenshot) instead of the tiny one.
    let other = std::env::var_os("NERF_VIEWER_RUN").map(PathBuf::from);
    let served = serve(other.as_deref().unwrap_or_else(|| tiny_run()));
    let mut browser = Browser::open(&format!("{}/", served.url), 1200, 860);
    let long = Duration::from_secs(180);
    let full = "viewer.state.shownLevel === 'full'";
    browser.wait_for(&format!("window.viewer && viewer.state.framesShown > 0 && {full}"), long, "a first full frame");
    let first = browser.eval("viewer.state.hash");
    let shown = browser.eval("viewer.state.framesShown").as_u64().expect("count");

    // Drag across the view with real mouse events: the camera orbits, a low-resolution frame
    // comes first, then the full one, and the image changes.
    let r = browser.eval(
        "(() => { const r = document.getElementById('view').getBoundingClientRect(); \
         return [r.x + r.width / 2, r.y + r.height / 2]; })()",
    );
    let (x, y) = (r[0].as_f64().expect("x"), r[1].as_f64().expect("y"));
    let low_before = browser.eval("viewer.state.lowFrames").as_u64().expect("count");
    browser.mouse("mouseMoved", x, y, 0);
    browser.mouse("mousePressed", x, y, 1);
    for i in 1..=10 {
        browser.mouse("mouseMoved", x + 15.0 * f64::from(i), y + 4.0 * f64::from(i), 1);
    }
    browser.mouse("mouseReleased", x + 150.0, y + 40.0, 0);
    browser.wait_for(
        &format!("viewer.state.framesShown > {shown} && {full} && !viewer.state.dirty"),
        long,
        "a frame after the drag",
    );
    let orbited = browser.eval("viewer.state.hash");
    assert_ne!(orbited, first, "the image did not change after a drag");
    assert!(
        browser.eval("viewer.state.lowFrames").as_u64().expect("count") > low_before,
        "no low-resolution frame while moving"
    );

    // The moving frame is a quarter of the full one at most, and shrinks to what renders in
    // 100 ms on a slow model: at 4 pixels/ms and a 4:3 aspect, √(4 · 100 · 4/3) = 23 px on
    // the long side. The tiny model renders near the quarter's speed here (1.9 pixels/ms for
    // 16 px), so on a loaded machine the live frame may be a few pixels short of the quarter:
    // the live side is bounded, the rule itself checked exactly on set speeds below.
    let quarter = browser.eval("Math.max(8, Math.round(viewer.state.maxSide / 4))").as_u64().expect("quarter");
    let low = browser.eval("viewer.state.lowSide").as_u64().expect("the moving frame's side");
    assert!((quarter.min(8)..=quarter).contains(&low), "the moving frame's side {low}, a quarter {quarter}");
    let slow = browser.eval(
        "(() => { const s = viewer.state, was = [s.pixelsPerMs, s.maxSide]; s.maxSide = 256; s.pixelsPerMs = 4; \
         const side = [viewer.lowSide(4 / 3), viewer.lowSide(3 / 4)]; s.pixelsPerMs = 1e6; \
         side.push(viewer.lowSide(4 / 3)); [s.pixelsPerMs, s.maxSide] = was; return side; })()",
    );
    assert_eq!(slow, json!([23, 23, 64]), "the moving frame on a slow and a fast model");

    // The depth view of the same camera is another image.
    browser.click("#view-depth");
    browser.wait_for(&format!("viewer.state.shownView === 'depth' && {full}"), long, "the depth view");
    let depth = browser.eval("viewer.state.hash");
    assert_ne!(depth, orbited, "the depth view shows the RGB image");

    // Zoomed out, the training cameras are drawn as frusta over the image.
    let r = browser.eval(DRAWN_PIXELS);
    browser.click("#view-rgb");
    browser
        .call("Input.dispatchMouseEvent", json!({ "type": "mouseWheel", "x": x, "y": y, "deltaX": 0, "deltaY": 1500 }));
    browser.wait_for(
        &format!("viewer.state.shownView === 'rgb' && {full} && !viewer.state.dirty"),
        long,
        "a zoomed-out frame",
    );
    let drawn = browser.eval(DRAWN_PIXELS);
    assert!(drawn.as_u64().expect("count") > 100, "no frusta drawn (before zooming out: {r})");
    let shot = browser.screenshot();
    assert!(image::load_from_memory(&shot).is_ok(), "the screenshot is a PNG");
    std::fs::write(scratch("screenshot").join("viewer.png"), &shot).expect("write");
    if let Some(path) = std::env::var_os("NERF_VIEWER_SCREENSHOT") {
        std::fs::write(path, &shot).expect("write the screenshot");
    }
}
