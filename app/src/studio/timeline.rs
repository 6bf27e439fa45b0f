//! The timeline under the video and 3D views: a frame ruler (click or drag to scrub), the
//! trim range, per-part contact lanes (predicted contact state, the user's overrides;
//! drag across a lane to force contact on, Alt+drag to force it off) and per-frame quality
//! strips (foot skate, human and robot penetration, floating feet, robot skate, the robot's
//! feet against the person's, joint-limit hits).

use super::live::Strips;
use eframe::egui::{self, Color32, Rect, Sense, Stroke, StrokeKind, pos2, vec2};
use meshmimic_core::recon::contacts::{ContactPart, PartOverrides};
use meshmimic_core::skeleton::ContactState;

pub const PARTS: [(ContactPart, &str); 4] = [
    (ContactPart::LeftFoot, "L foot"),
    (ContactPart::RightFoot, "R foot"),
    (ContactPart::LeftHand, "L hand"),
    (ContactPart::RightHand, "R hand"),
];

/// What the user did on the timeline this frame.
#[derive(Clone, Debug, PartialEq)]
pub enum TimelineAction {
    Scrub(usize),
    /// A finished drag across a contact lane.
    SetContact {
        part: ContactPart,
        frames: std::ops::Range<usize>,
        on: bool,
    },
    /// Drop the user's overrides of a part: the predicted contact state stands.
    AcceptPredicted(ContactPart),
}

/// Drag state that lives between frames.
#[derive(Default)]
pub struct TimelineState {
    drag: Option<(usize, usize, usize, bool)>, // lane, start frame, current frame, on
}

const LABEL_W: f32 = 92.0;
const ROW_H: f32 = 16.0;

/// One quality strip: its label, per-frame values, the value that reads as fully bad (red:
/// the goal's bound), how a value is written, and what it measures.
pub struct StripRow<'a> {
    pub label: &'static str,
    pub values: &'a [f64],
    pub bad: f64,
    pub unit: fn(f64) -> String,
    pub what: &'static str,
}

fn cm(v: f64) -> String {
    format!("{:.1} cm", v * 100.0)
}
fn mm(v: f64) -> String {
    format!("{:.1} mm", v * 1000.0)
}
fn joints(v: f64) -> String {
    format!("{v:.0} joints")
}

/// The strips, in drawing order.
pub fn strip_rows(s: &Strips) -> Vec<StripRow<'_>> {
    fn row<'a>(
        label: &'static str,
        values: &'a [f64],
        bad: f64,
        unit: fn(f64) -> String,
        what: &'static str,
    ) -> StripRow<'a> {
        StripRow {
            label,
            values,
            bad,
            unit,
            what,
        }
    }
    vec![
        row(
            "foot skate",
            &s.human_skate,
            0.01,
            mm,
            "the person's stance feet: mean slide since the previous frame",
        ),
        row(
            "human pen.",
            &s.human_penetration,
            0.02,
            cm,
            "the person's deepest vertex inside the terrain",
        ),
        row(
            "bound move",
            &s.human_bound_move,
            0.1,
            cm,
            "how far the penetration bound moved the person out of the terrain (the frame panel says where it could not)",
        ),
        row(
            "floating feet",
            &s.floating_feet,
            0.05,
            cm,
            "a foot in contact but more than 2 cm above the terrain: its gap",
        ),
        row(
            "robot pen.",
            &s.robot_penetration,
            0.01,
            cm,
            "the robot's deepest collision sphere inside the terrain",
        ),
        row(
            "robot skate",
            &s.robot_skate,
            0.01,
            mm,
            "the robot's stance feet: slide since the previous frame",
        ),
        row(
            "robot feet",
            &s.robot_feet,
            0.15,
            cm,
            "the robot's ankles' horizontal distance from the person's",
        ),
        row(
            "binds",
            &s.binding_limits,
            3.0,
            joints,
            "the robot's joints held at a position or velocity limit (the frame panel's \"held by\" names them, and the anchored stance feet)",
        ),
    ]
}

impl StripRow<'_> {
    /// The strip's colour scale in words: "yellow from 5.0 mm, red at 2.0 cm".
    pub fn scale_text(&self) -> String {
        format!(
            "yellow from {}, red at {}",
            (self.unit)(self.bad * 0.25),
            (self.unit)(self.bad)
        )
    }

    /// The label as read by a screen reader and tests: "human pen. (red at 2.0 cm)".
    pub fn accessible_label(&self) -> String {
        format!("{} (red at {})", self.label, (self.unit)(self.bad))
    }
}

