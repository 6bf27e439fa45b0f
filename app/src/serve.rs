//! `meshmimic serve`: the web studio's HTTP server. It serves the web bundle (`web/dist`,
//! built by `web/build.sh`), a JSON manifest of the project, and the files inside the
//! project's folder; with `--allow-edits` it also takes the project file back (POST).
//!
//! Routes:
//! * `GET /`, `GET /<file>`: the web bundle;
//! * `GET /api/manifest`: `{"project_file", "allow_edits", "clips": {folder: [files]}}`,
//!   and with `--allow-edits` the launch's `"token"`;
//! * `GET /project/<path>`: a file inside the project folder;
//! * `POST /api/project`: the project JSON, checked and saved atomically (core's
//!   `Project::save`, which keeps three backup generations); 403 unless `--allow-edits`.
//!
//! Nothing outside the project folder (or the bundle folder) is ever served: a request
//! path with `..` or `.` segments, a backslash, an encoded slash or backslash (`%2f`,
//! `%5c`), a NUL, a drive prefix or an absolute path is refused (403) before it touches the
//! file system, and what is left is canonicalised (symlinks resolved) and must still lie
//! inside the folder (403 otherwise).
//!
//! Hostile pages. Any web page the curator has open can send requests to a loopback port,
//! so every request is checked before it is routed:
//! * `Host` must be `localhost` or an IP literal (with any port): a page on a domain that
//!   was re-bound to 127.0.0.1 (DNS rebinding) sends its own name and is refused (421),
//!   so it cannot read the project either;
//! * a POST must come from the served page itself: an `Origin` other than
//!   `http://<Host>` is refused (403), the body must be `application/json` (415; a form or
//!   a "simple" `text/plain` request is not), and it must carry the per-launch token
//!   (`X-MeshMimic-Token`, 128 random bits, given to the page in the manifest, which
//!   another origin cannot read) (403 without it);
//! * the posted project is validated as strictly as a file on disk, and more
//!   (`Project::from_json_strict`: unknown keys, a missing `version` or `clips`), and may
//!   not drop a clip the saved project has (409): refused, never saved.
//!
//! Resources are bounded: [`WORKERS`] threads answer requests from a queue of
//! [`QUEUE`] connections (503 beyond it); a request head over 16 KiB is refused (431), a
//! body over 64 MiB is refused unread (413); a client that takes longer than
//! [`Timeouts::head`] to send its request head, or [`Timeouts::body`] for its body, is
//! answered 408 and dropped (slow clients cannot hold the workers).
//!
//! HTTP/1.1 with one request per connection (`Connection: close`). Request heads are
//! parsed by `httparse` (hyper's parser: headers are where hand-written servers go wrong);
//! the rest is a few lines of std networking, which is what lets the server bound its
//! threads and time out slow clients (tiny_http, used before, spawned a thread per
//! connection with no read time-out).

use anyhow::Context;
use meshmimic_core::bundle::slash_path;
use meshmimic_core::project::Project;
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::net::{IpAddr, SocketAddr, TcpListener, TcpStream};
use std::path::{Component, Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The command that builds the web bundle (named in errors).
pub const BUILD_COMMAND: &str = "web/build.sh";

/// The largest project file a POST may carry.
const MAX_PROJECT_BYTES: usize = 64 << 20;

/// The largest request head (request line and headers).
const MAX_HEAD_BYTES: usize = 16 << 10;

/// Threads answering requests.
pub const WORKERS: usize = 32;

/// Accepted connections waiting for a worker; one more is answered 503.
pub const QUEUE: usize = 512;

/// The header a POST carries the launch token in.
pub const TOKEN_HEADER: &str = "X-MeshMimic-Token";

/// How long a client may take.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Timeouts {
    /// To send its whole request head, from the moment a worker takes the connection.
    pub head: Duration,
    /// To send its body, after the head.
    pub body: Duration,
    /// For each write of the response to make progress.
    pub write: Duration,
}

