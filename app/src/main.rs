//! `meshmimic`: MeshMimic Studio — the studio GUI (no arguments, or `studio`) and the headless command line.

#[cfg(not(target_arch = "wasm32"))]
use meshmimic_app::cli;

#[cfg(not(target_arch = "wasm32"))]
use std::process::ExitCode;

/// The web studio: started by the page's JS glue (web/build.sh builds it).
#[cfg(target_arch = "wasm32")]
fn main() {
    meshmimic_app::studio::web::start();
}

#[cfg(not(target_arch = "wasm32"))]
fn main() -> ExitCode {
    match cli::run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line: the error and its causes.
            let mut msg = format!("error: {e}");
            for cause in e.chain().skip(1) {
                // Errors that already print their source are not repeated.
                let c = cause.to_string();
                if !msg.contains(&c) {
                    msg.push_str(&format!(": {c}"));
                }
            }
            eprintln!("{msg}");
            ExitCode::FAILURE
        }
    }
}
