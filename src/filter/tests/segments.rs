//! Segment-parallel reconstruction against one sequential pass. Its speed is measured
//! by `benches/filter.rs` (`cargo bench --bench filter`, `tools/bench-filter`).

use super::*;
use crate::filter::{FilterConfig, reconstruct, reconstruct_segmented};

fn rms_difference_arcsec(a: &Reconstruction, b: &Reconstruction) -> f64 {
    assert_eq!(a.averaged.len(), b.averaged.len());
    let mut sum = 0.0;
    for (x, y) in a.averaged.iter().zip(&b.averaged) {
        assert!(x.t == y.t);
        let ddec = x.attitude.dec_rad - y.attitude.dec_rad;
        let dxdec = wrap_pi(x.attitude.ra_rad - y.attitude.ra_rad) * y.attitude.dec_rad.cos();
        sum += ddec * ddec + dxdec * dxdec;
    }
    rad_to_arcsec((sum / (2 * a.averaged.len()) as f64).sqrt())
}

fn in_pool(threads: usize, f: impl FnOnce() -> Reconstruction + Send) -> Reconstruction {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool")
        .install(f)
}

/// `reconstruct` runs its forward and backward passes in parallel: the same result on one
/// thread and on two, to the bit.
#[test]
fn passes_in_parallel_do_not_change_the_result() {
    let sim = simulate(&Scenario {
        duration_s: 900.0,
        bias_rad_s: Vector3::new(20.0, -10.0, 5.0).map(arcsec_to_rad),
        bias_model: BiasModel::RandomWalk {
            sigma_rad_s_per_sqrt_s: arcsec_to_rad(0.01),
        },
        fix_interval_s: 30.0,
        seed: 0x6_0004,
        ..Scenario::default()
    });
    let config = FilterConfig {
        pass_output_interval_s: Some(0.0),
        bias_output_interval_s: Some(0.0),
        ..FilterConfig::default()
    };
    let one = in_pool(1, || reconstruct(&sim.inputs(), &config).expect("runs"));
    let two = in_pool(2, || reconstruct(&sim.inputs(), &config).expect("runs"));
    assert!(!one.averaged.is_empty() && !one.residuals.is_empty());
    assert!(one.averaged == two.averaged && one.residuals == two.residuals);
    assert!(one.forward == two.forward && one.backward == two.backward);
    assert!(one.bias_forward == two.bias_forward && one.bias_backward == two.bias_backward);
    assert!(one.rejections == two.rejections && one.stats == two.stats);
}

#[test]
fn segmented_equals_sequential() {
    for bias_model in [
        BiasModel::None,
        BiasModel::RandomWalk {
            sigma_rad_s_per_sqrt_s: arcsec_to_rad(0.01),
        },
    ] {
        let sim = simulate(&Scenario {
            duration_s: 3600.0,
            bias_rad_s: Vector3::new(20.0, -10.0, 5.0).map(arcsec_to_rad),
            bias_model,
            seed: 0x6_0001,
            ..Scenario::default()
        });
        let sim = if bias_model == BiasModel::None {
            simulate(&Scenario {
                duration_s: 3600.0,
                seed: 0x6_0001,
                ..Scenario::default()
            })
        } else {
            sim
        };
        let config = FilterConfig {
            segment_length_s: 600.0,
            overlap_s: 600.0,
            ..FilterConfig::default()
        };
        let sequential = reconstruct(&sim.inputs(), &config).expect("runs");
        let one = in_pool(1, || {
            reconstruct_segmented(&sim.inputs(), &config).expect("runs")
        });
        let two = in_pool(2, || {
            reconstruct_segmented(&sim.inputs(), &config).expect("runs")
        });
        assert!(
            one.averaged == two.averaged && one.residuals == two.residuals,
            "thread count changed the result"
        );
        assert!(one.forward == two.forward && one.bias_backward == two.bias_backward);
        let rms = rms_difference_arcsec(&sequential, &one);
        eprintln!("{bias_model:?}: segmented − sequential {rms:.2e}″ RMS");
        assert!(
            rms < 0.1,
            "{bias_model:?}: segmented − sequential {rms:.4}″ RMS"
        );
        assert_eq!(sequential.residuals.len(), one.residuals.len());
        assert_eq!(sequential.forward.len(), one.forward.len());
        assert_eq!(sequential.bias_forward.len(), one.bias_forward.len());
        for (a, b) in sequential.residuals.iter().zip(&one.residuals) {
            assert!(a.t == b.t && a.rejected == b.rejected && a.dt_prev_s == b.dt_prev_s);
        }
    }
}