impl Default for Timeouts {
    fn default() -> Self {
        Self {
            head: Duration::from_secs(5),
            body: Duration::from_secs(60),
            write: Duration::from_secs(30),
        }
    }
}

/// How `serve` was asked to run.
#[derive(Clone, Debug)]
pub struct ServeOptions {
    /// The project file (already resolved: the demo's when none was given).
    pub project: PathBuf,
    pub bind: IpAddr,
    /// 0: any free port.
    pub port: u16,
    pub allow_edits: bool,
    /// The web bundle folder (`None`: found by [`find_web_dir`]).
    pub web_dir: Option<PathBuf>,
    pub timeouts: Timeouts,
}

/// Why a request path was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Refusal {
    /// 403: the path tries to leave the folder (or is not a plain relative path).
    Forbidden(String),
    /// 404: nothing there.
    NotFound,
    /// 400: not valid percent-encoding or not UTF-8.
    BadRequest(String),
}

/// Percent-decodes one URL path, refusing encoded separators (`%2f`, `%5c`) and NULs.
fn percent_decode(raw: &str) -> Result<String, Refusal> {
    let b = raw.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' {
            let hex = raw
                .get(i + 1..i + 3)
                .and_then(|h| u8::from_str_radix(h, 16).ok())
                .ok_or_else(|| Refusal::BadRequest(format!("bad percent-encoding in {raw:?}")))?;
            match hex {
                b'/' | b'\\' => {
                    return Err(Refusal::Forbidden(format!(
                        "an encoded path separator (%{:02X}) in {raw:?}",
                        hex
                    )));
                }
                0 => return Err(Refusal::Forbidden(format!("a NUL byte in {raw:?}"))),
                _ => out.push(hex),
            }
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8(out).map_err(|_| Refusal::BadRequest(format!("{raw:?} is not UTF-8")))
}

/// The file under `root` (canonical) that the URL path `rel` (the part after the route's
/// prefix, still percent-encoded, no query) names, or why not.
pub fn resolve_in(root: &Path, rel: &str) -> Result<PathBuf, Refusal> {
    if rel.contains('\\') {
        return Err(Refusal::Forbidden(format!("a backslash in {rel:?}")));
    }
    let decoded = percent_decode(rel)?;
    if decoded.starts_with('/') {
        return Err(Refusal::Forbidden(format!("an absolute path: {decoded:?}")));
    }
    let mut path = PathBuf::new();
    for seg in decoded.split('/') {
        if seg.is_empty() {
            continue;
        }
        if seg == ".." || seg == "." {
            return Err(Refusal::Forbidden(format!(
                "a {seg:?} segment in {decoded:?}"
            )));
        }
        if seg.contains('\\') || seg.contains(':') || seg.contains('\0') {
            return Err(Refusal::Forbidden(format!(
                "a path segment that is not a plain name: {seg:?}"
            )));
        }
        let mut comps = Path::new(seg).components();
        if !matches!(
            (comps.next(), comps.next()),
            (Some(Component::Normal(_)), None)
        ) {
            return Err(Refusal::Forbidden(format!("{seg:?} is not a plain name")));
        }
        path.push(seg);
    }
    let joined = root.join(&path);
    let canonical = joined.canonicalize().map_err(|_| Refusal::NotFound)?;
    if !canonical.starts_with(root) {
        return Err(Refusal::Forbidden(format!(
            "{decoded:?} leads outside the served folder (a symbolic link?)"
        )));
    }
    if !canonical.is_file() {
        return Err(Refusal::NotFound);
    }
    Ok(canonical)
}

