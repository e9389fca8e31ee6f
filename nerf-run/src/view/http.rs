//! The viewer's HTTP/1.1 transport, on std's sockets: what it takes from a connection is
//! bounded in size, time and number.
//!
//! - One request per connection, answered with `Connection: close` (the page's requests are
//!   few and small; an event stream holds its connection for its life).
//! - A request head is at most [`MAX_HEAD`] bytes; a connection that has not sent one within
//!   [`REQUEST_TIMEOUT`], or that stalls sending its body, is answered 408 and closed: an idle
//!   connection holds its thread for seconds, not forever.
//! - At most `max_connections` connections are served at once ([`Listener::serve`]); one more is
//!   answered 503 and closed at once.
//! - A body is read only up to its limit: a longer `Content-Length` is answered 413 (what was
//!   sent is drained, within bounds, so that the answer is read rather than reset).

use std::io::{Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Duration;

/// The largest request head (request line and headers).
pub const MAX_HEAD: usize = 16 * 1024;
/// How long a connection may take to send its request (and each part of its body).
pub const REQUEST_TIMEOUT: Duration = Duration::from_secs(10);
/// The most bytes of a refused body read (and dropped) so that its sender reads the refusal.
const MAX_DRAIN: u64 = 8 * 1024 * 1024;

/// A request's method.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Method {
    Get,
    Post,
    Other(String),
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Method::Get => "GET",
            Method::Post => "POST",
            Method::Other(m) => m,
        })
    }
}

/// A request whose head has been read; its body (if any) is still on the connection.
pub struct Request {
    method: Method,
    url: String,
    headers: Vec<(String, String)>,
    /// Body bytes read along with the head.
    early: Vec<u8>,
    stream: TcpStream,
}

/// Why a body was not read: the status to answer and the reason.
pub type Refusal = (u16, String);

impl Request {
    pub fn method(&self) -> &Method {
        &self.method
    }

    /// The request target (path and query).
    pub fn url(&self) -> &str {
        &self.url
    }

    /// The value of header `name` (any case), if the request has it.
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers.iter().find(|(k, _)| k.eq_ignore_ascii_case(name)).map(|(_, v)| v.as_str())
    }

    /// The body (`Content-Length` bytes), unless it is longer than `limit` (413) or does not
    /// arrive in time (408).
    pub fn body(&mut self, limit: usize) -> Result<Vec<u8>, Refusal> {
        let length = match self.header("Content-Length") {
            None => 0,
            Some(v) => v.trim().parse::<u64>().map_err(|_| (400, format!("Content-Length {v:?} is not a length")))?,
        };
        if length > limit as u64 {
            // Read what was sent (bounded) so that the sender reads this answer, not a reset.
            let unread = length.saturating_sub(self.early.len() as u64);
            let _ = std::io::copy(&mut (&self.stream).take(unread.min(MAX_DRAIN)), &mut std::io::sink());
            return Err((413, format!("the body is over the limit of {limit} bytes")));
        }
        let length = length as usize;
        let mut body = std::mem::take(&mut self.early);
        body.truncate(length);
        let mut rest = vec![0u8; length - body.len()];
        (&self.stream).read_exact(&mut rest).map_err(|e| (408, format!("the body did not arrive: {e}")))?;
        body.extend(rest);
        Ok(body)
    }

    /// Answers with `status`, `headers` and `body`, and closes the connection.
    pub fn respond(self, status: u16, headers: &[(&str, String)], body: &[u8]) {
        write_answer(&self.stream, status, headers, body);
    }

    /// The raw connection, for an answer written as it is made (an event stream), with no
    /// timeout on it.
    pub fn into_writer(self) -> Box<dyn Write + Send> {
        let _ = self.stream.set_read_timeout(None);
        Box::new(self.stream)
    }
}

fn reason(status: u16) -> &'static str {
    match status {
        200 => "OK",
        400 => "Bad Request",
        403 => "Forbidden",
        404 => "Not Found",
        405 => "Method Not Allowed",
        408 => "Request Timeout",
        413 => "Content Too Large",
        415 => "Unsupported Media Type",
        431 => "Request Header Fields Too Large",
        500 => "Internal Server Error",
        503 => "Service Unavailable",
        _ => "",
    }
}

