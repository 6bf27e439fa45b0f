//! The studio in the browser (wasm32): started on the page's canvas by `web/index.html`,
//! with the project and its clip bundles fetched from `meshmimic serve`:
//!
//! * `api/manifest`: the project file's name, whether edits may be posted back, and each
//!   clip folder's files (bundle-relative paths);
//! * `project/<path>`: a file inside the project folder (the project file, bundle files,
//!   frames);
//! * `POST api/project`: the project file, saved by the server (`--allow-edits` only).
//!
//! The solvers run on the UI thread within a per-frame budget (see [`super::worker`]). The
//! page title reports the state, which the end-to-end test reads:
//! `MeshMimic Studio — <clip> — frame <t>/<n> (<what the video panel shows>) — <stage>`,
//! the panel showing `video`, `loading video` or `depth`.

use super::StudioApp;
use meshmimic_core::bundle::{BundleFiles, Clip, read_bundle_from_files, slash_path};
use meshmimic_core::project::Project;
use std::cell::RefCell;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;
use wasm_bindgen_futures::JsFuture;

/// What `api/manifest` returns.
#[derive(serde::Deserialize, Default, Clone)]
struct Manifest {
    project_file: String,
    allow_edits: bool,
    /// Clip folder (project-relative, `/`-separated) → its files.
    clips: BTreeMap<String, Vec<String>>,
    /// The server's per-launch token, which a POST of the project must carry (only with
    /// `--allow-edits`; another origin cannot read the manifest, so it cannot either).
    #[serde(default)]
    token: String,
}

enum Fetch {
    Loading,
    Ready(BundleFiles),
    Failed(String),
}

thread_local! {
    static MANIFEST: RefCell<Manifest> = RefCell::new(Manifest::default());
    static CLIPS: RefCell<HashMap<String, Fetch>> = RefCell::new(HashMap::new());
    static TITLE: RefCell<String> = const { RefCell::new(String::new()) };
}

/// The URL of a file in the project folder.
pub fn project_url(path: &Path) -> String {
    let parts: Vec<String> = slash_path(path)
        .split('/')
        .map(|s| js_sys::encode_uri_component(s).into())
        .collect();
    format!("project/{}", parts.join("/"))
}

fn js_err(e: JsValue) -> String {
    e.as_string()
        .or_else(|| js_sys::JSON::stringify(&e).ok().and_then(|s| s.as_string()))
        .unwrap_or_else(|| format!("{e:?}"))
}

/// GETs `url`: `Ok(None)` for a 404.
pub async fn fetch_bytes(url: &str) -> Result<Option<Vec<u8>>, String> {
    fetch_bytes_within(url, None).await
}

/// [`fetch_bytes`], aborted with an error when it has not finished after `timeout_ms`
/// (a request can hang without failing; the caller may try again).
pub async fn fetch_bytes_within(
    url: &str,
    timeout_ms: Option<i32>,
) -> Result<Option<Vec<u8>>, String> {
    let window = web_sys::window().ok_or("no window")?;
    let Some(ms) = timeout_ms else {
        return fetch_response(&window, url, None).await;
    };
    let ctrl = web_sys::AbortController::new().map_err(js_err)?;
    let signal = ctrl.signal();
    let abort = Closure::once(move || ctrl.abort());
    let timer = window
        .set_timeout_with_callback_and_timeout_and_arguments_0(abort.as_ref().unchecked_ref(), ms)
        .map_err(js_err)?;
    let got = fetch_response(&window, url, Some(&signal)).await;
    window.clear_timeout_with_handle(timer);
    drop(abort);
    got.map_err(|e| {
        if signal.aborted() {
            format!("GET {url}: no answer within {ms} ms")
        } else {
            e
        }
    })
}

async fn fetch_response(
    window: &web_sys::Window,
    url: &str,
    signal: Option<&web_sys::AbortSignal>,
) -> Result<Option<Vec<u8>>, String> {
    let init = web_sys::RequestInit::new();
    init.set_signal(signal);
    let resp = JsFuture::from(window.fetch_with_str_and_init(url, &init))
        .await
        .map_err(js_err)?;
    let resp: web_sys::Response = resp.dyn_into().map_err(js_err)?;
    if resp.status() == 404 {
        return Ok(None);
    }
    if !resp.ok() {
        return Err(format!("GET {url}: HTTP {}", resp.status()));
    }
    let buf = JsFuture::from(resp.array_buffer().map_err(js_err)?)
        .await
        .map_err(js_err)?;
    Ok(Some(js_sys::Uint8Array::new(&buf).to_vec()))
}

async fn fetch_required(url: &str) -> Result<Vec<u8>, String> {
    fetch_bytes(url)
        .await?
        .ok_or_else(|| format!("GET {url}: not found (404)"))
}