/// Where the web bundle is: `--web-dir`, else `$MESHMIMIC_WEB_DIR`, else `web/dist` under
/// the current folder, else `web/dist` in the source tree the executable was built in
/// (`…/target/<profile>/meshmimic` → `…/web/dist`), else `web` beside the executable. It
/// must hold `index.html`.
pub fn find_web_dir(explicit: Option<&Path>) -> anyhow::Result<PathBuf> {
    let mut tried: Vec<PathBuf> = Vec::new();
    let mut candidates: Vec<PathBuf> = Vec::new();
    if let Some(d) = explicit {
        candidates.push(d.to_path_buf());
    } else {
        if let Some(d) = std::env::var_os("MESHMIMIC_WEB_DIR").filter(|v| !v.is_empty()) {
            candidates.push(PathBuf::from(d));
        }
        candidates.push(PathBuf::from("web/dist"));
        if let Ok(exe) = std::env::current_exe()
            && let Some(dir) = exe.parent()
        {
            for up in dir.ancestors().skip(1).take(3) {
                candidates.push(up.join("web").join("dist"));
            }
            candidates.push(dir.join("web"));
        }
    }
    for c in candidates {
        if c.join("index.html").is_file() {
            return c
                .canonicalize()
                .with_context(|| format!("resolving {}", c.display()));
        }
        tried.push(c);
    }
    let list: Vec<String> = tried.iter().map(|p| p.display().to_string()).collect();
    anyhow::bail!(
        "no web studio bundle (index.html) in {}: build it with `{BUILD_COMMAND}` (in the source tree), \
         or point --web-dir / MESHMIMIC_WEB_DIR at a built web/dist",
        list.join(", ")
    )
}

/// Files under `dir` (two levels: the bundle and its frames/ and truth/ folders), as
/// `/`-separated paths relative to it.
fn list_files(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return out;
    };
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if p.is_dir() {
            if let Ok(inner) = std::fs::read_dir(&p) {
                for f in inner.flatten() {
                    if f.path().is_file() {
                        out.push(format!("{name}/{}", f.file_name().to_string_lossy()));
                    }
                }
            }
        } else if p.is_file() {
            out.push(name);
        }
    }
    out.sort();
    out
}

/// What the server knows.
struct State {
    project_file: PathBuf,
    project_name: String,
    root: PathBuf,
    web_dir: PathBuf,
    allow_edits: bool,
    /// The per-launch token a POST must carry (hex).
    token: String,
    timeouts: Timeouts,
}

impl State {
    /// The manifest (made per request: clips may have been added by a save).
    fn manifest(&self) -> anyhow::Result<String> {
        let project = Project::load(&self.project_file)?;
        let mut clips = BTreeMap::new();
        for c in &project.clips {
            // Only relative sources inside the project folder are served.
            if c.source.is_absolute() {
                continue;
            }
            let dir = self.root.join(&c.source);
            let Ok(canonical) = dir.canonicalize() else {
                continue;
            };
            if !canonical.starts_with(&self.root) {
                continue;
            }
            clips.insert(slash_path(&c.source), list_files(&canonical));
        }
        let mut m = serde_json::json!({
            "project_file": self.project_name,
            "allow_edits": self.allow_edits,
            "clips": clips,
        });
        if self.allow_edits {
            m["token"] = self.token.clone().into();
        }
        Ok(serde_json::to_string(&m)?)
    }
}

fn content_type(p: &Path) -> &'static str {
    match p.extension().and_then(|e| e.to_str()).unwrap_or("") {
        "html" => "text/html; charset=utf-8",
        "js" => "text/javascript; charset=utf-8",
        "wasm" => "application/wasm",
        "json" => "application/json",
        "png" => "image/png",
        "jpg" | "jpeg" => "image/jpeg",
        "css" => "text/css",
        "toml" | "txt" | "obj" => "text/plain; charset=utf-8",
        _ => "application/octet-stream",
    }
}

/// A response: status, content type, body (`Body::File` is streamed).
struct Response {
    status: u16,
    content_type: &'static str,
    body: Body,
    cache: &'static str,
}

enum Body {
    Bytes(Vec<u8>),
    File(std::fs::File, u64),
}

fn reason(status: u16) -> &'static str {
    match status {
        200 => "OK",
        400 => "Bad Request",
        403 => "Forbidden",
        404 => "Not Found",
        405 => "Method Not Allowed",
        408 => "Request Timeout",
        409 => "Conflict",
        411 => "Length Required",
        413 => "Content Too Large",
        415 => "Unsupported Media Type",
        421 => "Misdirected Request",
        431 => "Request Header Fields Too Large",
        500 => "Internal Server Error",
        501 => "Not Implemented",
        503 => "Service Unavailable",
        505 => "HTTP Version Not Supported",
        _ => "",
    }
}

