//! What the spec types (the tables of a scene file) share: their keys' defaults as named
//! constants. A key is documented once, on its field (the doc comment, with its unit), and its
//! default is a constant beside the type; `nulltrack schema` builds the scene reference and
//! the JSON Schema from both (`scene::reference`).

/// Named defaults of scene keys, each a constant and the function serde's `default = "..."`
/// names: `defaults! { pub FOV: f32 = 40.0; }` makes `FOV` and `default::FOV`, so that a field
/// reads `#[serde(default = "default::FOV")]`.
macro_rules! defaults {
    ($($(#[$meta:meta])* $vis:vis $name:ident: $ty:ty = $value:expr;)*) => {
        $($(#[$meta])* $vis const $name: $ty = $value;)*
        /// The constants above as the functions serde's `default = "..."` takes.
        #[allow(non_snake_case)]
        pub(crate) mod default {
            #[allow(unused_imports)]
            use super::*;
            $(pub(crate) fn $name() -> $ty {
                super::$name
            })*
        }
    };
}