/// The clip bundle in `dir` (project-relative): `None` while it is being fetched (the
/// first call starts that and repaints `ctx` when it is done).
pub fn clip_bundle(dir: &Path, ctx: Option<eframe::egui::Context>) -> Option<Result<Clip, String>> {
    let key = slash_path(dir);
    let taken = CLIPS.with(|c| {
        let mut c = c.borrow_mut();
        match c.get(&key) {
            None => {
                c.insert(key.clone(), Fetch::Loading);
                None
            }
            Some(Fetch::Loading) => Some(None),
            Some(_) => c.remove(&key).map(Some),
        }
    });
    match taken {
        // Just started: fetch it.
        None => {
            let dir = dir.to_path_buf();
            wasm_bindgen_futures::spawn_local(async move {
                let t0 = web_time::Instant::now();
                let r = fetch_clip(&dir).await;
                let ms = t0.elapsed().as_secs_f64() * 1e3;
                match &r {
                    Ok(f) => log(&format!(
                        "meshmimic: fetched {} ({} files, {:.1} MB) in {ms:.0} ms",
                        dir.display(),
                        f.contents.len(),
                        f.contents.values().map(Vec::len).sum::<usize>() as f64 / 1e6
                    )),
                    Err(e) => log(&format!("meshmimic: {e}")),
                }
                let key = slash_path(&dir);
                CLIPS.with(|c| {
                    c.borrow_mut().insert(
                        key,
                        match r {
                            Ok(f) => Fetch::Ready(f),
                            Err(e) => Fetch::Failed(e),
                        },
                    )
                });
                if let Some(ctx) = ctx {
                    ctx.request_repaint();
                }
            });
            None
        }
        Some(None) => None,
        Some(Some(Fetch::Ready(files))) => Some(
            read_bundle_from_files(dir, files)
                .map(|(c, _)| c)
                .map_err(|e| e.to_string()),
        ),
        Some(Some(Fetch::Failed(e))) => Some(Err(e)),
        Some(Some(Fetch::Loading)) => None,
    }
}

/// Whether the fetch started by [`clip_bundle`] has finished.
pub fn clip_arrived(dir: &Path) -> bool {
    let key = slash_path(dir);
    CLIPS.with(|c| {
        c.borrow()
            .get(&key)
            .is_some_and(|f| !matches!(f, Fetch::Loading))
    })
}

/// Fetches a clip folder's files: every file but the frames (only listed; the video
/// panel fetches them as the playhead needs them), and the first frame.
async fn fetch_clip(dir: &Path) -> Result<BundleFiles, String> {
    let key = slash_path(dir);
    let names = MANIFEST
        .with(|m| m.borrow().clips.get(&key).cloned())
        .ok_or_else(|| {
            format!("{key}: the server does not serve this clip folder (it must be inside the project folder)")
        })?;
    let mut files = BundleFiles::default();
    for n in names {
        let nested = n.contains('/');
        let first_frame = nested && (n.ends_with("/000000.png") || n.ends_with("/000000.jpg"));
        // Folders below the bundle (frames/, truth/) are only listed, but for frame 0.
        if nested && !first_frame {
            files.listed.insert(n);
            continue;
        }
        let url = project_url(&dir.join(&n));
        let bytes = fetch_required(&url).await?;
        files.contents.insert(n, bytes);
    }
    Ok(files)
}

/// Saves the project: POSTs it to the server when it allows edits, else offers it as a
/// download. Returns the status line.
pub fn save_project(path: &Path, text: String) -> String {
    let allow = MANIFEST.with(|m| m.borrow().allow_edits);
    let name = path.file_name().map_or_else(
        || "project.mmproj.json".into(),
        |n| n.to_string_lossy().into_owned(),
    );
    if allow {
        wasm_bindgen_futures::spawn_local(async move {
            match post_project(&text).await {
                Ok(()) => log("meshmimic: project saved by the server"),
                Err(e) => log(&format!("meshmimic: saving the project failed: {e}")),
            }
        });
        format!("saving {name} on the server")
    } else {
        match download(&name, &text) {
            Ok(()) => format!(
                "the server is read-only (start it with --allow-edits to save there): downloaded {name}"
            ),
            Err(e) => format!("download failed: {e}"),
        }
    }
}

async fn post_project(text: &str) -> Result<(), String> {
    let window = web_sys::window().ok_or("no window")?;
    let init = web_sys::RequestInit::new();
    init.set_method("POST");
    init.set_body(&JsValue::from_str(text));
    let headers = web_sys::Headers::new().map_err(js_err)?;
    headers
        .set("Content-Type", "application/json")
        .map_err(js_err)?;
    let token = MANIFEST.with(|m| m.borrow().token.clone());
    headers.set("X-MeshMimic-Token", &token).map_err(js_err)?;
    init.set_headers(&headers);
    let resp = JsFuture::from(window.fetch_with_str_and_init("api/project", &init))
        .await
        .map_err(js_err)?;
    let resp: web_sys::Response = resp.dyn_into().map_err(js_err)?;
    if resp.ok() {
        Ok(())
    } else {
        let body = match resp.text() {
            Ok(p) => JsFuture::from(p)
                .await
                .ok()
                .and_then(|v| v.as_string())
                .unwrap_or_default(),
            Err(_) => String::new(),
        };
        Err(format!("HTTP {}: {body}", resp.status()))
    }
}

