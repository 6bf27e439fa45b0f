//! The inspector: weight sliders generated from the settings structs' field tables (with
//! reset and presets), the per-term loss curves, and the retarget's progress.

use super::live::Live;
use eframe::egui;
use egui_plot::{Legend, Line, Plot, PlotPoints};
use meshmimic_core::recon::settings::{FieldInfo, ReconSettings};
use meshmimic_core::recon::solver::Losses;
use meshmimic_core::retarget::RetargetSettings;
use meshmimic_core::run::RunSettings;

/// How a slider changed this frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SliderChange {
    /// A value changed (restart the solver live).
    pub changed: bool,
    /// The gesture ended (record one undo step).
    pub commit: bool,
}

impl SliderChange {
    fn merge(&mut self, o: SliderChange) {
        self.changed |= o.changed;
        self.commit |= o.commit;
    }
}

/// Named weight sets over the defaults.
pub const PRESETS: &[(&str, &[(&str, f64)])] = &[
    ("Default", &[]),
    (
        "Firm contacts",
        &[("lambda_contact", 8.0), ("lambda_foot_snap", 20.0)],
    ),
    ("Smooth motion", &[("lambda_smooth", 0.004)]),
    (
        "No penetration",
        &[("lambda_penetration", 3000.0), ("penetration_slack_m", 0.0)],
    ),
    ("Quick look", &[("max_iterations", 10.0)]),
];

fn slider(ui: &mut egui::Ui, f: &FieldInfo, value: &mut f64) -> SliderChange {
    let mut v = *value;
    let unit = if f.unit.is_empty() || f.unit == "1" {
        String::new()
    } else {
        format!(" {}", f.unit)
    };
    let r = ui
        .add(
            egui::Slider::new(&mut v, f.min..=f.max)
                .logarithmic(f.log)
                .text(f.name)
                .suffix(unit)
                .clamping(egui::SliderClamping::Never),
        )
        .on_hover_text(format!(
            "{} (default {})",
            f.meaning.replace('↔', "<->"),
            f.default
        ));
    let mut c = SliderChange::default();
    if r.changed() && v.is_finite() {
        *value = v;
        c.changed = true;
        // A keyboard or typed change has no drag to end: it commits at once.
        if !r.dragged() {
            c.commit = true;
        }
    }
    if r.drag_stopped() {
        c.commit = true;
    }
    c
}

fn fields_ui(
    ui: &mut egui::Ui,
    fields: &[FieldInfo],
    get: &dyn Fn(&str) -> f64,
    set: &mut dyn FnMut(&str, f64),
) -> SliderChange {
    let mut c = SliderChange::default();
    for f in fields {
        let mut v = get(f.name);
        let ch = slider(ui, f, &mut v);
        if ch.changed {
            set(f.name, v);
        }
        c.merge(ch);
    }
    c
}

/// The weights tab. `settings` is edited in place.
pub fn weights(ui: &mut egui::Ui, settings: &mut RunSettings) -> SliderChange {
    let mut c = SliderChange::default();
    ui.horizontal(|ui| {
        ui.label("Preset:");
        for (name, values) in PRESETS {
            if ui.button(*name).clicked() {
                let mut s = ReconSettings::default();
                for (k, v) in *values {
                    s.set(k, *v);
                }
                settings.recon = s;
                c.changed = true;
                c.commit = true;
            }
        }
    });
    egui::CollapsingHeader::new("Reconstruction (alignment + consistency)")
        .default_open(true)
        .show(ui, |ui| {
            if ui.button("Reset reconstruction weights").clicked() {
                settings.recon = ReconSettings::default();
                c.changed = true;
                c.commit = true;
            }
            let r = settings.recon.clone();
            let mut next = settings.recon.clone();
            c.merge(fields_ui(
                ui,
                ReconSettings::FIELDS,
                &|n| r.get(n).unwrap_or(0.0),
                &mut |n, v| {
                    next.set(n, v);
                },
            ));
            settings.recon = next;
        });
    egui::CollapsingHeader::new("Retarget (MeshRetarget)")
        .default_open(false)
        .show(ui, |ui| {
            if ui.button("Reset retarget weights").clicked() {
                settings.retarget = RetargetSettings::default();
                c.changed = true;
                c.commit = true;
            }
            let r = settings.retarget.clone();
            let mut next = settings.retarget.clone();
            c.merge(fields_ui(
                ui,
                RetargetSettings::FIELDS,
                &|n| r.get(n).unwrap_or(0.0),
                &mut |n, v| {
                    next.set(n, v);
                },
            ));
            settings.retarget = next;
        });
    c
}

/// Per-term loss curves of the alignment and consistency iterations (log scale) and the
/// retarget's per-frame Laplacian energy.
pub fn losses(ui: &mut egui::Ui, live: &Live) {
    let hist: Vec<(usize, &Losses)> = live
        .alignment
        .iter()
        .chain(&live.consistency)
        .enumerate()
        .map(|(i, s)| (i, &s.losses))
        .collect();
    ui.label(format!(
        "{} alignment + {} consistency iterations, {} robot frames",
        live.alignment.len(),
        live.consistency.len(),
        live.retarget.len()
    ));
    type Term = (&'static str, fn(&Losses) -> f64);
    let series: [Term; 8] = [
        ("total", |l| l.total),
        ("J2d", |l| l.j2d),
        ("depth", |l| l.depth),
        ("contact", |l| l.contact),
        ("penetration", |l| l.penetration),
        ("smooth", |l| l.smooth),
        ("foot snap", |l| l.foot_snap),
        ("still", |l| l.still),
    ];
    let h = (ui.available_height() * 0.6).max(120.0);
    Plot::new("loss curves")
        .legend(Legend::default())
        .height(h)
        .x_axis_label("iteration")
        .y_axis_label("log10 loss")
        .show(ui, |p| {
            for (name, f) in series {
                // A term that is zero (absent from this stage, or switched off) has no
                // logarithm: left out, not drawn at a floor where it would look like a
                // spike down.
                let pts: Vec<[f64; 2]> = hist
                    .iter()
                    .filter(|(_, l)| f(l) > 0.0)
                    .map(|(i, l)| [*i as f64, f(l).log10()])
                    .collect();
                if !pts.is_empty() {
                    p.line(Line::new(name, PlotPoints::from(pts)));
                }
            }
        });
    let lap: PlotPoints = live
        .retarget
        .iter()
        .filter(|s| s.laplacian > 0.0)
        .map(|s| [s.frame as f64, s.laplacian.log10()])
        .collect();
    Plot::new("retarget energy")
        .height((ui.available_height() - 8.0).max(80.0))
        .x_axis_label("frame")
        .y_axis_label("log10 Laplacian")
        .show(ui, |p| p.line(Line::new("Laplacian energy", lap)));
}