fn text(status: u16, body: String) -> Response {
    Response {
        status,
        content_type: "text/plain; charset=utf-8",
        body: Body::Bytes(body.into_bytes()),
        cache: "no-store",
    }
}

fn refused(r: Refusal, url: &str) -> Response {
    match r {
        Refusal::Forbidden(why) => text(403, format!("403 forbidden: {url}: {why}\n")),
        Refusal::NotFound => text(404, format!("404 not found: {url}\n")),
        Refusal::BadRequest(why) => text(400, format!("400 bad request: {url}: {why}\n")),
    }
}

fn file_response(path: &Path, url: &str) -> Response {
    match std::fs::File::open(path).and_then(|f| {
        let len = f.metadata()?.len();
        Ok((f, len))
    }) {
        // `no-store`: the studio fetches frame 0 twice (with the clip, for its size;
        // then for the video panel), and with a cacheable (`no-cache`) response
        // headless Chromium at times never finished the second fetch, so the video
        // panel stayed on the depth fallback (3 runs in 3 of web/e2e/drive.mjs; 0 in
        // 3 with `no-store`). Files are read from disk on every request anyway.
        Ok((f, len)) => Response {
            status: 200,
            content_type: content_type(path),
            body: Body::File(f, len),
            cache: "no-store",
        },
        Err(_) => refused(Refusal::NotFound, url),
    }
}

/// Writes `resp` (headers only for HEAD) and closes the connection's write side.
fn respond(stream: &mut TcpStream, resp: Response, head_only: bool) -> std::io::Result<()> {
    let len = match &resp.body {
        Body::Bytes(b) => b.len() as u64,
        Body::File(_, n) => *n,
    };
    let head = format!(
        "HTTP/1.1 {} {}\r\nContent-Type: {}\r\nContent-Length: {len}\r\nCache-Control: {}\r\nX-Content-Type-Options: nosniff\r\nConnection: close\r\n\r\n",
        resp.status,
        reason(resp.status),
        resp.content_type,
        resp.cache
    );
    stream.write_all(head.as_bytes())?;
    if !head_only {
        match resp.body {
            Body::Bytes(b) => stream.write_all(&b)?,
            Body::File(mut f, _) => {
                std::io::copy(&mut f, stream)?;
            }
        }
    }
    stream.flush()?;
    stream.shutdown(std::net::Shutdown::Write)
}

/// A parsed request head.
struct Head {
    method: String,
    /// The request target as sent (path and query).
    target: String,
    headers: Vec<(String, String)>,
    /// Bytes of the body already read with the head.
    body_start: Vec<u8>,
}

impl Head {
    fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }
}

/// Reads from `stream` until `deadline`; `Ok(0)` at the end of the stream. A time-out is
/// `ErrorKind::TimedOut`.
fn read_until(stream: &mut TcpStream, buf: &mut [u8], deadline: Instant) -> std::io::Result<usize> {
    let left = deadline.saturating_duration_since(Instant::now());
    if left.is_zero() {
        return Err(std::io::ErrorKind::TimedOut.into());
    }
    stream.set_read_timeout(Some(left))?;
    match stream.read(buf) {
        Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock) => {
            Err(std::io::ErrorKind::TimedOut.into())
        }
        r => r,
    }
}

