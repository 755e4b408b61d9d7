//! Terminal keys for `voicecoil play` (crossterm raw mode, restored on drop).

use std::io::IsTerminal;
use std::time::Duration;

use crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};

use super::controls::LiveControls;
use crate::model::Effect;

/// Shown at start: each effect's key (from the catalogue, [`crate::model::EffectInfo`]), then
/// the drive and quit keys.
pub fn help() -> String {
    let effects: Vec<String> = Effect::ALL
        .iter()
        .map(|e| format!("{} {}", e.info().live_key, e.key()))
        .collect();
    format!(
        "{}  | m compensation | p protection | [ ] drive -/+1 dB | q quit",
        effects.join("  ")
    )
}

/// What a key asked for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    None,
    Quit,
}

/// Raw-mode key reader; `None` from [`Keys::start`] when stdin is not a terminal.
pub struct Keys;

impl Keys {
    /// Enters raw mode if stdin is a terminal.
    pub fn start() -> Option<Keys> {
        if !std::io::stdin().is_terminal() {
            return None;
        }
        crossterm::terminal::enable_raw_mode().ok()?;
        Some(Keys)
    }

    /// Waits up to `timeout` for a key and applies it to `controls`.
    pub fn poll(&self, controls: &LiveControls, timeout: Duration) -> Action {
        if !event::poll(timeout).unwrap_or(false) {
            return Action::None;
        }
        let Ok(Event::Key(k)) = event::read() else {
            return Action::None;
        };
        if k.kind != KeyEventKind::Press {
            return Action::None;
        }
        match k.code {
            KeyCode::Char('q') | KeyCode::Esc => Action::Quit,
            KeyCode::Char('c') if k.modifiers.contains(KeyModifiers::CONTROL) => Action::Quit,
            KeyCode::Char('p') => {
                controls.toggle_protect();
                Action::None
            }
            KeyCode::Char('m') => {
                controls.toggle_compensate();
                Action::None
            }
            KeyCode::Char('[') => {
                controls.set_drive(controls.drive() / 10f64.powf(1.0 / 20.0));
                Action::None
            }
            KeyCode::Char(']') => {
                controls.set_drive(controls.drive() * 10f64.powf(1.0 / 20.0));
                Action::None
            }
            KeyCode::Char(ch) => {
                if let Some(e) = Effect::ALL.into_iter().find(|e| e.info().live_key == ch) {
                    controls.toggle(e);
                }
                Action::None
            }
            _ => Action::None,
        }
    }
}

impl Drop for Keys {
    fn drop(&mut self) {
        let _ = crossterm::terminal::disable_raw_mode();
    }
}
