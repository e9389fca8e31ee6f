//! Axis ticks a paper would print: a log axis ticks at 1-2-5 multiples of each decade (only
//! the powers of ten where the range spans more than three decades, every digit where it spans
//! less than one), and its labels carry no trailing `.0` (`20`, `0.5`, `20k`, `1M`). plotters'
//! own choice for a log axis puts neighbouring labels on top of each other (`90.0100.0`).

/// The tick values of a log axis over `[lo, hi]` (`0 < lo < hi`), ascending: the 1-2-5
/// multiples of each decade inside the range; only the powers of ten when that would give
/// more than ten ticks; every digit 1..9 when it would give fewer than three.
pub(crate) fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    if !(lo > 0.0 && hi > lo && hi.is_finite()) {
        return Vec::new();
    }
    let of = |mantissas: &[f64]| -> Vec<f64> {
        let (first, last) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
        let mut ticks = Vec::new();
        for e in first..=last {
            for m in mantissas {
                // m·10^e from integers, so that 0.2 is 2/10 and not 2 × 0.1000…01.
                let v = if e >= 0 { m * 10f64.powi(e) } else { m / 10f64.powi(-e) };
                // A relative tolerance keeps a tick that sits on an end of the range.
                if v >= lo * (1.0 - 1e-9) && v <= hi * (1.0 + 1e-9) {
                    ticks.push(v);
                }
            }
        }
        ticks
    };
    let ticks = of(&[1.0, 2.0, 5.0]);
    if ticks.len() > 10 {
        return of(&[1.0]);
    }
    if ticks.len() < 3 {
        return of(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
    }
    ticks
}

/// A tick's label: as many decimals as its decade needs and no more (`0.05`, `0.5`, `20`,
/// `500`), thousands and millions as `20k` and `1M`.
pub(crate) fn tick_label(v: f64) -> String {
    if !v.is_finite() {
        return String::new();
    }
    let a = v.abs();
    if a >= 1e6 {
        return format!("{}M", trim(v / 1e6));
    }
    if a >= 1e4 {
        return format!("{}k", trim(v / 1e3));
    }
    trim(v)
}

/// `v` with up to three significant digits and no trailing zeros or point.
fn trim(v: f64) -> String {
    let decimals = if v == 0.0 { 0 } else { (2 - v.abs().log10().floor() as i32).max(0) as usize };
    let s = format!("{v:.decimals$}");
    if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_owned() } else { s }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_axes_tick_at_one_two_five_and_thin_out_over_wide_ranges() {
        assert_eq!(log_ticks(8.0, 120.0), vec![10.0, 20.0, 50.0, 100.0]);
        assert_eq!(log_ticks(0.15, 30.0), vec![0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0]);
        // Five decades: 1-2-5 would give 15 ticks, so only the powers of ten.
        assert_eq!(log_ticks(1e3, 1e8), vec![1e3, 1e4, 1e5, 1e6, 1e7, 1e8]);
        // Less than a decade: every digit.
        assert_eq!(log_ticks(25.0, 65.0), vec![30.0, 40.0, 50.0, 60.0]);
        assert_eq!(log_ticks(1.0, 0.5), Vec::<f64>::new());
        assert_eq!(log_ticks(0.0, 5.0), Vec::<f64>::new());
    }

    #[test]
    fn labels_have_no_trailing_point_zero() {
        let labels: Vec<String> = [0.05, 0.2, 0.5, 1.0, 10.0, 20.0, 90.0, 100.0, 500.0, 2e4, 5e5, 1e6, 2e7]
            .iter()
            .map(|v| tick_label(*v))
            .collect();
        assert_eq!(labels, ["0.05", "0.2", "0.5", "1", "10", "20", "90", "100", "500", "20k", "500k", "1M", "20M"]);
        assert_eq!(tick_label(26.5), "26.5");
        assert_eq!(tick_label(0.0), "0");
    }

    /// The bench's charts are 900 px wide with about 800 px of plot: every pair of neighbouring
    /// labels (at 8 px a character of the 12-15 px axis font, generously) must fit between their
    /// ticks, for ranges from a tenth of a decade to eight decades.
    #[test]
    fn neighbouring_labels_never_overlap_on_a_bench_chart() {
        let plot_px = 800.0;
        for (lo, hi) in [(8.0, 120.0), (0.15, 30.0), (1e3, 1e8), (25.0, 65.0), (1.0, 1e8), (3.0, 7000.0), (50.0, 55.0)]
        {
            let ticks = log_ticks(lo, hi);
            assert!(ticks.len() >= 2 || (hi / lo) < 1.2, "{lo}..{hi}: {ticks:?}");
            let px = |v: f64| (v / lo).log10() / (hi / lo).log10() * plot_px;
            for w in ticks.windows(2) {
                let room = px(w[1]) - px(w[0]);
                let need = 8.0 * (tick_label(w[0]).len() + tick_label(w[1]).len()) as f64 / 2.0 + 6.0;
                assert!(room > need, "{lo}..{hi}: {} and {} are {room:.0} px apart", w[0], w[1]);
            }
        }
    }
}
