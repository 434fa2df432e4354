//! facemirror: mirror a face onto a textured 3-D CANDIDE-3 head.
pub mod app;
pub mod asm;
pub mod bench;
pub mod candide;
pub mod capture;
pub mod cli;
pub mod data;
pub mod detect;
pub mod detect_cmd;
pub mod fit;
pub mod fit_cmd;
pub mod imageio;
pub mod landmarks_cmd;
pub mod render;
pub mod scene;
pub mod track;
pub mod track_cmd;