/// Where the timeline's rows and frames are on screen.
struct Grid {
    rect: Rect,
    /// The frames' part of the rows (right of the labels).
    track: Rect,
    frames: usize,
    text: Color32,
    font: egui::FontId,
}

impl Grid {
    fn x_of(&self, f: f64) -> f32 {
        self.track.left() + (f / self.frames as f64) as f32 * self.track.width()
    }

    fn frame_at(&self, x: f32) -> usize {
        (((x - self.track.left()) / self.track.width()) * self.frames as f32)
            .floor()
            .clamp(0.0, (self.frames - 1) as f32) as usize
    }

    fn row(&self, r: usize) -> Rect {
        Rect::from_min_size(
            pos2(self.track.left(), self.rect.top() + 4.0 + r as f32 * ROW_H),
            vec2(self.track.width(), ROW_H - 2.0),
        )
    }
}

/// Draws the timeline; returns what was done.
#[allow(
    clippy::too_many_arguments,
    reason = "the timeline's inputs, each distinct"
)]
pub fn show(
    ui: &mut egui::Ui,
    st: &mut TimelineState,
    frames: usize,
    playhead: usize,
    trim: Option<[usize; 2]>,
    predicted: Option<&[ContactState]>,
    overrides: &PartOverrides,
    strips: Option<&Strips>,
) -> Vec<TimelineAction> {
    let mut out = Vec::new();
    let n_strips = strips.map_or(0, |s| strip_rows(s).len());
    // With strips, one more row for their legend.
    let rows = 1 + PARTS.len() + n_strips + usize::from(n_strips > 0);
    let height = rows as f32 * ROW_H + 8.0;
    let (rect, _) = ui.allocate_exact_size(vec2(ui.available_width(), height), Sense::hover());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 2.0, ui.visuals().extreme_bg_color);
    let g = Grid {
        rect,
        track: Rect::from_min_max(pos2(rect.left() + LABEL_W, rect.top()), rect.right_bottom()),
        frames: frames.max(1),
        text: ui.visuals().text_color(),
        font: egui::FontId::proportional(11.0),
    };
    ruler(ui, &painter, &g, playhead, trim, &mut out);
    for (li, (part, name)) in PARTS.iter().enumerate() {
        lane(
            ui,
            &painter,
            &g,
            st,
            (li, *part, name),
            predicted,
            overrides,
            &mut out,
        );
    }
    if let Some(s) = strips {
        quality_strips(ui, &painter, &g, s, playhead);
        legend(ui, &painter, &g, n_strips);
    }
    // Playhead across all rows (not the legend's).
    let x = g.x_of(playhead as f64 + 0.5);
    let bottom = if n_strips > 0 {
        g.row(PARTS.len() + n_strips).bottom()
    } else {
        rect.bottom()
    };
    painter.line_segment(
        [pos2(x, rect.top()), pos2(x, bottom)],
        Stroke::new(2.0, Color32::from_rgb(255, 80, 80)),
    );
    out
}

/// The ruler (the scrub row): frame numbers, the trim shaded, click or drag to scrub.
fn ruler(
    ui: &mut egui::Ui,
    painter: &egui::Painter,
    g: &Grid,
    playhead: usize,
    trim: Option<[usize; 2]>,
    out: &mut Vec<TimelineAction>,
) {
    let n = g.frames;
    let ruler = g.row(0);
    painter.text(
        pos2(g.rect.left() + 4.0, ruler.center().y),
        egui::Align2::LEFT_CENTER,
        format!("frame {playhead}/{}", n - 1),
        g.font.clone(),
        g.text,
    );
    let tick_every = if n > 200 {
        50
    } else if n > 60 {
        10
    } else {
        5
    };
    for f in (0..n).step_by(tick_every) {
        let x = g.x_of(f as f64);
        painter.line_segment(
            [pos2(x, ruler.bottom() - 5.0), pos2(x, ruler.bottom())],
            Stroke::new(1.0, g.text),
        );
        painter.text(
            pos2(x + 2.0, ruler.top()),
            egui::Align2::LEFT_TOP,
            f.to_string(),
            egui::FontId::proportional(9.0),
            g.text,
        );
    }
    if let Some([a, b]) = trim {
        for r in [
            Rect::from_min_max(
                pos2(g.track.left(), g.rect.top()),
                pos2(g.x_of(a as f64), g.rect.bottom()),
            ),
            Rect::from_min_max(
                pos2(g.x_of(b as f64), g.rect.top()),
                pos2(g.track.right(), g.rect.bottom()),
            ),
        ] {
            painter.rect_filled(r, 0.0, Color32::from_black_alpha(120));
        }
    }
    let scrub = ui.interact(ruler, ui.scope_id().with("scrub"), Sense::click_and_drag());
    if (scrub.clicked() || scrub.dragged())
        && let Some(p) = scrub.interact_pointer_pos()
    {
        out.push(TimelineAction::Scrub(g.frame_at(p.x)));
    }
}

