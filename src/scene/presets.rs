//! Built-in scenes, embedded from `assets/scenes/` so they work from any directory.

pub struct Preset {
    pub name: &'static str,
    pub text: &'static str,
}

pub const ALL: &[Preset] = &[
    Preset {
        name: "two-beads",
        text: include_str!("../../assets/scenes/two-beads.toml"),
    },
    Preset {
        name: "wall-impact",
        text: include_str!("../../assets/scenes/wall-impact.toml"),
    },
    Preset {
        name: "ls1-small",
        text: include_str!("../../assets/scenes/ls1-small.toml"),
    },
    Preset {
        name: "ls1",
        text: include_str!("../../assets/scenes/ls1.toml"),
    },
    Preset {
        name: "drum",
        text: include_str!("../../assets/scenes/drum.toml"),
    },
    Preset {
        name: "box-settle",
        text: include_str!("../../assets/scenes/box-settle.toml"),
    },
];

pub fn find(name: &str) -> Option<&'static Preset> {
    ALL.iter().find(|p| p.name == name)
}