/// Reads and parses the request head, or the response that refuses it (`None`: the
/// client went away).
fn read_head(stream: &mut TcpStream, timeouts: &Timeouts) -> Result<Head, Option<Response>> {
    let deadline = Instant::now() + timeouts.head;
    let mut buf: Vec<u8> = Vec::with_capacity(2048);
    let mut chunk = [0u8; 4096];
    loop {
        let mut headers = [httparse::EMPTY_HEADER; 64];
        let mut req = httparse::Request::new(&mut headers);
        match req.parse(&buf) {
            Ok(httparse::Status::Complete(n)) => {
                if req.version != Some(1) {
                    return Err(Some(text(505, "505: HTTP/1.1 only\n".into())));
                }
                return Ok(Head {
                    method: req.method.unwrap_or("").to_string(),
                    target: req.path.unwrap_or("").to_string(),
                    headers: req
                        .headers
                        .iter()
                        .map(|h| {
                            (
                                h.name.to_string(),
                                String::from_utf8_lossy(h.value).into_owned(),
                            )
                        })
                        .collect(),
                    body_start: buf[n..].to_vec(),
                });
            }
            Ok(httparse::Status::Partial) => {}
            Err(httparse::Error::TooManyHeaders) => {
                return Err(Some(text(431, "431: too many request headers\n".into())));
            }
            Err(e) => return Err(Some(text(400, format!("400: not an HTTP request: {e}\n")))),
        }
        if buf.len() >= MAX_HEAD_BYTES {
            return Err(Some(text(
                431,
                format!("431: the request head is over {MAX_HEAD_BYTES} bytes\n"),
            )));
        }
        match read_until(stream, &mut chunk, deadline) {
            Ok(0) => return Err(None),
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {
                return Err(Some(text(
                    408,
                    format!(
                        "408: the request head did not arrive within {} s\n",
                        timeouts.head.as_secs_f64()
                    ),
                )));
            }
            Err(_) => return Err(None),
        }
    }
}

/// `host` (a `Host` header) names this machine in a way DNS cannot re-bind: `localhost`
/// or an IP literal, with or without a port.
pub fn host_allowed(host: &str) -> bool {
    let name = if let Some(rest) = host.strip_prefix('[') {
        // [v6]:port
        match rest.split_once(']') {
            Some((ip, port)) if port.is_empty() || is_port(port) => {
                return ip.parse::<std::net::Ipv6Addr>().is_ok();
            }
            _ => return false,
        }
    } else {
        match host.rsplit_once(':') {
            Some((h, port)) if is_port(port) => h,
            Some(_) => return false,
            None => host,
        }
    };
    name.eq_ignore_ascii_case("localhost") || name.parse::<std::net::Ipv4Addr>().is_ok()
}

fn is_port(p: &str) -> bool {
    let digits = p.strip_prefix(':').unwrap_or(p);
    !digits.is_empty() && digits.len() <= 5 && digits.bytes().all(|b| b.is_ascii_digit())
}

/// Reads the request on one connection and answers it.
fn serve_connection(state: &State, mut stream: TcpStream) {
    let _ = stream.set_nodelay(true);
    let _ = stream.set_write_timeout(Some(state.timeouts.write));
    let (resp, head_only, drain) = match read_head(&mut stream, &state.timeouts) {
        Ok(head) => {
            let head_only = head.method == "HEAD";
            let (resp, drain) = route(state, &mut stream, head);
            (resp, head_only, drain)
        }
        Err(Some(resp)) => (resp, false, true),
        Err(None) => return,
    };
    if respond(&mut stream, resp, head_only).is_ok() && drain {
        // The client may still be sending (a refused body): read it away for a moment so
        // that closing does not reset the connection before the answer is read.
        let deadline = Instant::now() + Duration::from_secs(2);
        let mut sink = [0u8; 65536];
        while let Ok(n) = read_until(&mut stream, &mut sink, deadline) {
            if n == 0 {
                break;
            }
        }
    }
}

