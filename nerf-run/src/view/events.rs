//! `GET /api/events`: a server-sent event stream (`text/event-stream`) that follows the run.
//!
//! - `event: metrics`, one per new line of `metrics.jsonl` (the line itself as data), so the
//!   page's curves grow while a fit runs, here or in another process;
//! - `event: snapshot`, `{"step": N}` when the weights the viewer renders change (the page then
//!   refreshes its image and the validation frames);
//! - a comment every 10 s, so a closed page is noticed (the write fails) and its thread ends.
//!
//! The stream is written by hand on the raw connection (a chunked encoder would hold events
//! back until its buffer filled) and flushed after each event.

use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use super::model_slot::ModelSlot;

/// How often the stream looks for news.
const POLL: Duration = Duration::from_millis(250);
/// The longest silence before a keep-alive comment.
const KEEP_ALIVE: Duration = Duration::from_secs(10);

/// The complete lines appended to `path` since byte `offset` (which moves past them); a line
/// still being written (no newline yet) waits for the next call. A file that shrank (a resume
/// truncated it) is read again from its start.
pub fn new_lines(path: &Path, offset: &mut u64) -> Vec<String> {
    let Ok(mut file) = std::fs::File::open(path) else { return Vec::new() };
    let len = file.metadata().map(|m| m.len()).unwrap_or(0);
    if len < *offset {
        *offset = 0;
    }
    if len == *offset || file.seek(SeekFrom::Start(*offset)).is_err() {
        return Vec::new();
    }
    let mut text = String::new();
    if file.read_to_string(&mut text).is_err() {
        return Vec::new();
    }
    let Some(end) = text.rfind('\n') else { return Vec::new() };
    *offset += end as u64 + 1;
    text[..end].lines().filter(|l| !l.trim().is_empty()).map(str::to_owned).collect()
}

/// Writes the stream to `out` until the page goes away or `stop` is set.
pub fn stream(mut out: Box<dyn Write + Send>, metrics: &Path, slot: &Arc<ModelSlot>, stop: &AtomicBool) {
    let head = "HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-store\r\n\
                Connection: close\r\n\r\n";
    if out.write_all(head.as_bytes()).and_then(|()| out.flush()).is_err() {
        return;
    }
    let mut offset = 0u64;
    let mut step = None;
    let mut last_write = Instant::now();
    while !stop.load(Ordering::Acquire) {
        let mut message = String::new();
        for line in new_lines(metrics, &mut offset) {
            message.push_str(&format!("event: metrics\ndata: {line}\n\n"));
        }
        let now = slot.latest().map(|s| s.step);
        if now != step && now.is_some() {
            step = now;
            message.push_str(&format!("event: snapshot\ndata: {{\"step\": {}}}\n\n", now.unwrap_or(0)));
        }
        if message.is_empty() && last_write.elapsed() >= KEEP_ALIVE {
            message.push_str(": keep-alive\n\n");
        }
        if !message.is_empty() {
            if out.write_all(message.as_bytes()).and_then(|()| out.flush()).is_err() {
                return;
            }
            last_write = Instant::now();
        }
        std::thread::sleep(POLL);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_complete_new_lines_are_read_and_a_truncated_file_is_read_again() {
        let dir = std::env::temp_dir().join(format!("nerf-events-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("metrics.jsonl");
        std::fs::write(&path, "{\"step\": 1}\n{\"step\": 2}\n{\"st").expect("write");
        let mut offset = 0;
        assert_eq!(new_lines(&path, &mut offset), ["{\"step\": 1}", "{\"step\": 2}"]);
        assert!(new_lines(&path, &mut offset).is_empty(), "the unfinished line waits");
        std::fs::write(&path, "{\"step\": 1}\n{\"step\": 2}\n{\"step\": 3}\n").expect("write");
        assert_eq!(new_lines(&path, &mut offset), ["{\"step\": 3}"]);
        std::fs::write(&path, "{\"step\": 1}\n").expect("truncate");
        assert_eq!(new_lines(&path, &mut offset), ["{\"step\": 1}"]);
        assert!(new_lines(&dir.join("missing.jsonl"), &mut 0).is_empty());
        std::fs::remove_dir_all(&dir).ok();
    }
}
