//! facemirror: mirror a face onto a textured 3-D CANDIDE-3 head.
//!
//! The library holds the stages (detect, landmarks, fit, render) and the programs built
//! on them (the live window, the viewer, video output); the command line and its
//! argument types live in the binary (`src/cli/`).
pub mod app;
pub mod asm;
pub mod candide;
pub mod capture;
pub mod cpu;
pub mod data;
pub mod detect;
pub mod draw;
pub mod eval;
pub mod fileio;
pub mod fit;
pub mod imageio;
pub mod matroska;
pub mod noise;
pub mod outputs;
pub mod render;
pub mod scene;
pub mod send;
pub mod slot;
pub mod summary;
pub mod track;
pub mod video_out;
