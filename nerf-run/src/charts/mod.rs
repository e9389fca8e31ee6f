//! Pictures: the bench's PSNR charts, the sweep's outcome pictures and inspect's camera plot.

pub mod bench_chart;
pub mod camera_plot;
pub mod log_ticks;
pub mod sweep_charts;
