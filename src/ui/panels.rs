//! The viewer's panels: stirrer speed and viscosity, effect toggles, time stepping, the cut
//! plane and colouring with its legend, the readouts and live plots. They edit a
//! [`Controls`] and return the commands for the simulation; nothing here touches the world.

use super::sim::{Cmd, Status};
use crate::render::{ColourBy, CutMode, CutPlane, View};
use egui::{Color32, RichText};
use glam::Vec3;

/// The state of every control of the panels.
#[derive(Clone, Debug, PartialEq)]
pub struct Controls {
    pub rpm: f64,
    pub viscosity: f64,
    pub gravity: bool,
    pub friction: bool,
    pub lubrication: bool,
    pub paused: bool,
    pub steps_per_frame: u32,
    pub real_time: bool,
    pub real_time_factor: f64,
    pub colour_by: ColourBy,
    pub auto_range: bool,
    pub range: (f32, f32),
    /// 0 off, 1 x, 2 y, 3 z, 4 free normal.
    pub cut_axis: usize,
    pub cut_normal: [f32; 3],
    pub cut_offset: f32,
    /// 0 = hide the far side; > 0 = show only a slab this thick, m.
    pub cut_thickness: f32,
    pub show_walls: bool,
    pub scene_name: String,
    pub steps_per_contact: f64,
    /// 0 auto, 1 explicit, 2 implicit.
    pub integrator: usize,
    /// Show the coarse-grained field on the cut plane (x, y or z planes).
    pub field: bool,
    /// Verlet skin, × the largest diameter.
    pub skin: f64,
    /// The films' outer cut-off, × (a_i + a_j).
    pub outer_cutoff: f64,
}

impl Controls {
    pub fn from_status(s: &Status) -> Self {
        Controls {
            rpm: s.rpm,
            viscosity: s.viscosity,
            gravity: s.gravity,
            friction: s.friction,
            lubrication: s.lubrication,
            paused: s.paused,
            steps_per_frame: s.steps_per_frame,
            real_time: false,
            real_time_factor: 0.01,
            colour_by: ColourBy::Speed,
            auto_range: true,
            range: (0.0, 1.0),
            cut_axis: 0,
            cut_normal: [0.0, 1.0, 0.0],
            cut_offset: 0.0,
            cut_thickness: 0.0,
            show_walls: true,
            scene_name: String::new(),
            steps_per_contact: s.steps_per_contact,
            integrator: 0,
            field: false,
            skin: s.skin,
            outer_cutoff: s.outer_cutoff,
        }
    }

    /// Sets the cut plane controls to show `c`.
    pub fn set_cut(&mut self, c: CutPlane) {
        self.cut_axis = c.axis().map_or(4, |k| k + 1);
        self.cut_normal = c.normal.to_array();
        self.cut_offset = c.offset;
        (self.cut_axis, self.cut_thickness) = match c.mode {
            CutMode::Off => (0, 0.0),
            CutMode::HideFar => (self.cut_axis, 0.0),
            CutMode::Slab { half_thickness } => (self.cut_axis, 2.0 * half_thickness),
        };
    }

    /// The plane the coarse-grained field is asked on: (axis, position, slab thickness).
    pub fn field_plane(&self) -> Option<(usize, f64, f64)> {
        (self.field && (1..=3).contains(&self.cut_axis)).then(|| {
            (
                self.cut_axis - 1,
                self.cut_offset as f64,
                self.cut_thickness as f64,
            )
        })
    }

    /// The cut plane these controls describe.
    pub fn cut(&self) -> CutPlane {
        let normal = match self.cut_axis {
            1 => Vec3::X,
            2 => Vec3::Y,
            3 => Vec3::Z,
            _ => Vec3::from_array(self.cut_normal)
                .try_normalize()
                .unwrap_or(Vec3::Y),
        };
        let mode = if self.cut_axis == 0 {
            CutMode::Off
        } else if self.cut_thickness > 0.0 {
            CutMode::Slab {
                half_thickness: 0.5 * self.cut_thickness,
            }
        } else {
            CutMode::HideFar
        };
        CutPlane {
            normal,
            offset: self.cut_offset,
            mode,
        }
    }

