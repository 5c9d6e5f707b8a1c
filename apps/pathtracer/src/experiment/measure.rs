//! Figures an experiment derives from a run's flow: throughput over time, the time to reach
//! 90% of the peak, and the share of scene bytes that went slave to slave.

use crate::render::Flow;

/// Rays shot per second in bins of `bin` seconds, ending at each bin's end. Traversals are
/// scaled so that their total is the `rays` the films counted (rays shot), so the series is
/// in the unit of `rays_per_s`; the last, partial bin is dropped unless it is the only one.
pub fn throughput_series(flow: &Flow, rays: u64, makespan: f64, bin: f64) -> Vec<[f64; 2]> {
    if bin.is_nan() || bin <= 0.0 || makespan <= 0.0 {
        return Vec::new();
    }
    let total: f64 = flow.traversals.iter().map(|t| t.1).sum();
    if total <= 0.0 {
        return Vec::new();
    }
    let scale = rays as f64 / total;
    let full = (makespan / bin).floor() as usize;
    let bins = full.max(1);
    let mut sums = vec![0.0; bins];
    for &(end, r) in &flow.traversals {
        let i = (end / bin) as usize;
        if i < bins {
            sums[i] += r * scale;
        }
    }
    let width = if full == 0 { makespan } else { bin };
    sums.iter().enumerate().map(|(i, s)| [(i + 1) as f64 * width, s / width]).collect()
}

/// The first time the series reaches `share` of its peak (0 for an empty series).
pub fn time_to_share_of_peak(series: &[[f64; 2]], share: f64) -> f64 {
    let peak = series.iter().map(|p| p[1]).fold(0.0f64, f64::max);
    series.iter().find(|p| p[1] >= share * peak).map_or(0.0, |p| p[0])
}

/// The series' mean over the bins that end in `(from, to]` (0 where none do).
pub fn mean_over(series: &[[f64; 2]], from: f64, to: f64) -> f64 {
    let inside: Vec<f64> = series.iter().filter(|p| p[0] > from && p[0] <= to).map(|p| p[1]).collect();
    if inside.is_empty() { 0.0 } else { inside.iter().sum::<f64>() / inside.len() as f64 }
}

/// The first time the mean of the last three bins reaches `share` of `level` (a steady
/// state's throughput): one bin's burst does not count as arriving there. 0 for a series
/// that never does.
pub fn time_to_share_of_level(series: &[[f64; 2]], level: f64, share: f64) -> f64 {
    (0..series.len())
        .find(|&i| {
            let from = i.saturating_sub(2);
            let mean = series[from..=i].iter().map(|p| p[1]).sum::<f64>() / (i - from + 1) as f64;
            mean >= share * level
        })
        .map_or(0.0, |i| series[i][0])
}

/// Of the scene bytes that crossed the network (channels of kind `tcp`) and began before
/// `until`, the share between two nodes neither of which is `master`.
pub fn slave_to_slave_share(flow: &Flow, master: &str, until: f64) -> f64 {
    let lan = flow.block_transfers.iter().filter(|t| t.kind == "tcp" && t.start < until && t.from_node != t.to_node);
    let (mut all, mut s2s) = (0u64, 0u64);
    for t in lan {
        all += t.bytes;
        if t.from_node != master && t.to_node != master {
            s2s += t.bytes;
        }
    }
    if all == 0 { 0.0 } else { s2s as f64 / all as f64 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::BlockTransfer;

    #[test]
    fn series_sums_to_the_rays_shot() {
        let flow = Flow { traversals: vec![(0.5, 10.0), (1.5, 30.0), (2.5, 60.0), (3.2, 100.0)], block_transfers: vec![] };
        let s = throughput_series(&flow, 400, 3.2, 1.0);
        assert_eq!(s.len(), 3, "the partial bin after 3 s is dropped");
        assert_eq!(s[0], [1.0, 20.0]);
        assert_eq!(s[2], [3.0, 120.0]);
        assert_eq!(time_to_share_of_peak(&s, 0.9), 3.0);
        assert_eq!(time_to_share_of_peak(&s, 0.5), 2.0);
    }

    #[test]
    fn a_burst_does_not_reach_the_steady_level_and_three_bins_do() {
        let s: Vec<[f64; 2]> = [1.0, 9.5, 1.0, 1.0, 8.0, 9.0, 10.0, 10.0].iter().enumerate().map(|(i, &y)| [(i + 1) as f64, y]).collect();
        let level = mean_over(&s, 5.0, 8.0);
        assert_eq!(level, 29.0 / 3.0);
        assert_eq!(time_to_share_of_level(&s, level, 0.9), 7.0, "not at the burst at 2 s, nor at 6 s (mean 6.0)");
        assert_eq!(time_to_share_of_level(&s, 100.0, 0.9), 0.0);
        assert_eq!(mean_over(&s, 8.0, 9.0), 0.0);
    }

    #[test]
    fn slave_to_slave_counts_lan_bytes_between_slaves() {
        let t = |from: &str, to: &str, kind: &str, start: f64, bytes: u64| BlockTransfer {
            from_node: from.into(),
            to_node: to.into(),
            kind: kind.into(),
            start,
            end: start + 1.0,
            bytes,
        };
        let flow = Flow {
            traversals: vec![],
            block_transfers: vec![
                t("D", "A1", "tcp", 0.0, 300),
                t("A1", "A2", "tcp", 1.0, 100),
                t("A2", "A2", "pcie", 1.0, 1000),
                t("A3", "A4", "tcp", 11.0, 1000),
            ],
        };
        assert_eq!(slave_to_slave_share(&flow, "D", 10.0), 0.25);
        assert_eq!(slave_to_slave_share(&Flow::default(), "D", 10.0), 0.0);
    }
}
