//! The one command table: every action of the studio with its label, shortcut and help.
//! Menus, buttons, the `?` help sheet and the keyboard handler all read it, so a shortcut
//! is defined once and two commands can never silently share one (a test checks).

use eframe::egui::{Key, KeyboardShortcut, Modifiers};

/// Every action a user can take from the keyboard or a menu.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Command {
    PlayPause,
    NextFrame,
    PrevFrame,
    NextFrame10,
    PrevFrame10,
    FirstFrame,
    LastFrame,
    NextClip,
    PrevClip,
    Undo,
    Redo,
    Approve,
    Reject,
    Reopen,
    Save,
    ExportApproved,
    FrameClip,
    ToggleHelp,
    PaintTool,
    EraseTool,
    SelectTool,
    CancelSolve,
    ToggleGhosts,
    TogglePoints,
}

/// One row of the table.
pub struct CommandInfo {
    pub command: Command,
    pub label: &'static str,
    pub shortcut: Option<KeyboardShortcut>,
    pub help: &'static str,
}

const fn key(k: Key) -> Option<KeyboardShortcut> {
    Some(KeyboardShortcut::new(Modifiers::NONE, k))
}
const fn shift(k: Key) -> Option<KeyboardShortcut> {
    Some(KeyboardShortcut::new(Modifiers::SHIFT, k))
}
const fn cmd(k: Key) -> Option<KeyboardShortcut> {
    Some(KeyboardShortcut::new(Modifiers::COMMAND, k))
}
const fn cmd_shift(k: Key) -> Option<KeyboardShortcut> {
    Some(KeyboardShortcut::new(
        Modifiers {
            alt: false,
            ctrl: false,
            shift: true,
            mac_cmd: false,
            command: true,
        },
        k,
    ))
}

/// The table, in the order the help sheet lists it.
pub static COMMANDS: &[CommandInfo] = &[
    CommandInfo {
        command: Command::PlayPause,
        label: "Play / pause",
        shortcut: key(Key::Space),
        help: "Play the clip at its frame rate, or stop",
    },
    CommandInfo {
        command: Command::NextFrame,
        label: "Next frame",
        shortcut: key(Key::ArrowRight),
        help: "One frame forward",
    },
    CommandInfo {
        command: Command::PrevFrame,
        label: "Previous frame",
        shortcut: key(Key::ArrowLeft),
        help: "One frame back",
    },
    CommandInfo {
        command: Command::NextFrame10,
        label: "Ten frames forward",
        shortcut: shift(Key::ArrowRight),
        help: "Ten frames forward",
    },
    CommandInfo {
        command: Command::PrevFrame10,
        label: "Ten frames back",
        shortcut: shift(Key::ArrowLeft),
        help: "Ten frames back",
    },
    CommandInfo {
        command: Command::FirstFrame,
        label: "First frame",
        shortcut: key(Key::Home),
        help: "Go to the first frame of the (trimmed) clip",
    },
    CommandInfo {
        command: Command::LastFrame,
        label: "Last frame",
        shortcut: key(Key::End),
        help: "Go to the last frame of the (trimmed) clip",
    },
    CommandInfo {
        command: Command::NextClip,
        label: "Next clip",
        shortcut: key(Key::CloseBracket),
        help: "Open the next clip of the library",
    },
    CommandInfo {
        command: Command::PrevClip,
        label: "Previous clip",
        shortcut: key(Key::OpenBracket),
        help: "Open the previous clip of the library",
    },
    CommandInfo {
        command: Command::Undo,
        label: "Undo",
        shortcut: cmd(Key::Z),
        help: "Undo the last edit (a whole drag is one step)",
    },
    CommandInfo {
        command: Command::Redo,
        label: "Redo",
        shortcut: cmd_shift(Key::Z),
        help: "Redo the edit undone last",
    },
    CommandInfo {
        command: Command::Approve,
        label: "Approve clip",
        shortcut: key(Key::A),
        help: "Mark the clip approved: `export approved` writes it",
    },
    CommandInfo {
        command: Command::Reject,
        label: "Reject clip",
        shortcut: key(Key::R),
        help: "Mark the clip rejected",
    },
    CommandInfo {
        command: Command::Reopen,
        label: "Reopen clip",
        shortcut: key(Key::O),
        help: "Put an approved or rejected clip back in review",
    },
    CommandInfo {
        command: Command::Save,
        label: "Save project",
        shortcut: cmd(Key::S),
        help: "Write the project file (atomic; the previous one is kept as .bak)",
    },
    CommandInfo {
        command: Command::ExportApproved,
        label: "Export approved…",
        shortcut: cmd(Key::E),
        help: "Write the export folder of every approved clip",
    },
    CommandInfo {
        command: Command::FrameClip,
        label: "Frame the clip",
        shortcut: key(Key::F),
        help: "Point the 3D camera at the whole clip",
    },
    CommandInfo {
        command: Command::ToggleHelp,
        label: "Keyboard help",
        shortcut: shift(Key::Questionmark),
        help: "Show or hide this sheet",
    },
    CommandInfo {
        command: Command::PaintTool,
        label: "Paint contact band",
        shortcut: key(Key::B),
        help: "Brush: drag on the video to add pixels to the contact band",
    },
    CommandInfo {
        command: Command::EraseTool,
        label: "Erase contact band",
        shortcut: key(Key::E),
        help: "Eraser: drag on the video to remove pixels from the contact band",
    },
    CommandInfo {
        command: Command::SelectTool,
        label: "Select / move",
        shortcut: key(Key::V),
        help: "Select polygons and drag their vertices in 3D",
    },
    CommandInfo {
        command: Command::CancelSolve,
        label: "Cancel solve",
        shortcut: key(Key::Escape),
        help: "Stop the running optimisation (the last snapshot stays)",
    },
    CommandInfo {
        command: Command::ToggleGhosts,
        label: "Ghost trail",
        shortcut: key(Key::G),
        help: "Show the skeletons of the previous frames in 3D",
    },
    CommandInfo {
        command: Command::TogglePoints,
        label: "Scene points",
        shortcut: key(Key::P),
        help: "Show the decimated scene points in 3D",
    },
];