/// The response to one request; `true` when the body was left unread.
fn route(state: &State, stream: &mut TcpStream, head: Head) -> (Response, bool) {
    let url = head.target.clone();
    let Some(host) = head.header("Host") else {
        return (text(400, "400: no Host header\n".into()), true);
    };
    if !host_allowed(host) {
        return (
            text(
                421,
                format!(
                    "421: this server answers only to localhost or an IP address, not {host:?} (a page on another domain cannot use it)\n"
                ),
            ),
            true,
        );
    }
    let path = url.split(['?', '#']).next().unwrap_or("").to_string();
    match (head.method.as_str(), path.as_str()) {
        ("GET" | "HEAD", "/api/manifest") => {
            let resp = match state.manifest() {
                Ok(m) => Response {
                    status: 200,
                    content_type: "application/json",
                    body: Body::Bytes(m.into_bytes()),
                    cache: "no-cache",
                },
                Err(e) => text(500, format!("500: the project could not be read: {e:#}\n")),
            };
            (resp, false)
        }
        ("POST", "/api/project") => post_project(state, stream, &head),
        ("GET" | "HEAD", p) => {
            let (root, rel) = match p.strip_prefix("/project/") {
                Some(rel) => (&state.root, rel),
                None => {
                    let rel = p.strip_prefix('/').unwrap_or(p);
                    (
                        &state.web_dir,
                        if rel.is_empty() { "index.html" } else { rel },
                    )
                }
            };
            let resp = match resolve_in(root, rel) {
                Ok(file) => file_response(&file, &url),
                Err(r) => refused(r, &url),
            };
            (resp, false)
        }
        (method, _) => (
            text(405, format!("405 method not allowed: {method} {url}\n")),
            true,
        ),
    }
}

/// Why a POST of the project is refused before its body is read (`None`: it may go on).
fn check_post(state: &State, head: &Head) -> Option<Response> {
    if !state.allow_edits {
        return Some(text(
            403,
            "403 forbidden: this server is read-only; start `meshmimic serve` with --allow-edits to save edits\n"
                .into(),
        ));
    }
    let host = head.header("Host").unwrap_or("");
    if let Some(origin) = head.header("Origin") {
        let own = format!("http://{host}");
        if !origin.eq_ignore_ascii_case(&own) {
            return Some(text(
                403,
                format!(
                    "403 forbidden: a page from {origin} may not save this project (only the studio served at {own})\n"
                ),
            ));
        }
    }
    let media = head
        .header("Content-Type")
        .and_then(|c| c.split(';').next())
        .map(|c| c.trim().to_ascii_lowercase());
    if media.as_deref() != Some("application/json") {
        return Some(text(
            415,
            format!(
                "415: the project must be sent as application/json, not {}\n",
                head.header("Content-Type").unwrap_or("(no Content-Type)")
            ),
        ));
    }
    let token_ok = head
        .header(TOKEN_HEADER)
        .is_some_and(|t| constant_time_eq(t.trim().as_bytes(), state.token.as_bytes()));
    if !token_ok {
        return Some(text(
            403,
            format!(
                "403 forbidden: no valid {TOKEN_HEADER} header (the studio page gets this launch's token from api/manifest)\n"
            ),
        ));
    }
    if head.header("Transfer-Encoding").is_some() {
        return Some(text(
            501,
            "501: chunked bodies are not taken; send a Content-Length\n".into(),
        ));
    }
    None
}

/// Equal bytes, compared without an early exit (the token's bytes are not timed out).
fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

fn post_project(state: &State, stream: &mut TcpStream, head: &Head) -> (Response, bool) {
    if let Some(r) = check_post(state, head) {
        return (r, true);
    }
    let Some(len) = head
        .header("Content-Length")
        .and_then(|v| v.trim().parse::<u64>().ok())
    else {
        return (
            text(411, "411: a Content-Length is required\n".into()),
            true,
        );
    };
    if len > MAX_PROJECT_BYTES as u64 {
        return (
            text(
                413,
                format!("413: the project is over {MAX_PROJECT_BYTES} bytes\n"),
            ),
            true,
        );
    }
    let len = len as usize;
    let mut body = head.body_start.clone();
    body.truncate(len);
    let deadline = Instant::now() + state.timeouts.body;
    let mut chunk = vec![0u8; 65536];
    while body.len() < len {
        match read_until(stream, &mut chunk, deadline) {
            Ok(0) => {
                return (
                    text(
                        400,
                        format!("400: the body ended after {} of {len} bytes\n", body.len()),
                    ),
                    false,
                );
            }
            Ok(n) => body.extend_from_slice(&chunk[..n.min(len - body.len())]),
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {
                return (
                    text(
                        408,
                        format!(
                            "408: the body did not arrive within {} s\n",
                            state.timeouts.body.as_secs_f64()
                        ),
                    ),
                    true,
                );
            }
            Err(e) => {
                return (
                    text(400, format!("400: reading the request body: {e}\n")),
                    false,
                );
            }
        }
    }
    let Ok(body) = String::from_utf8(body) else {
        return (text(400, "400: the project is not UTF-8\n".into()), false);
    };
    (save_posted(state, &body), false)
}