    /// The commands that take the simulation from `before` to these controls. A new
    /// viscosity switches lubrication on (above 0) or off (at 0), as the simulation does.
    pub fn commands(&mut self, before: &Controls) -> Vec<Cmd> {
        if self.viscosity != before.viscosity {
            self.lubrication = self.viscosity > 0.0;
        }
        let mut c = Vec::new();
        if self.rpm != before.rpm {
            c.push(Cmd::SetRpm(self.rpm));
        }
        if self.lubrication != before.lubrication {
            c.push(Cmd::Lubrication(self.lubrication));
        }
        if self.viscosity != before.viscosity {
            c.push(Cmd::SetViscosity(self.viscosity));
        }
        if self.gravity != before.gravity {
            c.push(Cmd::Gravity(self.gravity));
        }
        if self.friction != before.friction {
            c.push(Cmd::Friction(self.friction));
        }
        if self.paused != before.paused {
            c.push(Cmd::Pause(self.paused));
        }
        if self.steps_per_frame != before.steps_per_frame {
            c.push(Cmd::StepsPerFrame(self.steps_per_frame));
        }
        if (self.real_time, self.real_time_factor) != (before.real_time, before.real_time_factor) {
            c.push(Cmd::RealTime(
                self.real_time.then_some(self.real_time_factor),
            ));
        }
        if self.colour_by != before.colour_by {
            c.push(Cmd::ColourBy(self.colour_by));
        }
        if self.steps_per_contact != before.steps_per_contact {
            c.push(Cmd::StepsPerContact(self.steps_per_contact));
        }
        if self.skin != before.skin {
            c.push(Cmd::Skin(self.skin));
        }
        if self.outer_cutoff != before.outer_cutoff {
            c.push(Cmd::OuterCutoff(self.outer_cutoff));
        }
        if self.field_plane() != before.field_plane() {
            c.push(Cmd::Field(self.field_plane()));
        }
        if self.integrator != before.integrator {
            use crate::dem::LubricationIntegrator as I;
            c.push(Cmd::Integrator(
                [I::Auto, I::Explicit, I::Implicit][self.integrator.min(2)],
            ));
        }
        c
    }
}

/// One-shot actions from the panels.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Actions {
    pub step: bool,
    pub reset: bool,
    pub view: Option<View>,
    pub load: Option<String>,
}