/// Offers `text` as a file download (a Blob behind a clicked anchor).
fn download(name: &str, text: &str) -> Result<(), String> {
    let parts = js_sys::Array::of1(&JsValue::from_str(text));
    let opts = web_sys::BlobPropertyBag::new();
    opts.set_type("application/json");
    let blob = web_sys::Blob::new_with_str_sequence_and_options(&parts, &opts).map_err(js_err)?;
    let url = web_sys::Url::create_object_url_with_blob(&blob).map_err(js_err)?;
    let document = web_sys::window()
        .and_then(|w| w.document())
        .ok_or("no document")?;
    let a: web_sys::HtmlAnchorElement = document
        .create_element("a")
        .map_err(js_err)?
        .dyn_into()
        .map_err(|_| "not an anchor")?;
    a.set_href(&url);
    a.set_download(name);
    a.click();
    let _ = web_sys::Url::revoke_object_url(&url);
    Ok(())
}

fn log(s: &str) {
    web_sys::console::log_1(&JsValue::from_str(s));
}

/// A warning on the browser's console.
pub fn warn(s: &str) {
    web_sys::console::warn_1(&JsValue::from_str(&format!("meshmimic: {s}")));
}

/// Sets the page title to the studio's state (when it changed).
pub fn report(app: &StudioApp) {
    let clip = app
        .doc
        .project
        .clips
        .get(app.current)
        .map_or("", |c| &c.name);
    let frames = app.clip().map(|c| c.meta.frames);
    let state = if let Some(e) = &app.live.error {
        format!("error: {e}")
    } else if app.live.done_ms.is_some() {
        "solved".to_string()
    } else if frames.is_none() {
        "loading".to_string()
    } else {
        app.live.stage.map_or_else(
            || "solving".to_string(),
            |s| format!("{} {:.0}%", s.label(), app.live.fraction * 100.0),
        )
    };
    let title = match frames {
        Some(n) => format!(
            "MeshMimic Studio — {clip} — frame {}/{n} ({}) — {state}",
            app.playhead,
            app.cache
                .frames
                .status(app.playhead.min(n.saturating_sub(1)))
                .label()
        ),
        None => format!("MeshMimic Studio — {clip} — {state}"),
    };
    TITLE.with(|t| {
        if *t.borrow() != title {
            if let Some(d) = web_sys::window().and_then(|w| w.document()) {
                d.set_title(&title);
            }
            log(&format!("meshmimic: {title}"));
            *t.borrow_mut() = title;
        }
    });
}

/// Starts the studio on the page's `<canvas id="meshmimic_canvas">`.
pub fn start() {
    std::panic::set_hook(Box::new(|info| {
        web_sys::console::error_1(&JsValue::from_str(&format!("meshmimic panicked: {info}")));
    }));
    wasm_bindgen_futures::spawn_local(async {
        if let Err(e) = run().await {
            web_sys::console::error_1(&JsValue::from_str(&format!("meshmimic: {e}")));
            if let Some(d) = web_sys::window().and_then(|w| w.document()) {
                d.set_title(&format!("MeshMimic Studio — error: {e}"));
                if let Some(el) = d.get_element_by_id("meshmimic_status") {
                    el.set_text_content(Some(&format!("The studio could not start: {e}")));
                }
            }
        }
    });
}

async fn run() -> Result<(), String> {
    let t0 = web_time::Instant::now();
    let manifest: Manifest = serde_json::from_slice(&fetch_required("api/manifest").await?)
        .map_err(|e| format!("api/manifest: {e}"))?;
    let project_file = PathBuf::from(&manifest.project_file);
    let text = fetch_required(&project_url(&project_file)).await?;
    let text = String::from_utf8(text).map_err(|e| format!("{}: {e}", manifest.project_file))?;
    let project = Project::from_json(&text, &project_file).map_err(|e| e.to_string())?;
    MANIFEST.with(|m| *m.borrow_mut() = manifest);
    log(&format!(
        "meshmimic: project {} with {} clip(s) fetched in {:.0} ms",
        project_file.display(),
        project.clips.len(),
        t0.elapsed().as_secs_f64() * 1e3
    ));
    // rayon falls back to the current thread where it cannot start threads: check once.
    {
        use rayon::prelude::*;
        let s: u64 = (0..1000u64).into_par_iter().map(|x| x * 2).sum();
        log(&format!(
            "meshmimic: rayon runs on {} thread(s) (check sum {s})",
            rayon::current_num_threads()
        ));
    }
    let document = web_sys::window()
        .and_then(|w| w.document())
        .ok_or("no document")?;
    let canvas: web_sys::HtmlCanvasElement = document
        .get_element_by_id("meshmimic_canvas")
        .ok_or("the page has no <canvas id=\"meshmimic_canvas\">")?
        .dyn_into()
        .map_err(|_| "meshmimic_canvas is not a canvas")?;
    if let Some(el) = document.get_element_by_id("meshmimic_status") {
        el.remove();
    }
    eframe::WebRunner::new()
        .start(
            canvas,
            eframe::WebOptions::default(),
            Box::new(move |cc| Ok(Box::new(StudioApp::new(cc, project, Some(project_file))))),
        )
        .await
        .map_err(js_err)
}
