//! `meshmimic serve`: the web studio's HTTP server. It serves the web bundle (`web/dist`,
//! built by `web/build.sh`), a JSON manifest of the project, and the files inside the
//! project's folder; with `--allow-edits` it also takes the project file back (POST).
//!
//! Routes:
//! * `GET /`, `GET /<file>`: the web bundle;
//! * `GET /api/manifest`: `{"project_file", "allow_edits", "clips": {folder: [files]}}`;
//! * `GET /project/<path>`: a file inside the project folder;
//! * `POST /api/project`: the project JSON, checked and saved atomically (core's
//!   `Project::save`, which keeps a `.bak`); 403 unless `--allow-edits`.
//!
//! Nothing outside the project folder (or the bundle folder) is ever served: a request
//! path with `..` or `.` segments, a backslash, an encoded slash or backslash (`%2f`,
//! `%5c`), a NUL, a drive prefix or an absolute path is refused (403) before it touches the
//! file system, and what is left is canonicalised (symlinks resolved) and must still lie
//! inside the folder (403 otherwise).
//!
//! HTTP is tiny_http's (a small, synchronous, long-kept server crate): parsing requests
//! by hand is where path and header bugs live, and an async stack would be far more code
//! for a loopback tool. One thread per request, so frames load in parallel.

use anyhow::Context;
use meshmimic_core::bundle::slash_path;
use meshmimic_core::project::Project;
use std::collections::BTreeMap;
use std::io::Read;
use std::net::{IpAddr, SocketAddr};
use std::path::{Component, Path, PathBuf};
use std::sync::Arc;

/// The command that builds the web bundle (named in errors).
pub const BUILD_COMMAND: &str = "web/build.sh";

/// The largest project file a POST may carry.
const MAX_PROJECT_BYTES: usize = 64 << 20;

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
        Ok(serde_json::to_string(&serde_json::json!({
            "project_file": self.project_name,
            "allow_edits": self.allow_edits,
            "clips": clips,
        }))?)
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

fn header(k: &str, v: &str) -> tiny_http::Header {
    tiny_http::Header::from_bytes(k.as_bytes(), v.as_bytes())
        .unwrap_or_else(|_| panic!("bad header {k}: {v}"))
}

fn text(status: u16, body: String) -> tiny_http::Response<std::io::Cursor<Vec<u8>>> {
    tiny_http::Response::from_string(body)
        .with_status_code(status)
        .with_header(header("Content-Type", "text/plain; charset=utf-8"))
}

fn refused(r: Refusal, url: &str) -> tiny_http::Response<std::io::Cursor<Vec<u8>>> {
    match r {
        Refusal::Forbidden(why) => text(403, format!("403 forbidden: {url}: {why}\n")),
        Refusal::NotFound => text(404, format!("404 not found: {url}\n")),
        Refusal::BadRequest(why) => text(400, format!("400 bad request: {url}: {why}\n")),
    }
}

fn send_file(req: tiny_http::Request, path: &Path, url: &str) {
    match std::fs::File::open(path) {
        Ok(f) => {
            // `no-store`: the studio fetches frame 0 twice (with the clip, for its size;
            // then for the video panel), and with a cacheable (`no-cache`) response
            // headless Chromium at times never finished the second fetch, so the video
            // panel stayed on the depth fallback (3 runs in 3 of web/e2e/drive.mjs; 0 in
            // 3 with `no-store`). Files are read from disk on every request anyway.
            let resp = tiny_http::Response::from_file(f)
                .with_header(header("Content-Type", content_type(path)))
                .with_header(header("Cache-Control", "no-store"));
            let _ = req.respond(resp);
        }
        Err(_) => {
            let _ = req.respond(refused(Refusal::NotFound, url));
        }
    }
}

fn handle(state: &State, mut req: tiny_http::Request) {
    let url = req.url().to_string();
    let path = url.split(['?', '#']).next().unwrap_or("").to_string();
    let method = req.method().clone();
    match (&method, path.as_str()) {
        (tiny_http::Method::Get | tiny_http::Method::Head, "/api/manifest") => {
            let resp = match state.manifest() {
                Ok(m) => tiny_http::Response::from_string(m)
                    .with_header(header("Content-Type", "application/json"))
                    .with_header(header("Cache-Control", "no-cache")),
                Err(e) => text(500, format!("500: the project could not be read: {e:#}\n")),
            };
            let _ = req.respond(resp);
        }
        (tiny_http::Method::Post, "/api/project") => {
            let resp = post_project(state, &mut req);
            let _ = req.respond(resp);
        }
        (tiny_http::Method::Get | tiny_http::Method::Head, p) => {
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
            match resolve_in(root, rel) {
                Ok(file) => send_file(req, &file, &url),
                Err(r) => {
                    let _ = req.respond(refused(r, &url));
                }
            }
        }
        _ => {
            let _ = req.respond(text(
                405,
                format!("405 method not allowed: {method} {url}\n"),
            ));
        }
    }
}

fn post_project(
    state: &State,
    req: &mut tiny_http::Request,
) -> tiny_http::Response<std::io::Cursor<Vec<u8>>> {
    if !state.allow_edits {
        return text(
            403,
            "403 forbidden: this server is read-only; start `meshmimic serve` with --allow-edits to save edits\n"
                .into(),
        );
    }
    let mut body = Vec::new();
    let mut reader = req.as_reader().take(MAX_PROJECT_BYTES as u64 + 1);
    if let Err(e) = reader.read_to_end(&mut body) {
        return text(400, format!("400: reading the request body: {e}\n"));
    }
    if body.len() > MAX_PROJECT_BYTES {
        return text(
            413,
            format!("413: the project is over {MAX_PROJECT_BYTES} bytes\n"),
        );
    }
    let Ok(body) = String::from_utf8(body) else {
        return text(400, "400: the project is not UTF-8\n".into());
    };
    let project = match Project::from_json(&body, &state.project_file) {
        Ok(p) => p,
        Err(e) => return text(400, format!("400: not a valid project: {e}\n")),
    };
    match project.save(&state.project_file) {
        Ok(()) => text(200, format!("saved {}\n", state.project_name)),
        Err(e) => text(500, format!("500: saving failed: {e}\n")),
    }
}

/// A bound server (call [`Server::run`] to answer requests).
pub struct Server {
    http: tiny_http::Server,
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
        let http = tiny_http::Server::http(addr)
            .map_err(|e| anyhow::anyhow!("cannot listen on {addr}: {e}"))?;
        Ok(Self {
            http,
            state: Arc::new(State {
                project_file,
                project_name,
                root,
                web_dir,
                allow_edits: opts.allow_edits,
            }),
        })
    }

    /// The address it listens on (the real port when 0 was asked for).
    pub fn addr(&self) -> Option<SocketAddr> {
        self.http.server_addr().to_ip()
    }

    pub fn web_dir(&self) -> &Path {
        &self.state.web_dir
    }

    /// Answers requests until the process ends.
    pub fn run(self) {
        for req in self.http.incoming_requests() {
            let state = self.state.clone();
            std::thread::spawn(move || handle(&state, req));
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