/// The left panel: everything that steers the run.
pub fn controls_panel(
    ui: &mut egui::Ui,
    c: &mut Controls,
    s: &Status,
    presets: &[&str],
) -> Actions {
    let mut a = Actions::default();
    ui.heading("beadmill");
    ui.label(RichText::new(&s.scene).strong());
    ui.label(format!("{} beads", s.beads));
    if let Some(e) = &s.error {
        ui.colored_label(Color32::from_rgb(230, 80, 60), e);
    }
    if let Some(n) = &s.note {
        ui.colored_label(Color32::from_rgb(120, 180, 230), n);
    }
    if s.settling {
        ui.colored_label(Color32::from_rgb(230, 180, 60), "settling under gravity…");
    }
    ui.separator();
    ui.label("Stirrer speed (rpm)");
    // A scene's value outside a slider's range stays as it is until the user drags.
    ui.add(
        egui::Slider::new(&mut c.rpm, 0.0..=5000.0)
            .step_by(10.0)
            .clamping(egui::SliderClamping::Edits),
    );
    ui.label("Viscosity (Pa s)");
    ui.add(
        egui::Slider::new(&mut c.viscosity, 0.0..=2.0)
            .clamping(egui::SliderClamping::Edits)
            .logarithmic(true)
            .smallest_positive(1e-3),
    );
    ui.separator();
    ui.label("Effects");
    ui.checkbox(&mut c.gravity, "gravity");
    ui.add_enabled(
        s.has_friction,
        egui::Checkbox::new(&mut c.friction, "friction"),
    );
    ui.checkbox(&mut c.lubrication, "lubrication");
    ui.label(format!("dt = {:.3e} s", s.dt));
    ui.label(RichText::new(format!("set by {}", s.dt_reason)).small());
    ui.separator();
    ui.label("Accuracy and its price");
    ui.add(
        egui::Slider::new(&mut c.steps_per_contact, 5.0..=400.0)
            .clamping(egui::SliderClamping::Edits)
            .logarithmic(true)
            .text("steps per contact"),
    );
    egui::ComboBox::from_id_salt("integrator")
        .selected_text(["films: auto", "films: explicit", "films: implicit"][c.integrator.min(2)])
        .show_ui(ui, |ui| {
            for (k, n) in ["films: auto", "films: explicit", "films: implicit"]
                .iter()
                .enumerate()
            {
                ui.selectable_value(&mut c.integrator, k, *n);
            }
        });
    ui.add(
        egui::Slider::new(&mut c.skin, 0.02..=1.0)
            .clamping(egui::SliderClamping::Edits)
            .logarithmic(true)
            .text("Verlet skin (× d; speed only)"),
    );
    ui.add_enabled(
        s.lubrication,
        egui::Slider::new(&mut c.outer_cutoff, 0.01..=0.2)
            .clamping(egui::SliderClamping::Edits)
            .logarithmic(true)
            .text("film cut-off (× (a_i + a_j))"),
    );
    ui.label(
        RichText::new(format!(
            "now: {:.3e} particle-steps/s, {:.2e} simulated s per s{}",
            s.particle_steps_per_s,
            s.sim_rate,
            if s.lubrication {
                if s.implicit {
                    ", films implicit"
                } else {
                    ", films explicit"
                }
            } else {
                ""
            }
        ))
        .small(),
    );
    ui.separator();
    ui.horizontal(|ui| {
        let label = if c.paused { "run" } else { "pause" };
        if ui.button(label).clicked() {
            c.paused = !c.paused;
        }
        if ui
            .add_enabled(c.paused, egui::Button::new("step"))
            .clicked()
        {
            a.step = true;
        }
        if ui.button("reset").clicked() {
            a.reset = true;
        }
    });
    ui.add(
        egui::Slider::new(&mut c.steps_per_frame, 1..=2000)
            .logarithmic(true)
            .text("steps/frame"),
    );
    ui.checkbox(&mut c.real_time, "limit to a real-time factor");
    if c.real_time {
        ui.add(
            egui::Slider::new(&mut c.real_time_factor, 1e-4..=1.0)
                .logarithmic(true)
                .text("sim s / wall s"),
        );
    }
    ui.separator();
    ui.label("Cut plane");
    egui::ComboBox::from_id_salt("cut axis")
        .selected_text(["off", "x", "y", "z", "free"][c.cut_axis])
        .show_ui(ui, |ui| {
            for (k, n) in ["off", "x", "y", "z", "free"].iter().enumerate() {
                ui.selectable_value(&mut c.cut_axis, k, *n);
            }
        });
    if c.cut_axis == 4 {
        ui.horizontal(|ui| {
            for v in &mut c.cut_normal {
                ui.add(egui::DragValue::new(v).speed(0.02).range(-1.0..=1.0));
            }
        });
    }
    if c.cut_axis > 0 {
        let (lo, hi) = (s.domain.0.as_vec3(), s.domain.1.as_vec3());
        let n = c.cut().normal;
        let ends = [
            lo.dot(n),
            hi.dot(n),
            Vec3::new(lo.x, hi.y, lo.z).dot(n),
            Vec3::new(hi.x, lo.y, hi.z).dot(n),
        ];
        let (a0, a1) = ends
            .iter()
            .fold((f32::MAX, f32::MIN), |(l, h), v| (l.min(*v), h.max(*v)));
        ui.add(egui::Slider::new(&mut c.cut_offset, a0..=a1).text("position (m)"));
        ui.add(
            egui::Slider::new(&mut c.cut_thickness, 0.0..=0.5 * (a1 - a0))
                .text("slab (m, 0 = half space)"),
        );
    }
    ui.add_enabled(
        (1..=3).contains(&c.cut_axis),
        egui::Checkbox::new(&mut c.field, "coarse-grained field on the plane"),
    );
    if c.field_plane().is_some() {
        let text = match (&s.field, c.colour_by) {
            (_, ColourBy::Region) => "the field shows when colouring by speed or spin".to_string(),
            (Some(f), _) => format!(
                "{} up to {} {}, mean of {} snapshot{}; colours as the legend",
                if f.spin { "spin" } else { "speed" },
                crate::plot::short(f.hi),
                if f.spin { "rad/s" } else { "m/s" },
                f.snapshots,
                if f.snapshots == 1 { "" } else { "s" }
            ),
            (None, _) => "no field: this scene has no domain to grid".to_string(),
        };
        ui.label(RichText::new(text).small());
    }
    ui.checkbox(&mut c.show_walls, "walls");
    ui.separator();
    ui.label("Colour by");
    ui.horizontal(|ui| {
        ui.selectable_value(&mut c.colour_by, ColourBy::Speed, "speed");
        ui.selectable_value(&mut c.colour_by, ColourBy::Spin, "spin");
        if s.regions.is_some() {
            ui.selectable_value(&mut c.colour_by, ColourBy::Region, "region");
        }
    });
    ui.checkbox(&mut c.auto_range, "auto range");
    if !c.auto_range {
        ui.horizontal(|ui| {
            ui.add(
                egui::DragValue::new(&mut c.range.0)
                    .speed(0.01)
                    .prefix("lo "),
            );
            ui.add(
                egui::DragValue::new(&mut c.range.1)
                    .speed(0.01)
                    .prefix("hi "),
            );
        });
    }
    ui.separator();
    ui.label("View");
    ui.horizontal(|ui| {
        for (name, v) in [
            ("reset", View::Perspective),
            ("x", View::AlongX),
            ("y", View::AlongY),
            ("z", View::AlongZ),
        ] {
            if ui.button(name).clicked() {
                a.view = Some(v);
            }
        }
    });
    ui.separator();
    ui.label("Scene");
    egui::ComboBox::from_id_salt("preset")
        .selected_text("presets")
        .show_ui(ui, |ui| {
            for p in presets {
                if ui.selectable_label(false, *p).clicked() {
                    a.load = Some(p.to_string());
                }
            }
        });
    ui.horizontal(|ui| {
        ui.add(
            egui::TextEdit::singleline(&mut c.scene_name)
                .hint_text("scene.toml")
                .desired_width(140.0),
        );
        if ui.button("open").clicked() && !c.scene_name.trim().is_empty() {
            a.load = Some(c.scene_name.trim().to_string());
        }
    });
    a
}