/// Validates a posted project (strictly) and saves it.
fn save_posted(state: &State, body: &str) -> Response {
    let project = match Project::from_json_strict(body, &state.project_file) {
        Ok(p) => p,
        Err(e) => return text(400, format!("400: not a valid project: {e}\n")),
    };
    let current = match Project::load(&state.project_file) {
        Ok(p) => p,
        Err(e) => {
            return text(
                500,
                format!("500: the saved project could not be read: {e}\n"),
            );
        }
    };
    let vanished: Vec<String> = current
        .clips
        .iter()
        .filter(|c| !project.clips.iter().any(|n| n.source == c.source))
        .map(|c| format!("\"{}\" ({})", c.name, slash_path(&c.source)))
        .collect();
    if !vanished.is_empty() {
        return text(
            409,
            format!(
                "409: the posted project drops clips the saved one has: {}; not saved (remove clips in the native studio or by editing the file)\n",
                vanished.join(", ")
            ),
        );
    }
    match project.save(&state.project_file) {
        Ok(()) => text(200, format!("saved {}\n", state.project_name)),
        Err(e) => text(500, format!("500: saving failed: {e}\n")),
    }
}

/// 128 random bits from the operating system, as hex.
fn launch_token() -> anyhow::Result<String> {
    let mut b = [0u8; 16];
    getrandom::fill(&mut b)
        .map_err(|e| anyhow::anyhow!("no random bytes for the launch token: {e}"))?;
    Ok(b.iter().map(|x| format!("{x:02x}")).collect())
}

/// A bound server (call [`Server::run`] to answer requests).
pub struct Server {
    listener: TcpListener,
    state: Arc<State>,
}

impl Server {
    pub fn bind(opts: &ServeOptions) -> anyhow::Result<Self> {
        let web_dir = find_web_dir(opts.web_dir.as_deref())?;
        let project_file = opts
            .project
            .canonicalize()
            .with_context(|| format!("the project file {}", opts.project.display()))?;
        Project::load(&project_file)?;
        let root = project_file
            .parent()
            .map(Path::to_path_buf)
            .ok_or_else(|| anyhow::anyhow!("{} has no folder", project_file.display()))?;
        let project_name = project_file
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let addr = SocketAddr::new(opts.bind, opts.port);
        let listener =
            TcpListener::bind(addr).with_context(|| format!("cannot listen on {addr}"))?;
        Ok(Self {
            listener,
            state: Arc::new(State {
                project_file,
                project_name,
                root,
                web_dir,
                allow_edits: opts.allow_edits,
                token: launch_token()?,
                timeouts: opts.timeouts,
            }),
        })
    }

    /// The address it listens on (the real port when 0 was asked for).
    pub fn addr(&self) -> Option<SocketAddr> {
        self.listener.local_addr().ok()
    }

    pub fn web_dir(&self) -> &Path {
        &self.state.web_dir
    }

    /// This launch's token (what a POST must carry in [`TOKEN_HEADER`]).
    pub fn token(&self) -> &str {
        &self.state.token
    }

