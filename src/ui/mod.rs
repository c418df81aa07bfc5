//! The desktop app (egui/eframe). Filled by the app issue; the solver and the command line do not
//! depend on it.