/// The row of a command.
pub fn info(c: Command) -> &'static CommandInfo {
    COMMANDS
        .iter()
        .find(|i| i.command == c)
        .unwrap_or(&COMMANDS[0])
}

/// A button label with its shortcut, e.g. "Undo (Ctrl+Z)".
pub fn label_with_shortcut(ctx: &eframe::egui::Context, c: Command) -> String {
    let i = info(c);
    match &i.shortcut {
        Some(s) => format!("{} ({})", i.label, shortcut_text(ctx, s)),
        None => i.label.to_owned(),
    }
}

/// A shortcut as it reads on the keyboard: "]" rather than egui's "CloseBracket", "?"
/// rather than "Shift+Questionmark" (the shift is how the character is typed), arrows and
/// modifiers by name.
pub fn shortcut_text(ctx: &eframe::egui::Context, s: &KeyboardShortcut) -> String {
    shortcut_text_for(s, ctx.os().is_mac())
}

/// [`shortcut_text`] for a platform.
pub fn shortcut_text_for(s: &KeyboardShortcut, is_mac: bool) -> String {
    let key = match s.logical_key {
        Key::ArrowLeft => "Left",
        Key::ArrowRight => "Right",
        Key::ArrowUp => "Up",
        Key::ArrowDown => "Down",
        // Punctuation as its character (ASCII, which every font has).
        k if k.symbol_or_name().len() == 1 => k.symbol_or_name(),
        k => k.name(),
    };
    // Characters typed with Shift on common layouts: the character says it all.
    let shifted_char = matches!(
        s.logical_key,
        Key::Questionmark
            | Key::Exclamationmark
            | Key::Colon
            | Key::Plus
            | Key::Pipe
            | Key::OpenCurlyBracket
            | Key::CloseCurlyBracket
    );
    let mut mods = s.modifiers;
    if shifted_char {
        mods.shift = false;
    }
    let prefix = eframe::egui::ModifierNames::NAMES.format(&mods, is_mac);
    if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}+{key}")
    }
}

/// Keys a focused widget (a slider, a button) uses itself.
fn is_navigation(k: Key) -> bool {
    matches!(
        k,
        Key::ArrowLeft
            | Key::ArrowRight
            | Key::ArrowUp
            | Key::ArrowDown
            | Key::Space
            | Key::Home
            | Key::End
            | Key::Enter
    )
}

/// The commands whose shortcut was pressed since the last frame, once per press (consumed from the input, most
/// specific modifiers first so Ctrl+Shift+Z is not read as Ctrl+Z). With a widget focused,
/// the keys it uses itself (arrows, Space, Home, End) are left to it.
pub fn pressed(ctx: &eframe::egui::Context, widget_focused: bool) -> Vec<Command> {
    let mut rows: Vec<&CommandInfo> = COMMANDS
        .iter()
        .filter(|c| {
            c.shortcut.is_some_and(|s| {
                !(widget_focused && s.modifiers.is_none() && is_navigation(s.logical_key))
            })
        })
        .collect();
    rows.sort_by_key(|c| {
        let m = c.shortcut.map(|s| s.modifiers).unwrap_or_default();
        std::cmp::Reverse(u8::from(m.shift) + u8::from(m.command) + u8::from(m.alt))
    });
    // Every press counts: two arrow presses between frames step two frames.
    let mut out = Vec::new();
    ctx.input_mut(|i| {
        for c in rows {
            if let Some(s) = &c.shortcut {
                let n = i.count_and_consume_key(s.modifiers, s.logical_key);
                out.extend(std::iter::repeat_n(c.command, n));
            }
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shortcuts_read_as_the_keyboard_shows_them() {
        let texts: Vec<String> = COMMANDS
            .iter()
            .filter_map(|c| c.shortcut.map(|s| shortcut_text_for(&s, false)))
            .collect();
        for t in &texts {
            for raw in ["Bracket", "mark", "Arrow", "Questionmark"] {
                assert!(!t.contains(raw), "shortcut text {t:?} has egui's key name");
            }
        }
        assert!(texts.iter().any(|t| t == "]"), "{texts:?}");
        assert!(texts.iter().any(|t| t == "?"), "{texts:?}");
        assert!(texts.iter().any(|t| t == "Ctrl+Z"), "{texts:?}");
        assert_eq!(
            shortcut_text_for(
                &KeyboardShortcut::new(Modifiers::SHIFT, Key::ArrowRight),
                false
            ),
            "Shift+Right"
        );
    }

    #[test]
    fn no_two_commands_share_a_shortcut() {
        for (i, a) in COMMANDS.iter().enumerate() {
            for b in &COMMANDS[i + 1..] {
                if let (Some(x), Some(y)) = (a.shortcut, b.shortcut) {
                    assert!(
                        !(x.logical_key == y.logical_key && x.modifiers == y.modifiers),
                        "{} and {} share a shortcut",
                        a.label,
                        b.label
                    );
                }
            }
        }
    }

    #[test]
    fn every_command_is_in_the_table_once() {
        for (i, a) in COMMANDS.iter().enumerate() {
            assert_eq!(
                COMMANDS[i + 1..]
                    .iter()
                    .filter(|b| b.command == a.command)
                    .count(),
                0,
                "{} listed twice",
                a.label
            );
            assert!(std::ptr::eq(info(a.command), a));
        }
    }
}