/// The colour legend: the map from the range's low end (left) to its high end, with units.
pub fn legend(ui: &mut egui::Ui, by: ColourBy, range: (f32, f32)) {
    ui.label(by.label());
    let (rect, _) = ui.allocate_exact_size(
        egui::vec2(ui.available_width().min(240.0), 16.0),
        egui::Sense::hover(),
    );
    let n = 64;
    let painter = ui.painter();
    for k in 0..n {
        let t = (k as f64 + 0.5) / n as f64;
        let [r, g, b] = crate::plot::colour(t);
        let x0 = rect.left() + rect.width() * k as f32 / n as f32;
        let x1 = rect.left() + rect.width() * (k + 1) as f32 / n as f32 + 0.5;
        painter.rect_filled(
            egui::Rect::from_min_max(egui::pos2(x0, rect.top()), egui::pos2(x1, rect.bottom())),
            0.0,
            Color32::from_rgb(r, g, b),
        );
    }
    ui.horizontal(|ui| {
        ui.label(crate::plot::short(range.0 as f64));
        ui.add_space((ui.available_width() - 60.0).max(0.0));
        ui.label(crate::plot::short(range.1 as f64));
    });
}

/// The right panel: readouts, stage timing bars and the live plots.
pub fn readouts_panel(ui: &mut egui::Ui, s: &Status, fps: f64, by: ColourBy, range: (f32, f32)) {
    ui.heading("Run");
    ui.label(format!("t = {:.5} s   ({} steps)", s.time, s.steps));
    ui.label(format!("{fps:.0} fps"));
    ui.label(format!("{:.0} steps/s", s.steps_per_s));
    ui.label(format!(
        "{:.3e} particle-steps/s on {}",
        s.particle_steps_per_s, s.backend
    ));
    if let Some(&(_, t, p)) = s.history.back() {
        ui.label(format!("torque {:.3e} N m, power {:.3} W", t, p));
    }
    let guard = if s.escaped > 0 {
        Color32::from_rgb(230, 80, 60)
    } else {
        ui.visuals().text_color()
    };
    ui.colored_label(
        guard,
        format!(
            "since the last change: {} beads outside the walls at most, deepest overlap \
             {:.1}% of d",
            s.escaped,
            100.0 * s.max_overlap
        ),
    );
    ui.separator();
    ui.label("Where the step's time goes");
    if s.stages.is_empty() && s.backend != "cpu" {
        ui.label(
            RichText::new("stepped on the device: `beadmill bench --backend gpu` times its stages")
                .small(),
        );
    }
    for (name, share) in &s.stages {
        ui.horizontal(|ui| {
            ui.add_sized([80.0, 14.0], egui::Label::new(RichText::new(*name).small()));
            ui.add(
                egui::ProgressBar::new(*share as f32)
                    .desired_width(140.0)
                    .text(format!("{:.0}%", 100.0 * share)),
            );
        });
    }
    ui.separator();
    ui.label("Collision energy by mode (now)");
    ui.horizontal(|ui| {
        for (k, name) in crate::analysis::typology::MODES.iter().enumerate() {
            let c = crate::analysis::plots::MODE_COLOURS[k];
            let rgb = u32::from_str_radix(&c[1..], 16).unwrap_or(0);
            ui.colored_label(
                Color32::from_rgb((rgb >> 16) as u8, (rgb >> 8) as u8, rgb as u8),
                format!("{name} {:.0}%", 100.0 * s.mode_shares[k]),
            );
        }
    });
    if let Some(p) = &s.region_percent {
        ui.label("% of contacts per region (rows: ring 3 … 1; columns B, C, F)");
        let max = p.iter().cloned().fold(1e-9, f64::max);
        egui::Grid::new("regions")
            .spacing([2.0, 2.0])
            .show(ui, |ui| {
                for ring in (0..3).rev() {
                    for third in 0..3 {
                        let k = 3 * ring + third;
                        let [r, g, b] = crate::plot::colour(p[k] / max);
                        let text = RichText::new(format!(
                            "{} {:.0}%",
                            crate::analysis::regions::NAMES[k],
                            p[k]
                        ))
                        .color(if p[k] / max > 0.6 {
                            Color32::BLACK
                        } else {
                            Color32::WHITE
                        })
                        .background_color(Color32::from_rgb(r, g, b));
                        ui.label(text);
                    }
                    ui.end_row();
                }
            });
    }
    ui.separator();
    legend(ui, by, range);
    ui.separator();
    let torque: Vec<[f64; 2]> = s.history.iter().map(|h| [h.0, h.1]).collect();
    let power: Vec<[f64; 2]> = s.history.iter().map(|h| [h.0, h.2]).collect();
    ui.label("Stirrer torque (N m)");
    egui_plot::Plot::new("torque")
        .height(130.0)
        .allow_scroll(false)
        .show(ui, |p| p.line(egui_plot::Line::new("torque", torque)));
    ui.label("Stirrer power (W)");
    egui_plot::Plot::new("power")
        .height(130.0)
        .allow_scroll(false)
        .show(ui, |p| p.line(egui_plot::Line::new("power", power)));
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Moving the rpm and viscosity controls produces the commands that change the running
    /// simulation, and nothing else.
    #[test]
    fn slider_changes_become_commands() {
        let s = Status {
            rpm: 2500.0,
            steps_per_frame: 20,
            steps_per_contact: 50.0,
            ..Default::default()
        };
        let before = Controls::from_status(&s);
        let mut after = before.clone();
        after.rpm = 4000.0;
        after.viscosity = 0.5;
        assert_eq!(
            after.commands(&before),
            vec![
                Cmd::SetRpm(4000.0),
                Cmd::Lubrication(true),
                Cmd::SetViscosity(0.5)
            ]
        );
        assert!(after.lubrication);
        let mut same = before.clone();
        assert!(same.commands(&before).is_empty());
    }

    /// The panel drawn in a headless egui context reflects the controls, and a value changed
    /// between frames (as a drag would) comes out as a command to the simulation.
    #[test]
    fn the_panel_runs_headless_and_edits_the_controls() {
        let ctx = egui::Context::default();
        let s = Status {
            rpm: 1000.0,
            steps_per_frame: 20,
            steps_per_contact: 50.0,
            skin: 0.2,
            outer_cutoff: crate::dem::lubrication::DEFAULT_OUTER_CUTOFF,
            // Beyond the sliders' ranges: kept, not clamped, until the user drags.
            viscosity: 10.0,
            ..Default::default()
        };
        let mut c = Controls::from_status(&s);
        let before = c.clone();
        let raw = egui::RawInput {
            screen_rect: Some(egui::Rect::from_min_size(
                egui::Pos2::ZERO,
                egui::vec2(1200.0, 900.0),
            )),
            ..Default::default()
        };
        let mut actions = Actions::default();
        let _ = ctx.run_ui(raw, |ui| {
            egui::Panel::left("controls").show(ui, |ui| {
                actions = controls_panel(ui, &mut c, &s, &["ls1-small"]);
            });
        });
        assert_eq!(actions, Actions::default());
        assert_eq!(c, before, "no input, no change");
        c.viscosity = 1.0;
        assert_eq!(
            c.commands(&before),
            vec![Cmd::Lubrication(true), Cmd::SetViscosity(1.0)]
        );
    }
}