    /// Answers requests until the process ends: [`WORKERS`] threads take connections
    /// from a queue of [`QUEUE`]; a connection that finds the queue full is answered 503.
    pub fn run(self) {
        let (tx, rx) = std::sync::mpsc::sync_channel::<TcpStream>(QUEUE);
        let rx = Arc::new(std::sync::Mutex::new(rx));
        for _ in 0..WORKERS {
            let rx = rx.clone();
            let state = self.state.clone();
            std::thread::spawn(move || {
                loop {
                    let next = match rx.lock() {
                        Ok(r) => r.recv(),
                        Err(_) => return,
                    };
                    match next {
                        Ok(stream) => serve_connection(&state, stream),
                        Err(_) => return,
                    }
                }
            });
        }
        for stream in self.listener.incoming() {
            let Ok(stream) = stream else { continue };
            if let Err(std::sync::mpsc::TrySendError::Full(mut stream)) = tx.try_send(stream) {
                let _ = stream.set_write_timeout(Some(Duration::from_secs(1)));
                let _ = respond(
                    &mut stream,
                    text(503, "503: the server is busy; try again\n".into()),
                    false,
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tree() -> (tempfile::TempDir, PathBuf) {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path().join("project");
        std::fs::create_dir_all(root.join("clip/frames")).unwrap();
        std::fs::write(root.join("clip/clip.toml"), "x").unwrap();
        std::fs::write(root.join("clip/frames/000000.png"), "x").unwrap();
        std::fs::write(tmp.path().join("secret.txt"), "secret").unwrap();
        let root = root.canonicalize().unwrap();
        (tmp, root)
    }

    #[test]
    fn plain_paths_resolve_inside_the_folder() {
        let (_t, root) = tree();
        assert_eq!(
            resolve_in(&root, "clip/clip.toml").unwrap(),
            root.join("clip/clip.toml")
        );
        assert_eq!(
            resolve_in(&root, "clip/frames/%30%30%30000.png").unwrap(),
            root.join("clip/frames/000000.png")
        );
        assert_eq!(resolve_in(&root, "clip/nope"), Err(Refusal::NotFound));
        // A folder is not a file.
        assert_eq!(resolve_in(&root, "clip"), Err(Refusal::NotFound));
    }

    #[test]
    fn escapes_are_refused() {
        let (_t, root) = tree();
        for bad in [
            "../secret.txt",
            "clip/../../secret.txt",
            "%2e%2e/secret.txt",
            "%2E%2E/secret.txt",
            ".%2e/secret.txt",
            "clip/%2e%2e/%2e%2e/secret.txt",
            "..%2fsecret.txt",
            "clip%2f..%2f..%2fsecret.txt",
            "..%5csecret.txt",
            "..\\secret.txt",
            "/etc/passwd",
            "%2fetc/passwd",
            "./clip/clip.toml",
            "C:/Windows",
            "clip/%00",
        ] {
            match resolve_in(&root, bad) {
                Err(Refusal::Forbidden(_)) => {}
                other => panic!("{bad:?} gave {other:?}"),
            }
        }
        assert!(matches!(
            resolve_in(&root, "%zz"),
            Err(Refusal::BadRequest(_))
        ));
    }

    #[cfg(unix)]
    #[test]
    fn symlinks_out_of_the_folder_are_refused() {
        let (t, root) = tree();
        std::os::unix::fs::symlink(t.path().join("secret.txt"), root.join("link.txt")).unwrap();
        std::os::unix::fs::symlink(t.path(), root.join("up")).unwrap();
        assert!(matches!(
            resolve_in(&root, "link.txt"),
            Err(Refusal::Forbidden(_))
        ));
        assert!(matches!(
            resolve_in(&root, "up/secret.txt"),
            Err(Refusal::Forbidden(_))
        ));
        // A link that stays inside is fine.
        std::os::unix::fs::symlink(root.join("clip/clip.toml"), root.join("inside.toml")).unwrap();
        assert!(resolve_in(&root, "inside.toml").is_ok());
    }

    #[test]
    fn a_missing_bundle_names_the_build_command() {
        let tmp = tempfile::tempdir().unwrap();
        let e = find_web_dir(Some(tmp.path())).unwrap_err().to_string();
        assert!(e.contains(BUILD_COMMAND), "{e}");
        assert!(e.contains(&tmp.path().display().to_string()), "{e}");
    }
}