fn write_answer(mut stream: &TcpStream, status: u16, headers: &[(&str, String)], body: &[u8]) {
    let mut head = format!("HTTP/1.1 {status} {}\r\n", reason(status));
    for (name, value) in headers {
        // A header value never carries a line break into the answer.
        if !value.contains(['\r', '\n']) {
            head.push_str(&format!("{name}: {value}\r\n"));
        }
    }
    head.push_str(&format!("Content-Length: {}\r\nConnection: close\r\n\r\n", body.len()));
    let _ = stream.write_all(head.as_bytes()).and_then(|()| stream.write_all(body)).and_then(|()| stream.flush());
    let _ = stream.shutdown(Shutdown::Write);
}

fn plain(status: u16, message: &str) -> (u16, Vec<(&'static str, String)>, Vec<u8>) {
    (
        status,
        vec![("Content-Type", "application/json".to_owned())],
        serde_json::json!({ "error": message }).to_string().into_bytes(),
    )
}

/// Reads a request head from `stream` (its read timeout set); `Err` is the answer to give.
fn read_request(stream: TcpStream, timeout: Duration) -> Result<Request, (TcpStream, u16, String)> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 4096];
    let end = loop {
        let found = buf.windows(4).position(|w| w == b"\r\n\r\n");
        // The head's length, or what has come of it so far.
        if found.unwrap_or(buf.len()) > MAX_HEAD {
            return Err((stream, 431, format!("the request head is over {MAX_HEAD} bytes")));
        }
        if let Some(i) = found {
            break i;
        }
        match (&stream).read(&mut chunk) {
            Ok(0) => return Err((stream, 0, String::new())),
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {
                return Err((stream, 408, format!("no request within {:.1} s", timeout.as_secs_f64())));
            }
            Err(_) => return Err((stream, 0, String::new())),
        }
    };
    let head = String::from_utf8_lossy(&buf[..end]).into_owned();
    let early = buf[end + 4..].to_vec();
    let mut lines = head.split("\r\n");
    let mut request_line = lines.next().unwrap_or("").split(' ');
    let (Some(method), Some(url), Some(version)) = (request_line.next(), request_line.next(), request_line.next())
    else {
        return Err((stream, 400, "malformed request line".to_owned()));
    };
    if !version.starts_with("HTTP/1.") {
        return Err((stream, 400, format!("{version} is not HTTP/1.x")));
    }
    let method = match method {
        "GET" => Method::Get,
        "POST" => Method::Post,
        other => Method::Other(other.to_owned()),
    };
    let mut headers = Vec::new();
    for line in lines {
        let Some((name, value)) = line.split_once(':') else {
            return Err((stream, 400, format!("malformed header line {line:?}")));
        };
        headers.push((name.trim().to_owned(), value.trim().to_owned()));
    }
    Ok(Request { method, url: url.to_owned(), headers, early, stream })
}

/// A bound socket that serves connections until it is stopped.
pub struct Listener {
    listener: TcpListener,
    timeout: Duration,
}

impl Listener {
    /// Binds `host:port` (`port` 0: any free one).
    pub fn bind(host: &str, port: u16) -> std::io::Result<Self> {
        Ok(Self { listener: TcpListener::bind((host, port))?, timeout: REQUEST_TIMEOUT })
    }

    /// This listener with another request timeout than [`REQUEST_TIMEOUT`].
    pub fn with_request_timeout(self, timeout: Duration) -> Self {
        Self { timeout, ..self }
    }

    /// The address it listens on.
    pub fn local_addr(&self) -> std::io::Result<std::net::SocketAddr> {
        self.listener.local_addr()
    }

    /// Serves each connection on its own thread with `handle` (at most `max_connections` at
    /// once) until `stop` is set and a connection arrives ([`wake`]).
    pub fn serve(self, max_connections: usize, stop: Arc<AtomicBool>, handle: Arc<dyn Fn(Request) + Send + Sync>) {
        let busy = Arc::new(AtomicUsize::new(0));
        for stream in self.listener.incoming() {
            if stop.load(Ordering::Acquire) {
                break;
            }
            let Ok(stream) = stream else { continue };
            if stream.set_read_timeout(Some(self.timeout)).is_err() {
                continue;
            }
            if busy.load(Ordering::Acquire) >= max_connections {
                let (status, headers, body) = plain(503, &format!("{max_connections} connections are being served"));
                write_answer(&stream, status, &headers, &body);
                continue;
            }
            busy.fetch_add(1, Ordering::AcqRel);
            let spawned = std::thread::Builder::new().name("viewer-connection".into()).spawn({
                let (busy, handle, timeout) = (busy.clone(), handle.clone(), self.timeout);
                move || {
                    match read_request(stream, timeout) {
                        Ok(request) => handle(request),
                        Err((stream, status, message)) if status > 0 => {
                            let (status, headers, body) = plain(status, &message);
                            write_answer(&stream, status, &headers, &body);
                        }
                        Err(_) => {}
                    }
                    busy.fetch_sub(1, Ordering::AcqRel);
                }
            });
            if spawned.is_err() {
                busy.fetch_sub(1, Ordering::AcqRel);
            }
        }
    }
}

