//! The egui editor: driver, drive, output, the compensation and protection switches, one
//! toggle + strength per effect, the protection's limits and meters (gain reduction,
//! predicted excursion and temperature against their limits), and the engine's meters
//! (excursion peak and DC against the preset's Xmax, temperature rise, RMS current,
//! out-of-range / diverged). Reads the meters through atomics; never touches the engine.

use crate::meters::UiMeters;
use crate::params::VoicecoilParams;
use egui::{Color32, RichText};
use nice_plug::context::gui::GuiContext;
use nice_plug::editor::dpi::LogicalSize;
use nice_plug::prelude::*;
use nice_plug_egui::widgets::ParamSlider;
use nice_plug_egui::{EguiEditor, EguiEditorState, EguiNiceSettings, RepaintNotifier};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use voicecoil::model::Effect;

/// Editor size (logical pixels).
pub const EDITOR_SIZE: (u32, u32) = (560, 890);

/// The editor's app state.
pub struct VoicecoilEditor {
    params: Arc<VoicecoilParams>,
    meters: Arc<UiMeters>,
    gui: Option<GuiContext>,
}

/// Creates the editor.
pub fn create(
    params: Arc<VoicecoilParams>,
    meters: Arc<UiMeters>,
) -> Option<EguiEditor<VoicecoilEditor>> {
    nice_plug_egui::create_egui_editor(
        EguiEditorState::from_size(LogicalSize::new(EDITOR_SIZE.0, EDITOR_SIZE.1), 1.0),
        RepaintNotifier::new(),
        EguiNiceSettings::new().with_tile("voicecoil"),
        VoicecoilEditor {
            params,
            meters,
            gui: None,
        },
    )
}

