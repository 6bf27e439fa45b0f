//! The web studio end to end: `meshmimic serve` refuses every path outside the project
//! (always run: plain HTTP from Rust), and, with `MESHMIMIC_WEB=1` (.ci/run sets it after
//! building web/dist with web/build.sh and installing Chromium and playwright-core), the
//! studio runs in headless Chromium on the demo project: it renders the first clip like
//! screenshots/web.png, solves it in the page, and scrubs.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "test code: a failure is a test failure"
)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_meshmimic")
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A running `meshmimic serve`, killed on drop.
struct Serve {
    child: Child,
    addr: SocketAddr,
}

impl Drop for Serve {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts `meshmimic serve ARGS --port 0` and reads the address it prints.
fn serve(args: &[&str], envs: &[(&str, &Path)]) -> Serve {
    let mut cmd = Command::new(bin());
    cmd.arg("serve")
        .args(args)
        .args(["--port", "0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit());
    for (k, v) in envs {
        cmd.env(k, v);
    }
    let mut child = cmd.spawn().expect("start meshmimic serve");
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .unwrap_or_else(|| panic!("no address in {line:?}"));
    let addr = url
        .trim_start_matches("http://")
        .trim_end_matches('/')
        .parse()
        .unwrap();
    Serve { child, addr }
}

/// One raw HTTP/1.1 request (the path is sent as is: no client normalises `..` away).
fn http(addr: SocketAddr, method: &str, path: &str, body: &str) -> (u16, String) {
    http_with(addr, method, path, &[("Host", &addr.to_string())], body)
}

/// [`http`] with the given headers (`Host` among them, or not) instead of the usual ones.
fn http_with(
    addr: SocketAddr,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: &str,
) -> (u16, String) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    let mut head = format!("{method} {path} HTTP/1.1\r\n");
    for (k, v) in headers {
        head.push_str(&format!("{k}: {v}\r\n"));
    }
    head.push_str(&format!(
        "Connection: close\r\nContent-Length: {}\r\n\r\n",
        body.len()
    ));
    s.write_all(head.as_bytes()).unwrap();
    s.write_all(body.as_bytes()).unwrap();
    read_response(s)
}

/// Status and body of the response on `s`.
fn read_response(mut s: TcpStream) -> (u16, String) {
    let mut out = Vec::new();
    s.read_to_end(&mut out).unwrap();
    let text = String::from_utf8_lossy(&out).into_owned();
    let status = text
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or_else(|| panic!("no status line in {text:?}"));
    let body = text.split_once("\r\n\r\n").map_or("", |b| b.1).to_string();
    (status, body)
}

/// A project folder with one (tiny, fake) clip, a secret beside it, and a web folder.
fn fake_project(tmp: &Path) -> (PathBuf, PathBuf) {
    let root = tmp.join("project");
    std::fs::create_dir_all(root.join("clip/frames")).unwrap();
    std::fs::write(root.join("clip/clip.toml"), "format = \"x\"\n").unwrap();
    std::fs::write(root.join("clip/frames/000000.png"), "png").unwrap();
    std::fs::write(tmp.join("secret.txt"), "the secret").unwrap();
    let mut project = meshmimic_core::project::Project::new();
    let file = root.join("p.mmproj.json");
    project.add_clip(&file, "clip", &root.join("clip"));
    project.save(&file).unwrap();
    let web = tmp.join("web");
    std::fs::create_dir_all(&web).unwrap();
    std::fs::write(web.join("index.html"), "<html>studio</html>").unwrap();
    #[cfg(unix)]
    std::os::unix::fs::symlink(tmp.join("secret.txt"), root.join("clip/link.txt")).unwrap();
    (file, web)
}

#[test]
fn serve_refuses_every_path_outside_the_project() {
    let tmp = tempfile::tempdir().unwrap();
    let (file, web) = fake_project(tmp.path());
    let s = serve(
        &[file.to_str().unwrap(), "--web-dir", web.to_str().unwrap()],
        &[],
    );
    // What it should serve.
    let (code, body) = http(s.addr, "GET", "/", "");
    assert_eq!((code, body.as_str()), (200, "<html>studio</html>"));
    let (code, body) = http(s.addr, "GET", "/project/clip/clip.toml", "");
    assert_eq!((code, body.as_str()), (200, "format = \"x\"\n"));
    let (code, body) = http(s.addr, "GET", "/api/manifest", "");
    assert_eq!(code, 200, "{body}");
    let m: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert_eq!(m["project_file"], "p.mmproj.json");
    assert_eq!(m["allow_edits"], false);
    assert_eq!(
        m["clips"]["clip"],
        serde_json::json!(["clip.toml", "frames/000000.png", "link.txt"])
    );
    // What it must not.
    for path in [
        "/project/../secret.txt",
        "/project/clip/../../secret.txt",
        "/project/%2e%2e/secret.txt",
        "/project/%2E%2E/secret.txt",
        "/project/clip/%2e%2e%2f%2e%2e%2fsecret.txt",
        "/project/..%2fsecret.txt",
        "/project/..%5csecret.txt",
        "/project/..\\secret.txt",
        "/project//etc/passwd",
        "/project/%2fetc%2fpasswd",
        "/project/clip/link.txt",
        "/../secret.txt",
        "/%2e%2e/secret.txt",
    ] {
        let (code, body) = http(s.addr, "GET", path, "");
        assert_eq!(code, 403, "{path}: {code} {body}");
        assert!(body.contains("forbidden"), "{path}: {body}");
        assert!(!body.contains("the secret"), "{path}: {body}");
    }
    // An absolute URL path outside the routes, and a missing file: 404 without a leak.
    let tmp_abs = tmp.path().join("secret.txt");
    let (code, body) = http(s.addr, "GET", tmp_abs.to_str().unwrap(), "");
    assert_eq!(code, 404, "{body}");
    let (code, _) = http(s.addr, "GET", "/project/clip/nothing.npz", "");
    assert_eq!(code, 404);
    // Read-only: the project cannot be posted back.
    let before = std::fs::read_to_string(&file).unwrap();
    let (code, body) = http(s.addr, "POST", "/api/project", &before);
    assert_eq!(code, 403, "{body}");
    assert!(body.contains("--allow-edits"), "{body}");
}

#[test]
fn serve_with_allow_edits_saves_a_valid_project_and_refuses_an_invalid_one() {
    let tmp = tempfile::tempdir().unwrap();
    let (file, web) = fake_project(tmp.path());
    let s = serve(
        &[
            file.to_str().unwrap(),
            "--web-dir",
            web.to_str().unwrap(),
            "--allow-edits",
        ],
        &[],
    );
    let mut project = meshmimic_core::project::Project::load(&file).unwrap();
    project.clips[0].notes = "edited in the browser".into();
    let text = project.to_json(&file).unwrap();
    let (code, body) = post(&s, &text);
    assert_eq!(code, 200, "{body}");
    let back = meshmimic_core::project::Project::load(&file).unwrap();
    assert_eq!(back.clips[0].notes, "edited in the browser");
    assert!(tmp.path().join("project/p.mmproj.json.bak").exists());
    let (code, body) = post(&s, "{\"version\": 99}");
    assert_eq!(code, 400, "{body}");
    assert_eq!(
        meshmimic_core::project::Project::load(&file).unwrap().clips[0].notes,
        "edited in the browser"
    );
}

/// This launch's token, read from the manifest as the studio page reads it.
fn token(s: &Serve) -> String {
    let (code, body) = http(s.addr, "GET", "/api/manifest", "");
    assert_eq!(code, 200, "{body}");
    let m: serde_json::Value = serde_json::from_str(&body).unwrap();
    m["token"].as_str().unwrap().to_string()
}

/// A POST of the project as the served studio page sends it.
fn post(s: &Serve, body: &str) -> (u16, String) {
    let host = s.addr.to_string();
    let origin = format!("http://{host}");
    let token = token(s);
    http_with(
        s.addr,
        "POST",
        "/api/project",
        &[
            ("Host", &host),
            ("Origin", &origin),
            ("Content-Type", "application/json"),
            ("X-MeshMimic-Token", &token),
        ],
        body,
    )
}

/// Threads of process `pid` (Linux).
fn threads(pid: u32) -> Option<usize> {
    Some(std::fs::read_dir(format!("/proc/{pid}/task")).ok()?.count())
}

#[test]
fn serve_refuses_hostile_pages_and_holds_many_clients() {
    let tmp = tempfile::tempdir().unwrap();
    let (file, web) = fake_project(tmp.path());
    let s = serve(
        &[
            file.to_str().unwrap(),
            "--web-dir",
            web.to_str().unwrap(),
            "--allow-edits",
            "--client-timeout",
            "0.5",
        ],
        &[],
    );
    let host = s.addr.to_string();
    let saved = std::fs::read(&file).unwrap();
    let unchanged = |what: &str| {
        assert_eq!(
            std::fs::read(&file).unwrap(),
            saved,
            "{what} changed the project"
        );
    };
    let token = token(&s);
    assert_eq!(token.len(), 32, "{token}");

    // The request any web page can send without a preflight: another origin, text/plain,
    // no token. It once replaced the project with an empty one.
    let (code, body) = http_with(
        s.addr,
        "POST",
        "/api/project",
        &[
            ("Host", &host),
            ("Origin", "http://evil.example"),
            ("Content-Type", "text/plain"),
        ],
        "{\"garbage\": true}",
    );
    assert_eq!(code, 403, "{body}");
    assert!(body.contains("evil.example"), "{body}");
    unchanged("a cross-origin text/plain POST");
    // Another origin even with the token (it cannot read it, but say it could).
    let (code, body) = http_with(
        s.addr,
        "POST",
        "/api/project",
        &[
            ("Host", &host),
            ("Origin", "http://evil.example"),
            ("Content-Type", "application/json"),
            ("X-MeshMimic-Token", &token),
        ],
        &String::from_utf8_lossy(&saved),
    );
    assert_eq!(code, 403, "{body}");
    unchanged("a cross-origin POST with the token");
    // Same origin, no token or a wrong one; the right token but text/plain.
    for (tok, ctype, want) in [
        (None, "application/json", 403),
        (
            Some("0123456789abcdef0123456789abcdef"),
            "application/json",
            403,
        ),
        (Some(token.as_str()), "text/plain", 415),
    ] {
        let mut h = vec![("Host", host.as_str()), ("Content-Type", ctype)];
        if let Some(t) = tok {
            h.push(("X-MeshMimic-Token", t));
        }
        let (code, body) = http_with(
            s.addr,
            "POST",
            "/api/project",
            &h,
            &String::from_utf8_lossy(&saved),
        );
        assert_eq!(code, want, "{tok:?} {ctype}: {body}");
        unchanged("a POST without the token or as text/plain");
    }
    // DNS rebinding: a page on evil.example re-bound to 127.0.0.1 sends its own Host.
    for path in ["/api/manifest", "/project/clip/clip.toml", "/"] {
        let (code, body) = http_with(s.addr, "GET", path, &[("Host", "evil.example")], "");
        assert_eq!(code, 421, "{path}: {body}");
        assert!(!body.contains(&token) && !body.contains("format"), "{body}");
    }
    let (code, _) = http_with(s.addr, "GET", "/api/manifest", &[], "");
    assert_eq!(code, 400, "no Host");
    let (code, _) = http_with(
        s.addr,
        "GET",
        "/api/manifest",
        &[("Host", "localhost:1")],
        "",
    );
    assert_eq!(code, 200, "localhost");

    // With the token, a project that is not one, or that drops clips: refused, not saved.
    for (bad, want, needle) in [
        ("{\"garbage\": true}", 400, "garbage"),
        ("{\"version\": 1}", 400, "clips"),
        ("{\"clips\": []}", 400, "version"),
        (
            "{\"version\": 1, \"clips\": [], \"extra\": 1}",
            400,
            "extra",
        ),
        ("{\"version\": 1, \"clips\": []}", 409, "\"clip\""),
        ("[]", 400, "object"),
    ] {
        let (code, body) = post(&s, bad);
        assert_eq!(code, want, "{bad}: {body}");
        assert!(body.contains(needle), "{bad}: {body}");
        unchanged(bad);
    }
    // Saves keep more than one generation.
    let mut p = meshmimic_core::project::Project::load(&file).unwrap();
    for note in ["first", "second", "third"] {
        p.clips[0].notes = note.into();
        let (code, body) = post(&s, &p.to_json(&file).unwrap());
        assert_eq!(code, 200, "{body}");
    }
    let load = |f: &Path| {
        meshmimic_core::project::Project::load(f).unwrap().clips[0]
            .notes
            .clone()
    };
    let dir = tmp.path().join("project");
    assert_eq!(load(&file), "third");
    assert_eq!(load(&dir.join("p.mmproj.json.bak")), "second");
    assert_eq!(load(&dir.join("p.mmproj.json.bak.1")), "first");
    assert_eq!(load(&dir.join("p.mmproj.json.bak.2")), "");

    // A body over the limit is refused unread.
    let mut c = TcpStream::connect(s.addr).unwrap();
    c.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    write!(
        c,
        "POST /api/project HTTP/1.1\r\nHost: {host}\r\nContent-Type: application/json\r\nX-MeshMimic-Token: {token}\r\nContent-Length: 300000000\r\n\r\n{{"
    )
    .unwrap();
    let (code, body) = read_response(c);
    assert_eq!(code, 413, "{body}");

    // A slow client is answered 408 and dropped after --client-timeout.
    let t0 = std::time::Instant::now();
    let mut c = TcpStream::connect(s.addr).unwrap();
    c.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    write!(c, "GET /api/manifest HTTP/1.1\r\nHost: {host}\r\n").unwrap();
    let (code, _) = read_response(c);
    assert_eq!(code, 408);
    assert!(t0.elapsed() < Duration::from_secs(5), "{:?}", t0.elapsed());

    // Idle connections do not grow the server's threads (a thread per connection once).
    let pid = s.child.id();
    let before = threads(pid);
    let idle: Vec<TcpStream> = (0..100)
        .map(|_| TcpStream::connect(s.addr).unwrap())
        .collect();
    std::thread::sleep(Duration::from_millis(200));
    let during = threads(pid);
    if let (Some(b), Some(d)) = (before, during) {
        assert!(d <= b + 1, "threads {b} → {d} with 100 idle connections");
    }
    drop(idle);

    // 200 concurrent requests, all answered.
    let barrier = std::sync::Arc::new(std::sync::Barrier::new(200));
    let addr = s.addr;
    let handles: Vec<_> = (0..200)
        .map(|i| {
            let barrier = barrier.clone();
            std::thread::spawn(move || {
                barrier.wait();
                let path = if i % 2 == 0 {
                    "/api/manifest"
                } else {
                    "/project/clip/clip.toml"
                };
                http(addr, "GET", path, "").0
            })
        })
        .collect();
    let codes: Vec<u16> = handles.into_iter().map(|h| h.join().unwrap()).collect();
    assert!(codes.iter().all(|&c| c == 200), "{codes:?}");
}

#[test]
fn serve_without_a_web_bundle_says_how_to_build_it() {
    let tmp = tempfile::tempdir().unwrap();
    let (file, _) = fake_project(tmp.path());
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let out = Command::new(bin())
        .args(["serve", file.to_str().unwrap(), "--port", "0", "--web-dir"])
        .arg(&empty)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("web/build.sh"), "{err}");
    assert!(err.contains("index.html"), "{err}");
}

/// Fraction of pixels whose largest channel difference exceeds `tol`.
fn differing(a: &image::RgbaImage, b: &image::RgbaImage, tol: u8) -> f64 {
    assert_eq!(a.dimensions(), b.dimensions());
    let n = a
        .pixels()
        .zip(b.pixels())
        .filter(|(p, q)| {
            p.0.iter()
                .zip(q.0.iter())
                .any(|(x, y)| x.abs_diff(*y) > tol)
        })
        .count();
    n as f64 / f64::from(a.width() * a.height())
}

#[test]
fn web_studio_renders_solves_and_scrubs_the_demo_in_chromium() {
    if std::env::var_os("MESHMIMIC_WEB").is_none() {
        eprintln!(
            "skipped: set MESHMIMIC_WEB=1 (needs web/dist from web/build.sh, Debian's chromium and npm install in web/e2e)"
        );
        return;
    }
    let dist = repo().join("web/dist");
    assert!(
        dist.join("index.html").is_file(),
        "no web/dist: run web/build.sh first"
    );
    // The demo project at a small size (the same eight scenes `meshmimic` opens).
    let tmp = tempfile::tempdir().unwrap();
    let demo = tmp.path().join("demo");
    let out = Command::new(bin())
        .args(["project", "demo", "--dir"])
        .arg(&demo)
        .args(["--depth-size", "96x72", "--image-size", "192x144"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // No PROJECT: the demo project from MESHMIMIC_DEMO_DIR.
    let s = serve(
        &["--web-dir", dist.to_str().unwrap()],
        &[("MESHMIMIC_DEMO_DIR", &demo)],
    );
    let shots = tmp.path().join("shots");
    std::fs::create_dir_all(&shots).unwrap();
    let out = Command::new("node")
        .arg(repo().join("web/e2e/drive.mjs"))
        .arg(format!("http://{}/", s.addr))
        .arg(&shots)
        .arg("400")
        .output()
        .expect("run node web/e2e/drive.mjs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let line = stdout.lines().last().unwrap_or("");
    let r: serde_json::Value = serde_json::from_str(line)
        .unwrap_or_else(|e| panic!("drive.mjs printed no JSON ({e}): {stdout}\n{stderr}"));
    let logs = r["logs"].as_array().cloned().unwrap_or_default();
    let logs: Vec<&str> = logs.iter().filter_map(|l| l.as_str()).collect();
    eprintln!("browser: {r}");
    assert!(r["error"].is_null(), "{}\n{}", r["error"], logs.join("\n"));
    assert!(
        !logs
            .iter()
            .any(|l| l.contains("panicked") || l.starts_with("pageerror")),
        "{}",
        logs.join("\n")
    );
    // rayon ran (on the page's one thread) instead of panicking.
    assert!(
        logs.iter().any(|l| l.contains("rayon runs on")),
        "{}",
        logs.join("\n")
    );
    let solved = r["solved_title"].as_str().unwrap();
    assert!(
        solved.contains("walk1") && solved.contains("frame 0/") && solved.ends_with("solved"),
        "{solved}"
    );
    // The screenshots show the clip's RGB frames, not the depth fallback.
    let shot_title = r["shot_title"].as_str().unwrap();
    assert!(
        shot_title.contains("frame 0/") && shot_title.contains("(video)"),
        "the video panel at the first screenshot: {shot_title}\n{}",
        logs.join("\n")
    );
    let scrubbed = r["scrubbed_title"].as_str().unwrap();
    assert!(
        scrubbed.contains("frame 15/") && scrubbed.contains("(video)"),
        "scrubbing: {scrubbed}\n{}",
        logs.join("\n")
    );
    eprintln!(
        "first frame in {} ms, solved in {} ms; {} long tasks (over 50 ms), {} ms in all, \
         the longest {} ms; {}; after the solve (scrubbing, painting alone) {} long tasks, \
         the longest {} ms",
        r["first_frame_ms"],
        r["solved_ms"],
        r["long_tasks"],
        r["long_task_total_ms"],
        r["longest_task_ms"],
        r["longest_step"],
        r["idle_long_tasks"],
        r["idle_longest_task_ms"]
    );

    let shot = image::open(shots.join("web.png")).unwrap().to_rgba8();
    let scrubbed_shot = image::open(shots.join("web_scrubbed.png"))
        .unwrap()
        .to_rgba8();
    let moved = differing(&shot, &scrubbed_shot, 24);
    assert!(
        moved > 0.002,
        "scrubbing changed only {moved:.4} of the pixels"
    );
    let reference = repo().join("screenshots/web.png");
    if std::env::var_os("UPDATE_SNAPSHOTS").is_some() {
        std::fs::copy(shots.join("web.png"), &reference).unwrap();
        return;
    }
    let want = image::open(&reference)
        .unwrap_or_else(|e| {
            panic!(
                "{}: {e} (UPDATE_SNAPSHOTS=1 writes it)",
                reference.display()
            )
        })
        .to_rgba8();
    // 1 %: software rendering differs a little between runs; a canvas that did not render,
    // a missing panel or the depth fallback in the video panel (3.5 % of the page) differs
    // by more.
    let off = differing(&shot, &want, 24);
    if off > 0.01 {
        let kept = repo().join("screenshots/web.new.png");
        std::fs::copy(shots.join("web.png"), &kept).unwrap();
        panic!(
            "{off:.4} of the pixels differ from {} (the new one is {})",
            reference.display(),
            kept.display()
        );
    }
}
