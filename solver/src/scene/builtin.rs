//! Built-in scenes, embedded from `examples/scenes/*.toml` (one source for both).

/// (name, TOML text) of every built-in scene.
pub const BUILTINS: &[(&str, &str)] = &[
    ("lflow", include_str!("../../../examples/scenes/lflow.toml")),
    (
        "dam-break",
        include_str!("../../../examples/scenes/dam-break.toml"),
    ),
    (
        "hydrostatic",
        include_str!("../../../examples/scenes/hydrostatic.toml"),
    ),
    ("slump", include_str!("../../../examples/scenes/slump.toml")),
    (
        "channel-pour",
        include_str!("../../../examples/scenes/channel-pour.toml"),
    ),
    (
        "lflow-3d",
        include_str!("../../../examples/scenes/lflow-3d.toml"),
    ),
    (
        "slump-flow",
        include_str!("../../../examples/scenes/slump-flow.toml"),
    ),
    (
        "formwork-pour",
        include_str!("../../../examples/scenes/formwork-pour.toml"),
    ),
];

/// Names of the built-in scenes.
pub fn builtin_names() -> impl Iterator<Item = &'static str> {
    BUILTINS.iter().map(|(n, _)| *n)
}

/// The TOML text of a built-in scene.
pub fn builtin_text(name: &str) -> Option<&'static str> {
    BUILTINS.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}