/// One contact lane: the predicted contact, the user's overrides, drag to force.
#[allow(
    clippy::too_many_arguments,
    reason = "the lane's inputs, each distinct"
)]
fn lane(
    ui: &mut egui::Ui,
    painter: &egui::Painter,
    g: &Grid,
    st: &mut TimelineState,
    (li, part, name): (usize, ContactPart, &&str),
    predicted: Option<&[ContactState]>,
    overrides: &PartOverrides,
    out: &mut Vec<TimelineAction>,
) {
    let n = g.frames;
    let part = &part;
    let r = g.row(1 + li);
    painter.text(
        pos2(g.rect.left() + 4.0, r.center().y),
        egui::Align2::LEFT_CENTER,
        *name,
        g.font.clone(),
        g.text,
    );
    painter.rect_filled(r, 1.0, Color32::from_gray(40));
    if let Some(pred) = predicted {
        run_spans(pred.iter().map(|s| s[part.index()]), |a, b| {
            painter.rect_filled(
                Rect::from_min_max(
                    pos2(g.x_of(a as f64), r.top() + 2.0),
                    pos2(g.x_of(b as f64), r.bottom() - 2.0),
                ),
                1.0,
                Color32::from_rgb(60, 160, 90),
            );
        });
    }
    // Overrides: outlined, green = forced on, red = forced off.
    run_spans(
        (0..n).map(|f| overrides.forced(*part, f) == Some(true)),
        |a, b| {
            painter.rect_stroke(
                Rect::from_min_max(
                    pos2(g.x_of(a as f64), r.top()),
                    pos2(g.x_of(b as f64), r.bottom()),
                ),
                1.0,
                Stroke::new(1.5, Color32::from_rgb(140, 255, 140)),
                StrokeKind::Inside,
            );
        },
    );
    run_spans(
        (0..n).map(|f| overrides.forced(*part, f) == Some(false)),
        |a, b| {
            painter.rect_filled(
                Rect::from_min_max(
                    pos2(g.x_of(a as f64), r.top()),
                    pos2(g.x_of(b as f64), r.bottom()),
                ),
                1.0,
                Color32::from_rgba_unmultiplied(220, 60, 60, 150),
            );
        },
    );
    let resp = ui.interact(r, ui.scope_id().with(("lane", li)), Sense::click_and_drag());
    let resp = resp.on_hover_text(format!(
        "{name}: green = predicted contact; drag to force contact on, Alt+drag to force it off; right-click to accept the prediction"
    ));
    resp.context_menu(|ui| {
        if ui
            .button(format!("Accept predicted {name} contacts"))
            .clicked()
        {
            out.push(TimelineAction::AcceptPredicted(*part));
            ui.close();
        }
    });
    if resp.drag_started()
        && let Some(p) = resp.interact_pointer_pos()
    {
        let on = !ui.input(|i| i.modifiers.alt);
        let f = g.frame_at(p.x);
        st.drag = Some((li, f, f, on));
    }
    if resp.dragged()
        && let (Some(p), Some(d)) = (resp.interact_pointer_pos(), st.drag.as_mut())
        && d.0 == li
    {
        d.2 = g.frame_at(p.x);
    }
    if let Some((l, a, b, on)) = st.drag
        && l == li
    {
        let (lo, hi) = (a.min(b), a.max(b) + 1);
        painter.rect_stroke(
            Rect::from_min_max(
                pos2(g.x_of(lo as f64), r.top()),
                pos2(g.x_of(hi as f64), r.bottom()),
            ),
            1.0,
            Stroke::new(2.0, if on { Color32::WHITE } else { Color32::RED }),
            StrokeKind::Inside,
        );
        if resp.drag_stopped() {
            out.push(TimelineAction::SetContact {
                part: *part,
                frames: lo..hi,
                on,
            });
            st.drag = None;
        }
    }
}

