//! The viewer: a web page served from the binary that renders a scene model from a camera the
//! user drags (`nerf-cli view --run RUN_DIR`), also while it trains (`nerf-cli fit --view`).
//!
//! - [`server`]: the routes, bound to 127.0.0.1 unless told otherwise; nothing is read from
//!   disk by URL, so no request can reach a file outside the run directory.
//! - [`http`]: the HTTP/1.1 transport on std's sockets (a thread per connection, bounded in
//!   number, request size and time).
//! - [`model_slot`]: the weights the viewer renders, a checkpoint or a snapshot the trainer
//!   hands over between steps (the trainer's state is never touched).
//! - [`render_request`]: the camera a page asks for, checked and limited.
//! - [`view_scene`]: what rendering needs beside the weights (cameras, bounds, val frames).
//! - [`events`]: the server-sent event stream of new `metrics.jsonl` lines and snapshots.
//! - [`camera_path`]: nerfstudio's camera-path JSON, written by the page and read by
//!   `nerf-cli render --path FILE.json`.

pub mod camera_path;
pub mod events;
pub mod http;
pub mod model_slot;
pub mod png;
pub mod render_request;
pub mod server;
pub mod view_scene;

pub use model_slot::ModelSlot;
pub use server::{Viewer, ViewerOptions};
pub use view_scene::ViewScene;
