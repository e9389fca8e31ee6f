//! Pictures: the bench's PSNR charts and inspect's camera plot.

pub mod bench_chart;
pub mod camera_plot;