/// The quality strips: each label explains its strip and its colour scale on hover.
fn quality_strips(
    ui: &mut egui::Ui,
    painter: &egui::Painter,
    g: &Grid,
    s: &Strips,
    playhead: usize,
) {
    for (si, row) in strip_rows(s).into_iter().enumerate() {
        let r = g.row(1 + PARTS.len() + si);
        painter.text(
            pos2(g.rect.left() + 4.0, r.center().y),
            egui::Align2::LEFT_CENTER,
            row.label,
            g.font.clone(),
            g.text,
        );
        let label_rect = Rect::from_min_max(
            pos2(g.rect.left(), r.top()),
            pos2(g.track.left(), r.bottom()),
        );
        let at = row.values.get(playhead).copied();
        let hover = ui
            .interact(
                label_rect,
                ui.scope_id().with(("strip", si)),
                Sense::hover(),
            )
            .on_hover_text(format!(
                "{}: {}\n{} (dark: below the yellow level)\nthis frame: {}",
                row.label,
                row.what,
                row.scale_text(),
                at.map_or("–".to_string(), row.unit)
            ));
        let accessible = row.accessible_label();
        hover.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Label, true, &accessible));
        painter.rect_filled(r, 1.0, Color32::from_gray(30));
        for (f, v) in row.values.iter().enumerate() {
            // Dark where fine; yellow from a quarter of the bad level, red at it.
            let k = (v / row.bad).clamp(0.0, 1.0) as f32;
            if k < 0.25 {
                continue;
            }
            let k = (k - 0.25) / 0.75;
            let c = strip_colour(k);
            painter.rect_filled(
                Rect::from_min_max(
                    pos2(g.x_of(f as f64), r.top()),
                    pos2(
                        g.x_of(f as f64 + 1.0).max(g.x_of(f as f64) + 1.0),
                        r.bottom(),
                    ),
                ),
                0.0,
                c,
            );
        }
    }
}

/// The strips' legend: the colour ramp and what it means.
fn legend(ui: &mut egui::Ui, painter: &egui::Painter, g: &Grid, n_strips: usize) {
    let r = g.row(1 + PARTS.len() + n_strips);
    let ramp = Rect::from_min_size(pos2(r.left(), r.top() + 3.0), vec2(90.0, r.height() - 6.0));
    painter.rect_filled(
        ramp.with_max_x(ramp.left() + 18.0),
        1.0,
        Color32::from_gray(30),
    );
    for i in 0..24 {
        let k = i as f32 / 23.0;
        let x0 = ramp.left() + 18.0 + k * 72.0;
        painter.rect_filled(
            Rect::from_min_max(pos2(x0, ramp.top()), pos2(x0 + 3.5, ramp.bottom())),
            0.0,
            strip_colour(k),
        );
    }
    painter.text(
        pos2(ramp.right() + 8.0, r.center().y),
        egui::Align2::LEFT_CENTER,
        "dark: fine · yellow from 1/4 of the bound · red at it · hover a name",
        g.font.clone(),
        ui.visuals().weak_text_color(),
    );
}

/// A strip's colour at `k` ∈ [0, 1] of its ramp: yellow to red.
fn strip_colour(k: f32) -> Color32 {
    Color32::from_rgb(235, (210.0 * (1.0 - k)) as u8 + 20, 40)
}

/// Calls `f(start, end)` for each run of `true`.
fn run_spans(values: impl Iterator<Item = bool>, mut f: impl FnMut(usize, usize)) {
    let mut start = None;
    let mut n = 0;
    for (i, v) in values.enumerate() {
        n = i + 1;
        match (v, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                f(s, i);
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        f(s, n);
    }
}

#[cfg(test)]
mod tests {
    use super::run_spans;

    #[test]
    fn spans_of_runs() {
        let mut got = Vec::new();
        run_spans([false, true, true, false, true].into_iter(), |a, b| {
            got.push((a, b))
        });
        assert_eq!(got, vec![(1, 3), (4, 5)]);
    }
}