/// A horizontal meter bar: `value` of `full_scale`, with an optional marker (e.g. Xmax).
fn meter(
    ui: &mut egui::Ui,
    label: &str,
    value: f32,
    full_scale: f32,
    marker: Option<f32>,
    unit: &str,
) {
    ui.horizontal(|ui| {
        ui.add_sized([150.0, 18.0], egui::Label::new(label));
        let (rect, _) = ui.allocate_exact_size(egui::vec2(260.0, 16.0), egui::Sense::hover());
        let painter = ui.painter();
        painter.rect_filled(rect, 2.0, Color32::from_gray(40));
        let frac = if full_scale > 0.0 {
            (value.abs() / full_scale).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let over = marker.is_some_and(|m| value.abs() > m);
        let fill = if over {
            Color32::from_rgb(220, 70, 50)
        } else {
            Color32::from_rgb(70, 170, 90)
        };
        let mut bar = rect;
        bar.set_width(rect.width() * frac);
        painter.rect_filled(bar, 2.0, fill);
        if let Some(m) = marker.filter(|m| m.is_finite() && *m > 0.0) {
            let x = rect.left() + rect.width() * (m / full_scale).clamp(0.0, 1.0);
            painter.line_segment(
                [
                    egui::pos2(x, rect.top() - 2.0),
                    egui::pos2(x, rect.bottom() + 2.0),
                ],
                egui::Stroke::new(2.0, Color32::YELLOW),
            );
        }
        ui.label(format!("{value:7.2} {unit}"));
    });
}

impl nice_plug_egui::NiceEguiApp for VoicecoilEditor {
    fn build(
        &mut self,
        _egui_ctx: egui::Context,
        nice_gui_ctx: GuiContext,
        _frame: &mut nice_plug_egui::Frame,
    ) -> Result<(), nice_plug_egui::baseview::HandlerError> {
        self.gui = Some(nice_gui_ctx);
        Ok(())
    }

    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut nice_plug_egui::Frame) {
        let Some(gui) = self.gui.as_ref() else { return };
        let setter = gui.param_setter();
        let p = &self.params;
        ui.heading("voicecoil — large-signal loudspeaker");
        egui::Grid::new("main").num_columns(2).show(ui, |ui| {
            ui.label("Driver");
            ui.add(ParamSlider::for_param(&p.preset, &setter));
            ui.end_row();
            ui.label("Enclosure");
            ui.add(ParamSlider::for_param(&p.enclosure, &setter));
            ui.end_row();
            ui.label("Drive");
            ui.add(ParamSlider::for_param(&p.drive_v, &setter));
            ui.end_row();
            ui.label("Coil shift");
            ui.add(ParamSlider::for_param(&p.shift_mm, &setter));
            ui.end_row();
            ui.label("Output");
            ui.add(ParamSlider::for_param(&p.signal, &setter));
            ui.end_row();
            ui.label("Output gain");
            ui.add(ParamSlider::for_param(&p.out_gain_db, &setter));
            ui.end_row();
            ui.label("Oversampling");
            ui.add(ParamSlider::for_param(&p.quality, &setter));
            ui.end_row();
        });
        ui.horizontal(|ui| {
            for param in [&p.dist_only, &p.level_match, &p.comp_on, &p.prot_on] {
                let mut on = param.value();
                if ui.checkbox(&mut on, param.name()).changed() {
                    setter.begin_set_parameter(param);
                    setter.set_parameter(param, on);
                    setter.end_set_parameter(param);
                }
            }
        });
        ui.separator();
        ui.label(RichText::new("Effects").strong());
        egui::Grid::new("effects").num_columns(2).show(ui, |ui| {
            for e in Effect::ALL {
                let param = p.strength(e);
                let mut on = param.value() > 0.0;
                if ui.checkbox(&mut on, e.label()).changed() {
                    setter.begin_set_parameter(param);
                    setter.set_parameter(param, if on { 1.0 } else { 0.0 });
                    setter.end_set_parameter(param);
                }
                ui.add(ParamSlider::for_param(param, &setter).with_width(200.0));
                ui.end_row();
            }
        });
        ui.separator();
        let m = &self.meters;
        let r = Ordering::Relaxed;
        ui.label(RichText::new("Protection").strong());
        egui::Grid::new("protection").num_columns(2).show(ui, |ui| {
            for param in [
                &p.prot_x_mm,
                &p.prot_dt_k,
                &p.prot_release_ms,
                &p.prot_lookahead_ms,
            ] {
                ui.label(param.name());
                ui.add(ParamSlider::for_param(param, &setter).with_width(200.0));
                ui.end_row();
            }
        });
        meter(
            ui,
            "Gain reduction",
            m.protection_reduction_db.load(r),
            24.0,
            None,
            "dB",
        );
        meter(
            ui,
            "Predicted x / limit",
            m.protection_excursion_ratio.load(r),
            1.5,
            Some(1.0),
            "",
        );
        meter(
            ui,
            "Predicted ΔT / limit",
            m.protection_temperature_ratio.load(r),
            1.5,
            Some(1.0),
            "",
        );
        ui.separator();
        let xmax = m.xmax_mm.load(r);
        let scale_mm = if xmax.is_finite() { 2.0 * xmax } else { 20.0 };
        let xmax = xmax.is_finite().then_some(xmax);
        meter(
            ui,
            "Excursion peak",
            m.peak_excursion_mm.load(r),
            scale_mm,
            xmax,
            "mm",
        );
        meter(
            ui,
            "DC excursion",
            m.dc_excursion_mm.load(r),
            scale_mm,
            xmax,
            "mm",
        );
        meter(
            ui,
            "Coil temperature rise",
            m.temperature_rise_k.load(r),
            100.0,
            None,
            "K",
        );
        meter(ui, "RMS current", m.rms_current_a.load(r), 10.0, None, "A");
        ui.horizontal(|ui| {
            let oor = m.out_of_range.load(r);
            let div = m.divergence_count.load(r);
            let (c, t) = if oor {
                (Color32::from_rgb(230, 150, 40), "OUT OF RANGE")
            } else {
                (Color32::GRAY, "in range")
            };
            ui.label(RichText::new(t).color(c));
            let (c, t) = if div > 0 {
                (Color32::RED, format!("DIVERGED ×{div}"))
            } else {
                (Color32::GRAY, "stable".to_string())
            };
            ui.label(RichText::new(t).color(c));
            if let Some(x) = xmax {
                ui.label(RichText::new(format!("Xmax {x:.1} mm")).color(Color32::YELLOW));
            }
            if p.comp_on.value() {
                let n = m.compensation_limited.load(r);
                let (c, t) = if n > 0 {
                    (
                        Color32::from_rgb(230, 150, 40),
                        format!("compensation gave way on {n} samples"),
                    )
                } else {
                    (Color32::GRAY, "compensation holds".to_string())
                };
                ui.label(RichText::new(t).color(c));
            }
        });
        ui.ctx().request_repaint();
    }

    fn editor_closed(&mut self) {
        self.gui = None;
    }
}