/// Unblocks a [`Listener::serve`] listening on `addr` whose `stop` was set: a connection to it
/// (to the loopback address of its family when it listens on every address).
pub fn wake(addr: std::net::SocketAddr) {
    let mut addr = addr;
    if addr.ip().is_unspecified() {
        addr.set_ip(match addr {
            std::net::SocketAddr::V4(_) => std::net::Ipv4Addr::LOCALHOST.into(),
            std::net::SocketAddr::V6(_) => std::net::Ipv6Addr::LOCALHOST.into(),
        });
    }
    let _ = TcpStream::connect_timeout(&addr, Duration::from_secs(1));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn serve() -> (u16, std::net::SocketAddr, Arc<AtomicBool>, std::thread::JoinHandle<()>) {
        let listener = Listener::bind("127.0.0.1", 0).expect("bind").with_request_timeout(Duration::from_secs(5));
        let addr = listener.local_addr().expect("addr");
        let port = addr.port();
        let stop = Arc::new(AtomicBool::new(false));
        let handle: Arc<dyn Fn(Request) + Send + Sync> = Arc::new(|mut r: Request| {
            let body = r.body(16).unwrap_or_default();
            let text = format!("{} {} {}", r.method(), r.url(), body.len());
            r.respond(200, &[("Content-Type", "text/plain".into())], text.as_bytes());
        });
        let s = stop.clone();
        let thread = std::thread::spawn(move || listener.serve(2, s, handle));
        (port, addr, stop, thread)
    }

    fn ask(port: u16, raw: &[u8]) -> String {
        let mut s = TcpStream::connect(("127.0.0.1", port)).expect("connect");
        s.set_read_timeout(Some(Duration::from_secs(30))).expect("timeout");
        s.write_all(raw).expect("write");
        let mut out = String::new();
        let _ = s.read_to_string(&mut out);
        out
    }

    #[test]
    fn requests_are_answered_and_what_is_too_large_or_too_many_is_refused() {
        let (port, addr, stop, thread) = serve();
        let ok = ask(port, b"POST /x?y HTTP/1.1\r\nContent-Length: 3\r\n\r\nabc");
        assert!(ok.starts_with("HTTP/1.1 200 OK") && ok.ends_with("POST /x?y 3"), "{ok}");
        let started = std::time::Instant::now();
        let big = ask(port, format!("POST /x HTTP/1.1\r\nContent-Length: 40\r\n\r\n{}", "a".repeat(40)).as_bytes());
        assert!(big.starts_with("HTTP/1.1 200"), "the handler's own limit of 16 answers empty: {big}");
        assert!(started.elapsed() < Duration::from_secs(4), "a refused body is drained, not waited for");
        let head = ask(port, format!("GET /{} HTTP/1.1\r\n\r\n", "a".repeat(MAX_HEAD + 10)).as_bytes());
        assert!(head.starts_with("HTTP/1.1 431"), "{head}");
        let bad = ask(port, b"NONSENSE\r\n\r\n");
        assert!(bad.starts_with("HTTP/1.1 400"), "{bad}");
        // Two idle connections take both places; a third is answered 503 at once. (The timeout
        // of 5 s leaves a loaded machine time to accept the idle ones before the third.)
        let idle: Vec<TcpStream> = (0..2).map(|_| TcpStream::connect(("127.0.0.1", port)).expect("idle")).collect();
        std::thread::sleep(Duration::from_millis(500));
        let third = ask(port, b"GET / HTTP/1.1\r\n\r\n");
        assert!(third.starts_with("HTTP/1.1 503"), "{third}");
        // The idle ones are closed with 408 after the timeout, and their places free again.
        for mut c in idle {
            let mut out = String::new();
            c.set_read_timeout(Some(Duration::from_secs(30))).expect("timeout");
            let _ = c.read_to_string(&mut out);
            assert!(out.starts_with("HTTP/1.1 408"), "{out}");
        }
        std::thread::sleep(Duration::from_millis(200));
        assert!(ask(port, b"GET / HTTP/1.1\r\n\r\n").starts_with("HTTP/1.1 200"));
        stop.store(true, Ordering::Release);
        wake(addr);
        thread.join().expect("the server stops");
    }
}
